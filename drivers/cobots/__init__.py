"""Cobots drivers."""
