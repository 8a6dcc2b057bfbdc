"""The station's TOML configuration, validated at start; errors name the key.

::

    backend = "sim"            # sim | real (the Doosan arm + cup, a RealSense or a recording)
    seed = 0
    boxes = 10
    roles = "shared"           # shared | robot | human
    log_dir = "logs/station"   # "" for no recording
    calibration = ""           # a file from `shelfmate calibrate` ("" the design pose)
    [bind]   host = "127.0.0.1"  port = 8080  allowed_hosts = []
    [camera] view_hz = 2.0  serial = ""  recording = ""   # a .db3: the driver's dry run
    [arm]    address = ""  tcp_name = "suction"  tcp_offset_mm = [0, 0, 0]
             valve_do = 1  vacuum_di = 1     # the suction valve output, vacuum-switch input
    [llm]    enabled = false  model_path = ""
    [stt]    backend = "pocketsphinx"  model_dir = ""
    [tts]    enabled = true  voice = "gmw/en-us"
    [limits] max_body_bytes = 1000000  rate_per_min = 600  session_ttl_s = 28800
    [[users]] name = "op"  role = "operator"  password = "dev-only"      # sim only
    [[users]] name = "sup" role = "supervisor" password_hash = "pbkdf2_sha256$..."
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.calibration import Calibration, CalibrationError
from core.calibration import load as load_calibration
from hal.config import from_mapping
from hal.errors import ConfigError

ROLES = ("operator", "supervisor")


@dataclass(frozen=True, kw_only=True)
class BindConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    #: Host header values accepted besides host, localhost and 127.0.0.1 (DNS rebinding).
    allowed_hosts: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"bind.port must be within 0-65535, got {self.port}")
        if not self.host:
            raise ConfigError("bind.host must not be empty")


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    #: How often the live view asks the camera for a frame (the tree also captures).
    view_hz: float = 2.0
    #: The RealSense serial number (real backend).
    serial: str = ""
    #: A RealSense recording (`shelfmate hw record-sim`) the camera plays, looping, in
    #: place of the simulated camera: a dry run of the driver (the simulated arm and
    #: person still act on the simulated shelf, which the recording need not show).
    recording: str = ""

    def __post_init__(self) -> None:
        if not 0 < self.view_hz <= 15:
            raise ConfigError(f"camera.view_hz must be within (0, 15], got {self.view_hz}")
        if self.recording and not Path(self.recording).is_file():
            raise ConfigError(f"camera.recording: no file at {self.recording}")


@dataclass(frozen=True, kw_only=True)
class ArmConfig:
    #: The controller's address, host:port (real backend): where shelfmate_server.drl
    #: listens (`shelfmate hw emulate` serves it on 127.0.0.1 for a dry run).
    address: str = ""
    #: What the controller's program must report (its TCP_NAME / TCP_OFFSET_MM settings).
    tcp_name: str = "suction"
    tcp_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The suction's wiring on the controller: valve output, vacuum-switch input.
    valve_do: int = 1
    vacuum_di: int = 1

    def __post_init__(self) -> None:
        if self.address:
            self.host_port()

    def host_port(self) -> tuple[str, int]:
        host, sep, port = self.address.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise ConfigError(f"arm.address must be host:port, got {self.address!r}")
        return host, int(port)


@dataclass(frozen=True, kw_only=True)
class LlmConfig:
    enabled: bool = False
    #: A GGUF file; "" uses the packaged Gemma 3 270M.
    model_path: str = ""


@dataclass(frozen=True, kw_only=True)
class SttConfig:
    backend: str = "pocketsphinx"
    #: The vosk model directory (vosk only).
    model_dir: str = ""

    def __post_init__(self) -> None:
        if self.backend not in ("pocketsphinx", "vosk", "off"):
            raise ConfigError(
                f"stt.backend {self.backend!r} is unknown (allowed: pocketsphinx, vosk, off)"
            )
        if self.backend == "vosk" and not self.model_dir:
            raise ConfigError("stt.model_dir is required for the vosk backend")


@dataclass(frozen=True, kw_only=True)
class TtsConfig:
    enabled: bool = True
    voice: str = "gmw/en-us"


@dataclass(frozen=True, kw_only=True)
class LimitsConfig:
    #: Largest request body (a 10 s 16 kHz WAV is 320 kB).
    max_body_bytes: int = 1_000_000
    #: Requests per client per minute (the page polls ~7 per second).
    rate_per_min: int = 1200
    session_ttl_s: float = 8 * 3600.0

    def __post_init__(self) -> None:
        for name in ("max_body_bytes", "rate_per_min", "session_ttl_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"limits.{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True, kw_only=True)
class UserConfig:
    name: str
    role: str = "operator"
    #: ``pbkdf2_sha256$<iterations>$<salt hex>$<hash hex>`` (see security.hash_password).
    password_hash: str = ""
    #: A plain password: development on the simulated backend only.
    password: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("users[].name must not be empty")
        if self.role not in ROLES:
            raise ConfigError(
                f"users[{self.name}].role {self.role!r} is unknown (allowed: {', '.join(ROLES)})"
            )
        if bool(self.password_hash) == bool(self.password):
            raise ConfigError(f"users[{self.name}] needs exactly one of password_hash, password")


def _default_users() -> tuple[UserConfig, ...]:
    return (
        UserConfig(name="operator", role="operator", password="operator"),
        UserConfig(name="supervisor", role="supervisor", password="supervisor"),
    )


@dataclass(frozen=True, kw_only=True)
class StationConfig:
    backend: str = "sim"
    seed: int = 0
    boxes: int = 10
    #: Who may work: shared (robot and person), robot (robot only) or human (person only).
    roles: str = "shared"
    log_dir: str = "logs/station"
    #: A calibration file (shelfmate calibrate; docs/hardware.md); "" for the design pose.
    calibration: str = ""
    bind: BindConfig = field(default_factory=BindConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    llm: LlmConfig = field(default_factory=LlmConfig)
    stt: SttConfig = field(default_factory=SttConfig)
    tts: TtsConfig = field(default_factory=TtsConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    users: tuple[UserConfig, ...] = field(default_factory=_default_users)

    def __post_init__(self) -> None:
        if self.backend not in ("sim", "real"):
            raise ConfigError(f"backend {self.backend!r} is unknown (allowed: sim, real)")
        if self.backend == "real":
            self._check_real()
        if self.roles not in ("shared", "robot", "human"):
            raise ConfigError(f"roles {self.roles!r} is unknown (allowed: shared, robot, human)")
        if not 1 <= self.boxes <= 40:
            raise ConfigError(f"boxes must be within 1-40, got {self.boxes}")
        if not self.users:
            raise ConfigError("users must list at least one user")
        names = [u.name for u in self.users]
        if len(set(names)) != len(names):
            raise ConfigError("users: names must be unique")
        if not any(u.role == "supervisor" for u in self.users):
            raise ConfigError("users must include a supervisor (only they may resume)")
        if self.calibration:
            try:
                load_calibration(Path(self.calibration))
            except CalibrationError as e:
                raise ConfigError(f"calibration: {e}") from e

    def _check_real(self) -> None:
        """The real cell needs the controller's address, a camera, a calibration, and
        no plain passwords."""
        if not self.arm.address:
            raise ConfigError("backend 'real' needs arm.address (the controller, host:port)")
        if not (self.camera.serial or self.camera.recording):
            raise ConfigError(
                "backend 'real' needs camera.serial (a RealSense) or camera.recording (a .db3)"
            )
        if not self.calibration:
            raise ConfigError(
                "backend 'real' needs calibration (a file from `shelfmate calibrate`): the "
                "design pose is not where a real camera and arm stand"
            )
        plain = [u.name for u in self.users if u.password]
        if plain:
            raise ConfigError(
                f"users {', '.join(plain)}: plain passwords are for the simulated backend; "
                "give password_hash instead (docs/hardware.md says how to make one)"
            )

    def load_calibration(self) -> Calibration | None:
        """The station's calibration (validated at start), or None for the design pose."""
        return load_calibration(Path(self.calibration)) if self.calibration else None

    @property
    def log_path(self) -> Path | None:
        return Path(self.log_dir) if self.log_dir else None

    def host_allowed(self) -> set[str]:
        return {self.bind.host, "localhost", "127.0.0.1", "[::1]", *self.bind.allowed_hosts}


def config_from_mapping(data: dict[str, Any]) -> StationConfig:
    return from_mapping(StationConfig, data, "station")


def load_config(path: str | Path | None, **overrides: Any) -> StationConfig:
    """The station config from a TOML file (or defaults), with CLI overrides on top."""
    data: dict[str, Any] = {}
    if path is not None:
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{path}: not valid TOML ({e})") from e
    bind = dict(data.get("bind", {}))
    for key in ("host", "port"):
        if overrides.get(key) is not None:
            bind[key] = overrides[key]
    if bind:
        data["bind"] = bind
    if overrides.get("seed") is not None:
        data["seed"] = overrides["seed"]
    return config_from_mapping(data)
