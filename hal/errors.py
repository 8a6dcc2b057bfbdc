"""Typed errors of the hardware abstraction layer.

Every device raises these, whatever the backend, so callers handle one
hierarchy. Each error is also a builtin where one fits::

    Exception
    └── HalError
        ├── ConfigError (ValueError)            a bad config field; names the field
        │   └── UnknownBackendError             lists the valid backend names
        ├── BackendUnavailable (ImportError)    an optional SDK is not installed
        ├── LifecycleError (RuntimeError)       a call not allowed in this state
        │   ├── NotConfiguredError
        │   └── NotActiveError
        ├── DeviceError                         the device reported a failure
        │   ├── DeviceTimeout (TimeoutError)    no answer in time
        │   ├── CommsLost (ConnectionError)     the link is down until reconfigured
        │   ├── ProtectiveStop                  the arm stopped itself; needs reset_fault()
        │   │   └── EmergencyStop               someone pressed the cell's e-stop button
        │   ├── VacuumLost                      the suction cup lost its grip
        │   ├── UnreachableError (ValueError)   a pose the arm cannot reach
        │   └── TaskRefused                     the (simulated) person cannot do that
        └── CameraError
            ├── FrameDropped                    this read produced no frame
            ├── NoFrameError                    no frame captured yet
            └── StaleFrameError                 the newest frame is older than allowed
"""

from __future__ import annotations


class HalError(Exception):
    """Base of every HAL error."""


class ConfigError(HalError, ValueError):
    """A configuration value is invalid; the message names the field."""


class UnknownBackendError(ConfigError):
    """The backend name is not registered; the message lists the valid names."""


class BackendUnavailable(HalError, ImportError):
    """The backend's SDK is missing; the message says what to install."""


class LifecycleError(HalError, RuntimeError):
    """The call is not allowed in the device's current lifecycle state."""


class NotConfiguredError(LifecycleError):
    """The device must be configured first."""


class NotActiveError(LifecycleError):
    """The device must be active (commands are refused while inactive)."""


class DeviceError(HalError):
    """The device reported a failure."""


class DeviceTimeout(DeviceError, TimeoutError):
    """The device did not answer in time."""


class CommsLost(DeviceError, ConnectionError):
    """The link to the device is down; cleanup() and configure() again."""


class ProtectiveStop(DeviceError):
    """The arm stopped itself; a person must reset_fault() before it moves again."""


class EmergencyStop(ProtectiveStop):
    """The cell's emergency stop was pressed; release it, then reset_fault()."""


class VacuumLost(DeviceError):
    """The suction cup lost its grip on the box it held."""


class UnreachableError(DeviceError, ValueError):
    """The arm cannot reach the requested pose."""


class TaskRefused(DeviceError):
    """The simulated person cannot do the requested task (no such box, busy)."""


class CameraError(HalError):
    """Base of camera frame errors."""


class FrameDropped(CameraError):
    """The camera produced no frame for this read."""


class NoFrameError(CameraError):
    """No frame has been captured yet."""


class StaleFrameError(CameraError):
    """The newest frame is older than the caller allows."""
