"""Box sizes the simulated stacks are drawn from (x width, y depth, z height; metres).

The simulator's generator draws from these; perception may prefer them when a
measured size is close (docs/perception.md).
"""

from __future__ import annotations

#: The paper's three box sizes.
PAPER_SIZES: tuple[tuple[float, float, float], ...] = (
    (0.23, 0.31, 0.25),
    (0.20, 0.20, 0.20),
    (0.50, 0.17, 0.17),
)
#: Other common parcel sizes; the generator jitters their width and depth by +-5 mm.
OTHER_SIZES: tuple[tuple[float, float, float], ...] = (
    (0.30, 0.25, 0.20),
    (0.25, 0.22, 0.15),
    (0.15, 0.26, 0.15),
    (0.35, 0.28, 0.22),
    (0.18, 0.27, 0.12),
    (0.40, 0.25, 0.14),
    (0.16, 0.24, 0.16),
    (0.13, 0.25, 0.11),
)
