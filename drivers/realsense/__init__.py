"""Realsense drivers."""
