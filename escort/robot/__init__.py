"""escort.robot."""
