"""escort.control."""
