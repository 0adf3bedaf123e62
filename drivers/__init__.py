"""Hardware drivers behind the core's interfaces, loaded lazily by name."""
