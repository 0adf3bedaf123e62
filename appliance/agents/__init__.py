"""Agents subsystem."""
