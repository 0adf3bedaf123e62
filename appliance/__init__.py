"""Framewright: perception-to-symbolic planning appliance for timber-frame assembly."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("framewright")  # the package metadata (pyproject.toml's version)
except PackageNotFoundError:  # a bare checkout that was never installed
    __version__ = "0.0.0+unknown"
