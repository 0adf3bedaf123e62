"""Sim subsystem."""
