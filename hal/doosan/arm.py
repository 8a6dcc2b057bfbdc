"""The Doosan H2515 arm over its DRL program: :class:`DoosanArm`.

``configure()`` connects to the program (hal/doosan/drl/shelfmate_server.drl) and
checks that it is the version this client speaks and is set up as the config says
(TCP name and offset, the suction's I/O): a mismatch refuses to configure, naming
both values. ``activate()`` arms it; a new connection always starts disarmed.

Reads are cheap: ``state()`` and ``check()`` convert the newest state the link's
reader kept (no round trip). Moves are the program's async ``amovel``/``amovej``;
``stop()`` goes out on its own path at once (no lock shared with a waiting call).
Units are converted here: metres, quaternions and the shelf frame in the HAL;
millimetres, ZYZ degrees and the robot's base frame on the wire.

Faults: the robot's stop states latch ProtectiveStop (EMERGENCY_STOP latches
EmergencyStop); link silence beyond ``client_timeout_ms`` latches CommsLost; both
until a person resets (and, for the link, reconfigures).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from core.frames import Pose
from hal.clock import Clock
from hal.doosan.link import ControllerRefused, DrlLink, LinkConfig
from hal.doosan.link_process import ProcessLink
from hal.doosan.protocol import EMERGENCY_STOP, STOP_STATES, ControllerState, Hello
from hal.doosan.units import pose_to_posx, posx_to_pose
from hal.errors import (
    CommsLost,
    ConfigError,
    DeviceTimeout,
    EmergencyStop,
    ProtectiveStop,
    UnreachableError,
)
from hal.faults import FaultConfig
from hal.interfaces import Arm, FaultLatch
from hal.kinematics import H2515_HOME_Q_DEG, H2515_JOINT_SPEED_DEG_S, ArmSpec, Vec
from hal.lifecycle import State
from hal.types import ArmState

PROGRAM_VERSION = "shelfmate-drl 1"


@dataclass(frozen=True, kw_only=True)
class DoosanArmConfig:
    """The arm's controller and how this cell is set up. Units in the names."""

    host: str = "192.168.137.100"
    port: int = 20002
    connect_timeout_s: float = 2.0
    reply_timeout_ms: float = 300.0
    #: The link is lost when the controller sent nothing for this long.
    client_timeout_ms: float = 250.0
    #: A state request (which is also the heartbeat) every this often.
    heartbeat_ms: float = 20.0
    #: Run the link (heartbeats, reader) in its own process, out of this process's GIL
    #: (hal/doosan/link_process.py); it closes the link when this process stops
    #: answering for ``host_timeout_ms``.
    link_process: bool = True
    host_timeout_ms: float = 1000.0
    #: The robot's base in the shelf frame (used when no calibration is given).
    base_m: tuple[float, float, float] = (0.5, -0.95, 0.40)
    #: A calibration's T_shelf_base (rows); it wins over ``base_m``.
    calibrated_T_shelf_base: tuple[tuple[float, ...], ...] | None = None
    #: What the program must report (its TCP_NAME and TCP_OFFSET_MM settings).
    tcp_name: str = "suction"
    tcp_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The suction's wiring on the controller (VALVE_DO / VACUUM_DI in the program).
    valve_do: int = 1
    vacuum_di: int = 1
    joint_speed_deg_s: tuple[float, ...] = H2515_JOINT_SPEED_DEG_S
    tcp_speed_cap_mps: float = 0.25
    home_q_deg: tuple[float, ...] = H2515_HOME_Q_DEG
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not self.host:
            raise ConfigError("host must be the controller's address")
        if not 0 < self.port < 65536 or self.port == 12345:
            raise ConfigError(
                f"port must be within 1-65535 and not 12345 (the pendant's), got {self.port}"
            )
        for name in (
            "connect_timeout_s",
            "reply_timeout_ms",
            "client_timeout_ms",
            "heartbeat_ms",
            "host_timeout_ms",
        ):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.heartbeat_ms * 2 > self.client_timeout_ms:
            raise ConfigError(
                f"heartbeat_ms ({self.heartbeat_ms}) must be at most half of client_timeout_ms "
                f"({self.client_timeout_ms})"
            )
        for name in ("valve_do", "vacuum_di"):
            if not 1 <= getattr(self, name) <= 16:
                raise ConfigError(f"{name} must be a digital I/O index 1-16")
        if len(self.joint_speed_deg_s) != 6 or len(self.home_q_deg) != 6:
            raise ConfigError("joint_speed_deg_s and home_q_deg need 6 values")
        if not 0 < self.tcp_speed_cap_mps <= 0.25:
            raise ConfigError(
                f"tcp_speed_cap_mps must be within (0, 0.25] (the program caps it at 0.25 "
                f"anyway), got {self.tcp_speed_cap_mps}"
            )
        T = self.calibrated_T_shelf_base
        if T is not None and (len(T) != 4 or any(len(r) != 4 for r in T)):
            raise ConfigError("calibrated_T_shelf_base must be 4 rows of 4 numbers")

    def T_shelf_base(self) -> Vec:
        if self.calibrated_T_shelf_base is not None:
            return np.asarray(self.calibrated_T_shelf_base, dtype=np.float64)
        T = np.eye(4)
        T[:3, 3] = self.base_m
        return T

    def link(self) -> LinkConfig:
        return LinkConfig(
            host=self.host,
            port=self.port,
            connect_timeout_s=self.connect_timeout_s,
            reply_timeout_s=self.reply_timeout_ms / 1000,
            silence_timeout_s=self.client_timeout_ms / 1000,
            heartbeat_s=self.heartbeat_ms / 1000,
        )


def check_hello(hello: Hello, config: DoosanArmConfig) -> None:
    """Refuse a program that is not set up as this cell's config says."""
    wrong = []
    if hello.version != PROGRAM_VERSION:
        wrong.append(f"program version {hello.version!r} (this client speaks {PROGRAM_VERSION!r})")
    if hello.tcp_name != config.tcp_name:
        wrong.append(f"TCP {hello.tcp_name!r} (config tcp_name {config.tcp_name!r})")
    off = np.asarray(hello.tcp_offset_mm) - np.asarray(config.tcp_offset_mm)
    if float(np.abs(off).max()) > 0.5:
        wrong.append(
            f"TCP offset {hello.tcp_offset_mm} mm (config tcp_offset_mm {config.tcp_offset_mm})"
        )
    if (hello.valve_do, hello.vacuum_di) != (config.valve_do, config.vacuum_di):
        wrong.append(
            f"suction on DO {hello.valve_do} / DI {hello.vacuum_di} (config valve_do "
            f"{config.valve_do}, vacuum_di {config.vacuum_di})"
        )
    if wrong:
        raise ConfigError(
            "arm: the controller's program is not set up as the config says: "
            + "; ".join(wrong)
            + ". Fix the program's settings on the pendant or the station config."
        )


class DoosanArm(Arm):
    """A Doosan arm driven through the shelfmate DRL program over TCP."""

    needs: ClassVar[tuple[str, ...]] = ("clock",)

    def __init__(self, config: DoosanArmConfig, clock: Clock) -> None:
        super().__init__(config.faults)
        self.config = config
        self.clock = clock
        self.T_shelf_base = config.T_shelf_base()
        self.link: DrlLink | ProcessLink | None = None
        self._latch = FaultLatch()
        self._motion_id = 0
        self._move_seq = 0  # seq of the last move the controller acked
        self._stop_sent_s = 0.0  # when the last stop went out (time.monotonic())

    # --- lifecycle ---------------------------------------------------------------
    def _on_configure(self) -> None:
        link: DrlLink | ProcessLink
        if self.config.link_process:
            link = ProcessLink(
                self.config.link(), name="arm", host_timeout_s=self.config.host_timeout_ms / 1000
            )
        else:
            link = DrlLink(self.config.link(), name="arm")
        hello = link.open()
        try:
            check_hello(hello, self.config)
            link.wait_state_after(time.monotonic(), timeout_s=self.config.connect_timeout_s)
        except BaseException:
            link.close()
            raise
        self.link = link
        self._latch.clear()
        self._move_seq = 0  # a new session numbers its moves afresh

    def _on_activate(self) -> None:
        self.connected_link().request("arm")

    def _on_deactivate(self) -> None:
        link = self.link
        if link is not None and link.lost is None:
            # A link that drops meanwhile has stopped the arm already (the watchdog).
            with contextlib.suppress(CommsLost, DeviceTimeout):
                link.request("disarm")

    def _on_cleanup(self) -> None:
        link, self.link = self.link, None
        if link is not None:
            link.close()

    def connected_link(self) -> DrlLink | ProcessLink:
        if self.link is None:
            raise CommsLost("arm: not connected; configure() first")
        return self.link

    # --- reads ------------------------------------------------------------------------
    def spec(self) -> ArmSpec:
        c = self.config
        T = self.T_shelf_base
        return ArmSpec(
            base_m=(float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
            joint_speed_deg_s=c.joint_speed_deg_s,
            tcp_speed_cap_mps=c.tcp_speed_cap_mps,
            home_q_deg=c.home_q_deg,
        )

    def state(self) -> ArmState:
        with self._lock:
            self._require_configured("state")
            st = self._observe()
            age_s = time.monotonic() - st.received_s
            return ArmState(
                t_s=self.clock.now() - age_s,
                q_rad=tuple(math.radians(v) for v in st.posj_deg),
                tcp=posx_to_pose(st.posx, self.T_shelf_base),
                moving=st.motion != 0 or st.move_seq < self._move_seq,
                motion_id=self._motion_id,
                fault=self._latch.name,
            )

    def check(self) -> None:
        with self._lock:
            self._require_configured("check")
            self._observe()
            self._latch.check()

    def reset_fault(self) -> None:
        """A person's decision: clear the latch, and the program's once the robot allows.

        The program refuses while the robot is still in a stop state (an emergency stop
        not released, a protective stop the controller has not reset): then the fault
        stays latched, saying so.
        """
        with self._lock:
            self._latch.clear()
            link = self.link
            if link is None or link.lost is not None:
                return
            try:
                link.request("reset")
                # What is read next must show the reset, not a state from before it.
                link.wait_state_after(time.monotonic(), self.config.reply_timeout_ms / 1000)
            except ControllerRefused as e:
                self._latch.set(ProtectiveStop(f"arm: {e}"))

    def _observe(self) -> ControllerState:
        """The newest state; latch what it shows (a stop, a lost link)."""
        link = self.connected_link()
        try:
            st = link.latest()
            if st.requested_s <= self._stop_sent_s:  # the first read after a stop shows it
                st = link.wait_state_after(self._stop_sent_s, self.config.reply_timeout_ms / 1000)
        except CommsLost as e:
            self._latch.set(e)
            raise
        stopped = st.fault or (st.robot_state if st.robot_state in STOP_STATES else 0)
        if stopped == EMERGENCY_STOP:
            self._latch.set(EmergencyStop("arm: emergency stop pressed on the cell"))
        elif stopped:
            self._latch.set(
                ProtectiveStop(f"arm: the controller stopped the robot ({st.state_name})")
            )
        return st

    # --- commands ------------------------------------------------------------------------
    def move_linear(self, target: Pose, *, speed_mps: float | None = None) -> int:
        with self._lock:
            self._begin("move_linear")
            cap = self.config.tcp_speed_cap_mps
            speed = min(speed_mps or cap, cap)
            if speed <= 0:
                raise ValueError(f"speed_mps must be > 0, got {speed_mps}")
            posx = pose_to_posx(target, self.T_shelf_base)
            return self._move("movel", *posx, speed * 1000.0)

    def move_joint(self, q_rad: tuple[float, ...], *, speed_frac: float = 1.0) -> int:
        with self._lock:
            self._begin("move_joint")
            if len(q_rad) != 6 or not 0 < speed_frac <= 1:
                raise ValueError("move_joint needs 6 angles and 0 < speed_frac <= 1")
            vel = [v * speed_frac for v in self.config.joint_speed_deg_s]
            return self._move("movej", *(math.degrees(q) for q in q_rad), *vel)

    def _begin(self, method: str) -> None:
        self._require_active(method)
        self._observe()
        self._latch.check()

    def _move(self, word: str, *args: float) -> int:
        if not all(math.isfinite(a) for a in args):
            raise ValueError(f"arm: {word} needs finite numbers, got {args}")
        t_asked = time.monotonic()
        try:
            reply = self.connected_link().request(word, *args)
        except ControllerRefused as e:
            if e.code == "workspace":
                raise UnreachableError(f"arm: {e}") from e
            raise
        except CommsLost as e:
            self._latch.set(e)
            raise
        self._move_seq = reply.seq
        self._motion_id += 1
        if self._stop_sent_s >= t_asked:
            # A stop() raced this move and may have reached the controller first: stop
            # again, so that the move cannot outlast the stop by more than a round trip.
            self.stop()
        return self._motion_id

    def stop(self) -> None:
        """Stop at once; never waits for a reply or for another call (no device lock)."""
        if self.lifecycle in (State.UNCONFIGURED, State.FINALIZED):
            return
        link = self.link
        if link is None:
            return
        # No link: the program's watchdog has stopped the arm already.
        with contextlib.suppress(CommsLost):
            self._stop_sent_s = link.send_nowait("stop")
