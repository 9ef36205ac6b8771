"""Landlock (Linux >= 5.13): the agent process restricts its own file access before any
agent code runs, and can never lift the restriction (nor can what it starts).

Read: everything except the frozen experts, the raw demo files, the checkout's git objects
(copies of both) and the simulator's model files (no private env can be built). Write:
only the temporary folders (``/tmp``, ``/dev/shm``, ``/var/tmp``), ``/dev`` and the folders
the harness names; the checkout, ``results/`` and ``leaderboard/`` are read-only. That holds
where the checkout itself lies in a temporary folder (a clone in ``/tmp``): what
:func:`protected_paths` names is left out of every temporary folder's write rights (Landlock
only adds rights, so such a folder is opened child by child around them). Where Landlock is
missing (another OS, an old kernel, a container that filters it) :func:`restrict` says so
and the run's row records ``sandbox=none``.
"""

from __future__ import annotations

import ctypes
import os
import struct
from pathlib import Path

_SYS_CREATE_RULESET, _SYS_ADD_RULE, _SYS_RESTRICT_SELF = 444, 445, 446  # x86-64 and arm64 share them
_PR_SET_NO_NEW_PRIVS = 38
_RULE_PATH_BENEATH = 1
_EXECUTE, _WRITE_FILE, _READ_FILE, _READ_DIR = 1 << 0, 1 << 1, 1 << 2, 1 << 3
_V1_ALL = (1 << 13) - 1  # execute .. make_sym
_REFER, _TRUNCATE = 1 << 13, 1 << 14
_FILE_RIGHTS = _EXECUTE | _WRITE_FILE | _READ_FILE | _TRUNCATE
_READ = _EXECUTE | _READ_FILE | _READ_DIR
WRITABLE = ("/tmp", "/dev/shm", "/dev", "/var/tmp")


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def abi_version() -> int:
    """The kernel's Landlock ABI version (0: none)."""
    if not hasattr(os, "uname") or os.uname().sysname != "Linux" or os.uname().machine not in ("x86_64", "aarch64"):
        return 0
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    version = libc.syscall(_SYS_CREATE_RULESET, None, ctypes.c_size_t(0), ctypes.c_uint32(1))
    return max(0, int(version))


def hidden_paths() -> list[Path]:
    """What the agent process may not read: the expert and demo files, git objects of the
    checkout ifo-bench runs from, and the simulator's model files."""
    import ifo_bench

    data = Path(ifo_bench.__file__).resolve().parent / "data"
    hidden = [data / "experts", data / "demos"]
    for folder in data.parents:
        if (folder / ".git").exists():
            hidden += git_folders(folder / ".git")
            break
    try:
        import pybullet_data

        hidden.append(Path(pybullet_data.getDataPath()).resolve())
    except ImportError:  # pragma: no cover - pybullet is a dependency
        pass
    return [path for path in hidden if path.exists()]


def git_folders(dot_git: Path) -> list[Path]:
    """The folders holding a checkout's git objects: its ``.git`` folder, or for a worktree
    (whose ``.git`` is a file ``gitdir: PATH``) that file, its git folder and the repository's
    common one, where the objects are."""
    if dot_git.is_dir():
        return [dot_git]
    folders = [dot_git]
    try:
        line = dot_git.read_text().strip()
    except OSError:
        return folders
    if line.startswith("gitdir:"):
        gitdir = (dot_git.parent / line.removeprefix("gitdir:").strip()).resolve()
        folders.append(gitdir)
        try:
            folders.append((gitdir / (gitdir / "commondir").read_text().strip()).resolve())
        except OSError:
            pass
    return folders


def protected_paths() -> list[Path]:
    """What no temporary folder's write rights reach: the hidden paths, the folder that holds
    the ``ifo_bench`` package (the checkout, with its ``results/`` and ``leaderboard/``, or
    ``site-packages``) and the working directory (where results are written by default)."""
    import ifo_bench

    package_root = Path(ifo_bench.__file__).resolve().parent.parent
    return [path.resolve() for path in (*hidden_paths(), package_root, Path.cwd()) if path.exists()]


def _around(folder: Path, excluded: list[Path]):
    """Walk ``folder`` around ``excluded`` (Landlock's rights on a folder hold for all beneath
    it, and can only be added): ``(path, True)`` for each largest part that holds none of them,
    ``(path, False)`` for each folder above one; nothing from beneath an excluded path."""
    inside = [p for p in excluded if p == folder or folder in p.parents]
    if not inside:
        yield folder, True
        return
    if folder in inside:
        return
    yield folder, False
    try:
        children = list(folder.iterdir())
    except OSError:
        return
    for child in children:
        if child.is_symlink():
            continue  # its target is covered where it lies
        yield from _around(child, excluded)


def _read_rules(folder: Path, hidden: list[Path]):
    """``(path, rights)`` rules that let everything under ``folder`` be read except the
    files under ``hidden``. A folder above a hidden one may still be listed (Python's
    import system and package metadata list ``site-packages``; names are no secret)."""
    for path, whole in _around(folder, hidden):
        yield path, _READ if whole else _READ_DIR


def _write_rules(folder: Path, protected: list[Path]):
    """The paths under ``folder`` to open for writing so that everything there may be written
    except beneath ``protected`` and in the folders above a protected one (no file can be
    made or removed there; where the read rules allow it, it can still be read and listed)."""
    return [path for path, whole in _around(folder, protected) if whole]


def restrict(extra_writable: tuple[str, ...] = ()) -> str:
    """Restrict this process as the module's docstring says; returns ``"landlock-vN"``, or
    ``"none"`` where this system cannot (nothing is then restricted)."""
    abi = abi_version()
    if abi < 1:
        return "none"
    handled = _V1_ALL | (_REFER if abi >= 2 else 0) | (_TRUNCATE if abi >= 3 else 0)
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    attr = struct.pack("<Q", handled)
    ruleset = libc.syscall(_SYS_CREATE_RULESET, ctypes.c_char_p(attr), ctypes.c_size_t(len(attr)), ctypes.c_uint32(0))
    if ruleset < 0:
        return "none"

    def allow(path: Path, rights: int) -> None:
        try:
            fd = os.open(path, os.O_PATH | os.O_CLOEXEC)
        except OSError:
            return
        try:
            if not path.is_dir():
                rights &= _FILE_RIGHTS
            rule = struct.pack("<Qi", rights & handled, fd)
            libc.syscall(_SYS_ADD_RULE, ctypes.c_int(ruleset), ctypes.c_int(_RULE_PATH_BENEATH), ctypes.c_char_p(rule),
                         ctypes.c_uint32(0))
        finally:
            os.close(fd)

    try:
        for path, rights in _read_rules(Path("/"), [h.resolve() for h in hidden_paths()]):
            allow(path, rights)
        protected = protected_paths()
        for folder in WRITABLE:
            if os.path.exists(folder):
                for path in _write_rules(Path(folder).resolve(), protected):
                    allow(path, handled)
        for path in extra_writable:  # named by the harness: writable whatever they lie in
            if os.path.exists(path):
                allow(Path(path), handled)
        if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
            return "none"
        if libc.syscall(_SYS_RESTRICT_SELF, ctypes.c_int(ruleset), ctypes.c_uint32(0)) != 0:
            return "none"
    finally:
        os.close(ruleset)
    return f"landlock-v{abi}"
