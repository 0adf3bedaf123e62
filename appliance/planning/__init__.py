"""Planning subsystem."""
