"""Design subsystem."""
