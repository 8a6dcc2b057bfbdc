"""Fault injection by configuration, for every simulated device (ros2_control style).

A device's config carries a :class:`FaultConfig`; the device asks its
:class:`FaultInjector` at each call whether to fail, so fault-injection tests need
no monkeypatching. Device-specific faults (dropped frames, protective stops,
vacuum loss) live in each device's config and are raised by the device.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from hal.errors import CommsLost, ConfigError, DeviceError, DeviceTimeout


@dataclass(frozen=True, kw_only=True)
class FaultConfig:
    """Generic faults.

    Attributes:
        fail_on: method name -> how many calls of it fail with DeviceError
            (``{"configure": 1}``: the first configure fails, the second works).
        timeout_on: method name -> how many calls of it raise DeviceTimeout.
        comms_lost_after_calls: after this many guarded calls the link drops and
            every call raises CommsLost until cleanup() and configure().
    """

    fail_on: Mapping[str, int] = field(default_factory=dict)
    timeout_on: Mapping[str, int] = field(default_factory=dict)
    comms_lost_after_calls: int | None = None

    def __post_init__(self) -> None:
        for name, table in (("fail_on", self.fail_on), ("timeout_on", self.timeout_on)):
            for method, n in table.items():
                if not isinstance(n, int) or n < 0:
                    raise ConfigError(f"{name}[{method!r}] must be an integer >= 0, got {n!r}")
        limit = self.comms_lost_after_calls
        if limit is not None and limit < 0:
            raise ConfigError(f"comms_lost_after_calls must be >= 0, got {limit}")


class FaultInjector:
    """Counts calls and raises the configured faults."""

    def __init__(self, config: FaultConfig, device: str) -> None:
        self._config = config
        self._device = device
        self._fail_left = dict(config.fail_on)
        self._timeout_left = dict(config.timeout_on)
        self._calls = 0
        self.comms_down = False

    def check(self, method: str) -> None:
        """Raise the fault configured for this call of ``method``, if any."""
        if self.comms_down and method not in _WIND_DOWN:  # recovery must stay possible
            raise CommsLost(
                f"{self._device}: link lost (injected); cleanup() and configure() again"
            )
        if self._fail_left.get(method, 0) > 0:
            self._fail_left[method] -= 1
            raise DeviceError(f"{self._device}: {method} failed (injected fault)")
        if self._timeout_left.get(method, 0) > 0:
            self._timeout_left[method] -= 1
            raise DeviceTimeout(f"{self._device}: {method} timed out (injected fault)")
        limit = self._config.comms_lost_after_calls
        if method not in _LIFECYCLE and limit is not None:
            self._calls += 1
            if self._calls > limit:
                self.comms_down = True
                raise CommsLost(f"{self._device}: link lost (injected) after {limit} calls")

    def reset_link(self) -> None:
        """The link comes back after cleanup(); the call budget starts again."""
        self.comms_down = False
        self._calls = 0


_LIFECYCLE = frozenset({"configure", "activate", "deactivate", "cleanup", "shutdown"})
_WIND_DOWN = frozenset({"deactivate", "cleanup", "shutdown"})
