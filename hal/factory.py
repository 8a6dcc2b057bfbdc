"""Config-driven creation of devices, with lazy imports of each backend.

A :class:`RigConfig` names a backend per device; :func:`create_rig` builds them.
Backends are registered by dotted path and imported only when used, so a
missing optional SDK only matters to the backend that needs it. An unknown
backend name raises UnknownBackendError listing the valid ones.

Simulated devices share one :class:`~hal.sim.runtime.SimRuntime` (the ground-truth
world and its clock); the factory creates it when a backend needs it. Backends may
be mixed (a real camera beside a simulated arm): each declares what it needs.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, TypeVar

from core.scene import Scene
from hal.clock import Clock, RealClock, SimClock
from hal.config import from_mapping
from hal.errors import BackendUnavailable, ConfigError, UnknownBackendError
from hal.interfaces import Arm, Operator, RGBDCamera, Suction
from hal.lifecycle import Device
from sim.world import PhysicsConfig

#: device kind -> backend name -> (class path, config class path)
BACKENDS: dict[str, dict[str, tuple[str, str]]] = {
    "camera": {
        "sim": ("hal.sim.camera:SimCamera", "hal.sim.camera:SimCameraConfig"),
        "file": ("hal.files.camera:FileCamera", "hal.files.camera:FileCameraConfig"),
        "realsense": (
            "hal.realsense.camera:RealSenseCamera",
            "hal.realsense.camera:RealSenseCameraConfig",
        ),
    },
    "arm": {
        "sim": ("hal.sim.arm:SimArm", "hal.sim.arm:SimArmConfig"),
        "doosan": ("hal.doosan.arm:DoosanArm", "hal.doosan.arm:DoosanArmConfig"),
        "doosan-emulated": (
            "hal.doosan.emulated:EmulatedDoosanArm",
            "hal.doosan.emulated:EmulatedDoosanArmConfig",
        ),
    },
    "suction": {
        "sim": ("hal.sim.suction:SimSuction", "hal.sim.suction:SimSuctionConfig"),
        "doosan": ("hal.doosan.suction:DoosanSuction", "hal.doosan.suction:DoosanSuctionConfig"),
    },
    "operator": {
        "sim": ("hal.sim.operator:SimOperator", "hal.sim.operator:SimOperatorConfig"),
        "station": (
            "hal.station.operator:StationOperator",
            "hal.station.operator:StationOperatorConfig",
        ),
    },
}
DEVICE_ORDER = ("camera", "arm", "suction", "operator")


@dataclass(frozen=True, kw_only=True)
class DeviceSpec:
    """One device: its backend name and that backend's settings (a plain table)."""

    backend: str = "sim"
    settings: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    camera: DeviceSpec = field(default_factory=DeviceSpec)
    arm: DeviceSpec = field(default_factory=DeviceSpec)
    suction: DeviceSpec = field(default_factory=DeviceSpec)
    operator: DeviceSpec = field(default_factory=DeviceSpec)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)

    def __post_init__(self) -> None:
        for kind in DEVICE_ORDER:
            name = getattr(self, kind).backend
            if name not in BACKENDS[kind]:
                valid = ", ".join(sorted(BACKENDS[kind]))
                raise UnknownBackendError(f"{kind}.backend {name!r} is unknown (valid: {valid})")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], path: str = "hal") -> RigConfig:
        """From a table like ``{"arm": {"backend": "sim", "tcp_speed_cap_mps": 0.2}}``."""
        allowed = (*DEVICE_ORDER, "physics")
        specs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in allowed:
                raise ConfigError(f"{path}.{key} is not a setting (allowed: {', '.join(allowed)})")
            if not isinstance(value, Mapping):
                raise ConfigError(f"{path}.{key} must be a table")
            if key == "physics":
                specs[key] = from_mapping(PhysicsConfig, value, f"{path}.physics")
                continue
            settings = dict(value)
            backend = settings.pop("backend", "sim")
            specs[key] = DeviceSpec(backend=backend, settings=settings)
        config = cls(**specs)
        for kind in DEVICE_ORDER:  # validate each backend's settings now, not at first use
            spec = getattr(config, kind)
            from_mapping(_load(BACKENDS[kind][spec.backend][1]), spec.settings, f"{path}.{kind}")
        return config


class Rig:
    """The devices of one cell. As a context manager: configure + activate, then shut down."""

    def __init__(self, devices: Mapping[str, Device], clock: Clock, runtime: Any | None) -> None:
        self.devices = dict(devices)
        self.clock = clock
        #: hal.sim.runtime.SimRuntime when a device is simulated: the ground truth, for
        #: scenarios, benchmarks and tests only (the tree never reads it).
        self.runtime = runtime

    def sync(self) -> None:
        """Let the simulated world catch up with the clock (between ticks, as the real
        world moves on by itself); nothing for a rig of real devices."""
        if self.runtime is not None:
            self.runtime.sync()

    @property
    def camera(self) -> RGBDCamera:
        return _typed(self.devices["camera"], RGBDCamera)

    @property
    def arm(self) -> Arm:
        return _typed(self.devices["arm"], Arm)

    @property
    def suction(self) -> Suction:
        return _typed(self.devices["suction"], Suction)

    @property
    def operator(self) -> Operator:
        return _typed(self.devices["operator"], Operator)

    def __enter__(self) -> Rig:
        try:
            for kind in DEVICE_ORDER:
                self.devices[kind].configure()
                self.devices[kind].activate()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Stop the arm first, then shut every device down (reverse order).

        Every device is shut down and the runtime closed even when one of them
        raises; the last error raised propagates, the earlier ones chained to it as
        its context (an ExitStack).
        """
        with contextlib.ExitStack() as stack:
            if self.runtime is not None:
                runtime, self.runtime = self.runtime, None
                stack.callback(runtime.close)
            for kind in DEVICE_ORDER:  # callbacks run last-in first-out: reverse order
                stack.callback(self.devices[kind].shutdown)
            arm = self.devices.get("arm")
            if isinstance(arm, Arm):
                stack.callback(arm.stop)


D = TypeVar("D", bound=Device)


def _typed(dev: Device, cls: type[D]) -> D:
    if not isinstance(dev, cls):
        raise ConfigError(f"backend {type(dev).__name__} is not a {cls.__name__}")
    return dev


def _load(dotted: str) -> type[Any]:
    module_name, _, attr = dotted.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise BackendUnavailable(f"backend module {module_name} cannot be imported: {e}") from e
    cls: type[Any] = getattr(module, attr)
    return cls


def create_rig(config: RigConfig, *, scene: Scene | None = None, clock: Clock | None = None) -> Rig:
    """Build (not configure) the devices of ``config``.

    Each backend class declares what it needs beside its config (``needs``): the
    simulated world is created only when a backend needs it, and only those get it;
    the suction cup gets the arm it is mounted on. A rig made only of simulated
    devices runs on a :class:`SimClock` unless told otherwise (a simulation runs as
    fast as it can); a rig with any other device runs on the wall clock.

    Args:
        scene: the ground-truth shelf for simulated devices (required when any is).
        clock: the rig's clock; a SimClock is refused when a device is not simulated.

    Raises:
        ConfigError: a SimClock for a rig with a real device, no scene for a simulated
            one, or a backend that does not build a device.
    """
    classes = {
        kind: _load(BACKENDS[kind][getattr(config, kind).backend][0]) for kind in DEVICE_ORDER
    }
    real = [f"{k}: {getattr(config, k).backend}" for k, c in classes.items() if not c.simulated]
    if real and isinstance(clock, SimClock):
        raise ConfigError(
            f"a rig with real devices ({', '.join(real)}) runs on the wall clock, not a SimClock"
        )
    rig_clock: Clock = clock or (RealClock() if real else SimClock())
    runtime = None
    if any("runtime" in c.needs for c in classes.values()):
        if scene is None:
            raise ConfigError("simulated devices need a scene (the ground-truth shelf)")
        from hal.sim.runtime import SimRuntime

        runtime = SimRuntime(scene, rig_clock, config.physics)
    devices: dict[str, Device] = {}
    for kind in DEVICE_ORDER:
        spec: DeviceSpec = getattr(config, kind)
        cfg = from_mapping(_load(BACKENDS[kind][spec.backend][1]), spec.settings, f"hal.{kind}")
        provided = {"runtime": runtime, "clock": rig_clock, "arm": devices.get("arm")}
        devices[kind] = _construct(kind, classes[kind], cfg, provided)
    return Rig(devices, rig_clock, runtime)


def _construct(kind: str, cls: type[Any], cfg: Any, provided: Mapping[str, Any]) -> Device:
    needs: tuple[str, ...] = getattr(cls, "needs", ())
    missing = [n for n in needs if provided.get(n) is None]
    if missing:
        raise ConfigError(f"the {kind} backend {cls.__name__} needs {', '.join(missing)}")
    dev = cls(cfg, **{n: provided[n] for n in needs})
    if not isinstance(dev, Device):
        raise ConfigError(f"the {kind} backend {cls.__name__} does not build a hal Device")
    return dev
