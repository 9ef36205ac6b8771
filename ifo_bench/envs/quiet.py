"""Silencing what PyBullet's C code prints on import and on every connect.

PyBullet writes ``pybullet build time: ...`` (stderr) and ``argv[0]=`` (stdout) straight
from C, which would litter every table and log ifo-bench prints.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

_libc: ctypes.CDLL | None
try:
    _libc = ctypes.CDLL(None)
except OSError:  # pragma: no cover - platforms without a C library handle
    _libc = None


@contextlib.contextmanager
def c_output_silenced():
    """Send file descriptors 1 and 2 to /dev/null for the duration, flushing C buffers around it."""
    if _libc is None:
        yield
        return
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
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
