"""Writing files so that a kill never leaves half of one, and the same data gives the same bytes."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

_FIXED_DATE = (1980, 1, 1, 0, 0, 0)  # zip entries carry no wall-clock time


def sha256_of(path: Path) -> str:
    """The hex sha256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _temporary_file_beside(path: Path, tries: int = 3) -> tuple[int, str]:
    """A new temporary file in ``path``'s folder (made if missing). Made again if another
    process removes the folder in between: a run that ends removes its snapshot and the
    snapshots folder if that left it empty, while another run sharing it writes its first."""
    while True:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            return tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
        except FileNotFoundError:
            tries -= 1
            if tries == 0:
                raise


def atomic_write_bytes(path: Path, data: bytes | memoryview, *more: bytes | memoryview) -> None:
    """Write ``data`` (and ``more`` after it, without joining them in memory first) to
    ``path`` via a temporary file in the same folder and a rename. A symlink is followed
    (its target is rewritten), never replaced by a regular file."""
    path = Path(os.path.realpath(path))
    fd, tmp = _temporary_file_beside(path)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would make shipped data unreadable to others
        with os.fdopen(fd, "wb") as f:
            for chunk in (data, *more):
                f.write(chunk)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (:func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def deterministic_npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` (readable by ``np.load``) whose bytes depend on the arrays alone.

    ``np.savez_compressed`` stamps each member with the current time; this writes the
    same format with a fixed date and fixed compression settings.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue(), compresslevel=9)
    return buffer.getvalue()
