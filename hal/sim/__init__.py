"""hal.sim: simulated devices on one ground-truth PyBullet world.

A product feature, not a test mock: engineers run fault-injection tests on it.
The world is stepped lazily up to the clock's time by :class:`~hal.sim.runtime.SimRuntime`.
"""
