"""hal.sim: simulated devices on one ground-truth PyBullet world (a product feature, not a test mock).

The world is stepped lazily up to the clock's time by :class:`~hal.sim.runtime.SimRuntime`.
"""
