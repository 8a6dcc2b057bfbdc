"""Shared fixtures: small hand-built scenes and a simulated cell on a SimClock."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from core.scene import Box, Scene
from hal.clock import SimClock
from hal.sim.runtime import SimRuntime


def column_scene() -> Scene:
    """Two side-by-side boxes on the board and one on top of the left one."""
    return Scene(
        boxes=(
            Box(id=1, size=(0.20, 0.20, 0.20), position=(0.30, 0.10, 0.10), color="brown"),
            Box(
                id=2,
                size=(0.23, 0.31, 0.25),
                position=(0.65, 0.155, 0.125),
                color="blue",
                label=True,
            ),
            Box(id=3, size=(0.20, 0.20, 0.20), position=(0.30, 0.10, 0.30), color="red"),
        )
    )


@pytest.fixture
def clock() -> SimClock:
    return SimClock()


@pytest.fixture
def runtime(clock: SimClock) -> Iterator[SimRuntime]:
    rt = SimRuntime(column_scene(), clock)
    yield rt
    rt.close()
