"""State subsystem."""
