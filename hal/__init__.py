"""hal: the hardware abstraction layer.

Owns the device interfaces (arm, suction cup, RGB-D camera, the operator), their
lifecycle, typed errors, fault injection, clocks, config-driven factory and the
backends: ``hal/sim`` (PyBullet), later ``hal/doosan`` and ``hal/realsense``.
May import ``sim`` only; everything above may import it.
"""
