"""core: the shared values load no physics engine, and the lens model round-trips."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from core.camera import Intrinsics

D455_LIKE = (-0.055, 0.065, 0.0007, -0.0004, -0.021)


def test_the_hal_types_perception_and_core_load_without_pybullet_or_torch() -> None:
    code = (
        "import sys, core.scene, core.camera, core.frames, core.contacts, core.repair, "
        "hal.types, hal.interfaces, perception, perception.perceive, perception.pointing\n"
        "print(','.join(m for m in ('pybullet', 'torch', 'ultralytics') if m in sys.modules))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"loaded: {r.stdout.strip()}"


@pytest.mark.parametrize("model", ["brown_conrady", "inverse_brown_conrady"])
def test_a_distorted_lens_projects_and_deprojects_every_pixel_back(model: str) -> None:
    k = Intrinsics(model=model, coeffs=D455_LIKE)
    u, v = np.meshgrid(np.arange(0, 480, 7.0), np.arange(0, 640, 7.0))
    x, y = k.normalised(u, v)
    pts = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=-1) * 1.3
    back = k.project_points(pts)
    assert np.abs(back[:, 0] - u.ravel()).max() < 1e-6
    assert np.abs(back[:, 1] - v.ravel()).max() < 1e-6


def test_the_distortion_moves_corner_pixels_but_not_the_centre() -> None:
    plain, lens = Intrinsics(), Intrinsics(model="brown_conrady", coeffs=D455_LIKE)
    centre = np.array([[0.0, 0.0, 1.0]])
    corner = np.array([[-0.6, -0.8, 1.0]])
    assert np.allclose(plain.project_points(centre), lens.project_points(centre))
    assert np.linalg.norm(plain.project_points(corner) - lens.project_points(corner)) > 3.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": "fisheye"}, "model 'fisheye' is unknown"),
        ({"coeffs": (0.1, 0.0, 0.0, 0.0, 0.0)}, "must be zero when model is 'none'"),
        ({"model": "brown_conrady", "coeffs": (0.1, 0.0)}, "must be 5 finite numbers"),
        ({"fx": 0.0}, "fx and fy must be > 0"),
    ],
)
def test_bad_intrinsics_name_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Intrinsics(**kwargs)  # type: ignore[arg-type]
