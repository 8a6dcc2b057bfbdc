"""The Doosan driver against an emulated controller on the simulated cell (a dry run).

:class:`EmulatedDoosanArm` is the real :class:`~hal.doosan.arm.DoosanArm` client,
talking over loopback TCP to the shipped DRL program, which runs on an
:class:`~hal.doosan.emulator.controller.EmulatedController` whose robot is the
simulated arm and cup in the ground-truth world (:class:`SimCellRobot`). The rig's
camera sees what that arm does; the suction backend ``doosan`` reads its vacuum
switch through the program. It runs on the wall clock: the program's watchdog and
the client's timeouts are real time.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace

from hal.clock import Clock
from hal.doosan.arm import DoosanArm, DoosanArmConfig
from hal.doosan.emulator.controller import EmulatedController
from hal.doosan.emulator.sim_robot import SimCellRobot
from hal.errors import ConfigError
from hal.sim.arm import SimArm, SimArmConfig, believed_base_m
from hal.sim.runtime import SimRuntime
from hal.sim.suction import SimSuction, SimSuctionConfig


@dataclass(frozen=True, kw_only=True)
class EmulatedDoosanArmConfig:
    """The simulated arm under the emulated controller, and the link's timing."""

    seed: int = 0
    calibration_error_m: float = 0.002
    calibration_error_deg: float = 0.1
    calibrated_T_shelf_base: tuple[tuple[float, ...], ...] | None = None
    #: Looser than on a real controller (200 / 250 ms): here the program shares the
    #: simulation's process and GIL, which a physics catch-up or a render holds for
    #: longer than that (the real-time targets are measured on a separate process).
    watchdog_ms: int = 1000
    client_timeout_ms: float = 1000.0
    heartbeat_ms: float = 20.0
    reply_timeout_ms: float = 300.0
    vacuum_loss_after_s: float | None = None

    def __post_init__(self) -> None:
        if not 20 <= self.watchdog_ms <= 5000:
            raise ConfigError(f"watchdog_ms must be within 20-5000, got {self.watchdog_ms}")


class EmulatedDoosanArm(DoosanArm):
    """DoosanArm whose controller is emulated in this process, on the simulated cell."""

    needs = ("runtime", "clock")

    def __init__(self, config: EmulatedDoosanArmConfig, runtime: SimRuntime, clock: Clock) -> None:
        sim_cfg = SimArmConfig(
            seed=config.seed,
            calibration_error_m=config.calibration_error_m,
            calibration_error_deg=config.calibration_error_deg,
            calibrated_T_shelf_base=config.calibrated_T_shelf_base,
        )
        self.sim_arm = SimArm(sim_cfg, runtime)
        self.sim_suction = SimSuction(
            SimSuctionConfig(vacuum_loss_after_s=config.vacuum_loss_after_s), runtime, self.sim_arm
        )
        self.emulated = config
        self.controller: EmulatedController | None = None
        client = DoosanArmConfig(
            host="127.0.0.1",
            base_m=believed_base_m(sim_cfg),
            calibrated_T_shelf_base=config.calibrated_T_shelf_base,
            client_timeout_ms=config.client_timeout_ms,
            heartbeat_ms=config.heartbeat_ms,
            reply_timeout_ms=config.reply_timeout_ms,
        )
        super().__init__(client, clock)

    def _on_configure(self) -> None:
        for dev in (self.sim_arm, self.sim_suction):
            dev.configure()
            dev.activate()
        robot = SimCellRobot(self.sim_arm, self.sim_suction)
        settings = {"WATCHDOG_MS": self.emulated.watchdog_ms}
        self.controller = EmulatedController(settings=settings, robot=robot).start()
        self.config = replace(self.config, port=self.controller.port)
        super()._on_configure()

    def _on_cleanup(self) -> None:
        with contextlib.ExitStack() as stack:
            stack.callback(self.sim_arm.shutdown)
            stack.callback(self.sim_suction.shutdown)
            controller, self.controller = self.controller, None
            if controller is not None:
                stack.callback(controller.halt)
            super()._on_cleanup()
