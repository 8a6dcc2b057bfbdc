"""Typed errors of the logbook. Each is also a builtin where one fits::

Exception
└── LogbookError
    ├── LogbookConfigError (ValueError)     a bad RecorderConfig field; names the field
    ├── PayloadError (ValueError)           a message the recorder cannot write (unknown
    │                                       topic without schema, bad image, bad time)
    ├── RecorderClosedError (RuntimeError)  write() after close()
    ├── RecorderFailedError (OSError)       the writer thread failed (disk full, ...);
    │                                       the recorder refuses further writes
    └── LogReadError (ValueError)           not an MCAP file, or no segments at that path
"""

from __future__ import annotations


class LogbookError(Exception):
    """Base of every logbook error."""


class LogbookConfigError(LogbookError, ValueError):
    """A configuration value is invalid; the message names the field and the allowed values."""


class PayloadError(LogbookError, ValueError):
    """A message that cannot be recorded; the message says which topic and why."""


class RecorderClosedError(LogbookError, RuntimeError):
    """The recorder was closed; nothing more can be written."""


class RecorderFailedError(LogbookError, OSError):
    """The writer thread failed; the first failure is the ``__cause__``."""


class LogReadError(LogbookError, ValueError):
    """The path holds no readable MCAP log."""
