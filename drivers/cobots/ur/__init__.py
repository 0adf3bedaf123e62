"""Universal Robots e-Series: the ur-rtde driver and a controller emulator (virtual twin)."""
