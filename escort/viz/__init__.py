"""escort.viz."""
