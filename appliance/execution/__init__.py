"""Execution subsystem."""
