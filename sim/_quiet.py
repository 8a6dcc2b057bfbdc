"""Silence C-level writes to stdout and stderr (PyBullet prints from C at import and connect)."""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

_libc = ctypes.CDLL(None)


@contextmanager
def quiet_c_output() -> Iterator[None]:
    """Send fds 1 and 2 to /dev/null for the block, flushing C's buffers on both sides.

    Only for calls whose C output is noise (PyBullet's build banner and argv dump),
    so that ``--json`` output stays one object and errors stay one line.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    _libc.fflush(None)
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _libc.fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
