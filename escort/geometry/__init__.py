"""escort.geometry."""
