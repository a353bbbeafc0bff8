"""escort.sim."""
