from __future__ import annotations

import pytest

from perception.perceive import Perceiver


@pytest.fixture(scope="session")
def perceiver() -> Perceiver:
    """One segmentation model for every scenario test (it loads once)."""
    return Perceiver()
