"""Camera subsystem."""
