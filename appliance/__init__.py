"""Framewright: perception-to-symbolic planning appliance for timber-frame assembly."""

__version__ = "0.1.0"
