"""Perception subsystem."""
