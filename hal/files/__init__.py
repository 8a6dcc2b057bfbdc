"""hal/files: devices backed by files instead of hardware or the simulator."""
