"""Service subsystem."""
