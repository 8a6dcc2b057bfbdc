"""The config-driven factory: backends by name, clear errors, a rig that cleans up."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hal.clock import SimClock
from hal.errors import ConfigError, UnknownBackendError
from hal.factory import RigConfig, create_rig
from hal.lifecycle import State
from tests.conftest import column_scene


def test_unknown_backend_lists_the_valid_ones() -> None:
    with pytest.raises(
        UnknownBackendError,
        match=r"arm.backend 'ur5' is unknown \(valid: doosan, doosan-emulated, sim\)",
    ):
        RigConfig.from_mapping({"arm": {"backend": "ur5"}})


def test_bad_settings_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"hal.arm.tcp_speed_mps is not a setting \(allowed:"):
        RigConfig.from_mapping({"arm": {"tcp_speed_mps": 0.3}})
    with pytest.raises(ConfigError, match=r"hal.arm.tcp_speed_cap_mps must be a number"):
        RigConfig.from_mapping({"arm": {"tcp_speed_cap_mps": "fast"}})
    with pytest.raises(ConfigError, match=r"hal.arm: tcp_speed_cap_mps must be within"):
        RigConfig.from_mapping({"arm": {"tcp_speed_cap_mps": 3.0}})
    with pytest.raises(
        ConfigError, match=r"hal.camera.faults: fail_on\['read'\] must be an integer >= 0"
    ):
        RigConfig.from_mapping({"camera": {"faults": {"fail_on": {"read": -1}}}})


def test_nested_settings_reach_the_device() -> None:
    cfg = RigConfig.from_mapping(
        {
            "camera": {
                "fps": 30,
                "intrinsics": {"width": 320, "height": 240, "cx": 160, "cy": 120},
            },
            "physics": {"box_density_kgpm3": 200},
        }
    )
    with create_rig(cfg, scene=column_scene()) as rig:
        frame = rig.camera.read()
        assert frame.color.shape == (240, 320, 3)
        assert rig.runtime is not None
        assert rig.runtime.world.physics.box_density_kgpm3 == 200.0


def test_rig_activates_everything_and_shuts_down_in_reverse() -> None:
    rig = create_rig(RigConfig(), scene=column_scene(), clock=SimClock())
    with rig:
        assert all(d.lifecycle is State.ACTIVE for d in rig.devices.values())
    assert all(d.lifecycle is State.FINALIZED for d in rig.devices.values())


def test_a_device_that_fails_to_start_leaves_nothing_running() -> None:
    cfg = RigConfig.from_mapping({"suction": {"faults": {"fail_on": {"configure": 5}}}})
    rig = create_rig(cfg, scene=column_scene())
    with pytest.raises(Exception, match="configure failed"), rig:
        pass
    assert all(d.lifecycle is State.FINALIZED for d in rig.devices.values())


def test_simulated_devices_need_a_scene() -> None:
    with pytest.raises(ConfigError, match="need a scene"):
        create_rig(RigConfig())


def test_a_deactivate_that_fails_in_shutdown_still_closes_comms_and_finalizes() -> None:
    from hal.faults import FaultConfig
    from hal.lifecycle import Device

    class Recording(Device):
        def __init__(self) -> None:
            super().__init__(FaultConfig(fail_on={"deactivate": 1}))
            self.calls: list[str] = []

        def _on_deactivate(self) -> None:
            self.calls.append("deactivate")

        def _on_cleanup(self) -> None:
            self.calls.append("cleanup")

        def _on_shutdown(self) -> None:
            self.calls.append("shutdown")

    dev = Recording()
    dev.configure()
    dev.activate()
    with pytest.raises(Exception, match="deactivate failed"):
        dev.shutdown()
    assert dev.calls == ["cleanup", "shutdown"]
    assert dev.lifecycle is State.FINALIZED
    dev.shutdown()  # finalized: nothing more, no error


def test_a_rig_whose_camera_fails_to_shut_down_still_shuts_down_every_device() -> None:
    rig = create_rig(
        RigConfig.from_mapping({"camera": {"faults": {"fail_on": {"shutdown": 1}}}}),
        scene=column_scene(),
        clock=SimClock(),
    )
    rig.__enter__()
    runtime = rig.runtime
    assert runtime is not None
    with pytest.raises(Exception, match="camera: shutdown failed"):
        rig.close()
    assert all(d.lifecycle is State.FINALIZED for d in rig.devices.values())
    assert rig.runtime is None


def test_a_rig_with_a_file_camera_beside_a_simulated_arm_runs_on_the_wall_clock(
    tmp_path: Path,
) -> None:
    from hal.clock import RealClock
    from hal.files.camera import FileCamera, save_frames
    from hal.sim.arm import SimArm

    with create_rig(RigConfig(), scene=column_scene(), clock=SimClock()) as sim_rig:
        recorded = [sim_rig.camera.read(), sim_rig.camera.read()]
    path = tmp_path / "frames.npz"
    save_frames(path, recorded)
    config = RigConfig.from_mapping({"camera": {"backend": "file", "path": str(path)}})
    rig = create_rig(config, scene=column_scene())
    assert isinstance(rig.clock, RealClock)
    assert isinstance(rig.camera, FileCamera)
    assert not hasattr(rig.camera, "runtime")  # the simulated world is not the camera's
    assert isinstance(rig.arm, SimArm)
    with rig:
        frames = [rig.camera.read() for _ in range(3)]
        assert rig.arm.state().q_rad  # the simulated arm runs on the same clock
    assert [f.seq for f in frames] == [1, 2, 3]
    assert np.array_equal(frames[0].color, recorded[0].color)
    assert np.array_equal(frames[2].depth_m, recorded[0].depth_m, equal_nan=True)  # it loops
    assert frames[1].intrinsics == recorded[1].intrinsics


def test_a_sim_clock_is_refused_for_a_rig_with_a_device_that_is_not_simulated(
    tmp_path: Path,
) -> None:
    config = RigConfig.from_mapping({"camera": {"backend": "file", "path": "frames.npz"}})
    with pytest.raises(ConfigError, match=r"real devices \(camera: file\) runs on the wall"):
        create_rig(config, scene=column_scene(), clock=SimClock())


def test_a_file_camera_without_its_file_says_which_file() -> None:
    config = RigConfig.from_mapping({"camera": {"backend": "file", "path": "/no/such.npz"}})
    rig = create_rig(config, scene=column_scene())
    with pytest.raises(Exception, match=r"camera: cannot read frames from /no/such.npz"):
        rig.camera.configure()
    rig.close()
