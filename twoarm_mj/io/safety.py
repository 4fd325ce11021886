"""Writing a folder safely: one writer at a time, leftovers of killed writers, an atomic swap,
and Ctrl-C deferred while a finished result is being saved.

- :func:`locked` takes an exclusive lock on a target for a whole command (``flock`` on
  ``.<name>.lock`` beside it: the kernel releases it when the process dies, however it dies).
  A second writer fails at once, naming the process that holds it.
- :func:`clean_leftovers` (under the lock) deals with what a killed writer left beside the
  target: an unfinished ``.<name>.<pid>.tmp`` is removed, and a ``.<name>.<pid>.old`` (the
  previous folder moved aside during a replace) is put back if the target is missing, removed
  if the target is there. Only folders whose marker says twoarm-mj wrote them are touched.
- :func:`swap_into_place` replaces the target with the new folder in one atomic
  ``renameat2(RENAME_EXCHANGE)`` where Linux has it, so that the old or the new folder is
  always in place; elsewhere two renames with Ctrl-C and SIGTERM held until both are done,
  and the next command puts the old one back if a kill -9 fell between them.
- :class:`Interrupts` turns the first Ctrl-C into a request to stop at the next safe point
  (the finished part is then saved); a second press stops at once (the old folder stays).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from twoarm_mj.errors import ConfigError
from twoarm_mj.io.ownership import read_marker

__all__ = ["locked", "clean_leftovers", "swap_into_place", "Interrupts", "check_writable_target"]

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None


@contextlib.contextmanager
def locked(target: Path, option: str = "--out"):
    """Hold the exclusive lock of ``target`` (a path that may not exist yet) for the block."""
    target.parent.mkdir(parents=True, exist_ok=True)
    path = target.parent / f".{target.name}.lock"
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 500).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise ConfigError([f"{option}: '{target}' is being written by {holder}; wait for it to finish "
                               "or choose another path"]) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino  # not unlinked by a holder just now
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()} on {socket.gethostname()} ({' '.join(['twoarm-mj', *sys.argv[1:]])[:200]}, "
                 f"since {time.strftime('%H:%M:%S')})".encode())
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)  # releases the lock


def _pid_of(entry: Path) -> int | None:
    parts = entry.name.split(".")
    return int(parts[-2]) if len(parts) >= 4 and parts[-2].isdigit() else None


def clean_leftovers(target: Path, kind: str, say) -> None:
    """Resolve what killed writers left beside ``target`` (call it holding :func:`locked`)."""
    if not target.parent.is_dir():
        return
    prefix = f".{target.name}."
    for entry in sorted(target.parent.iterdir()):
        if not entry.name.startswith(prefix) or entry.suffix not in (".tmp", ".old") or _pid_of(entry) is None:
            continue
        marker = None if entry.is_symlink() or not entry.is_dir() else read_marker(entry)
        if marker is None or marker.get("kind") != kind:
            say(f"note: '{entry}' looks like a leftover but was not written by twoarm-mj; left as it is")
        elif entry.suffix == ".old" and not target.exists() and not target.is_symlink():
            os.replace(entry, target)
            say(f"note: put back '{target}', which a killed twoarm-mj had moved aside to '{entry.name}'")
        else:
            shutil.rmtree(entry)
            what = "an unfinished folder" if entry.suffix == ".tmp" else "the replaced folder"
            say(f"note: removed '{entry.name}', {what} a killed twoarm-mj left beside '{target.name}'")


def check_writable_target(target: Path, option: str = "--out") -> None:
    """Refuse a target that cannot be a folder of its own: '.', '..', the root, or one whose
    parent cannot be written (the parent is created if missing)."""
    if target.name in ("", ".", "..") or target.resolve() == Path.cwd() or target.resolve() in Path.cwd().parents:
        raise ConfigError([f"{option}: '{target}' is the current folder or one above it; give a new folder, "
                           f"e.g. {option} runs/mine"])
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError([f"{option}: cannot create '{target.parent}' ({exc.strerror}); choose another path"]) from None
    if not os.access(target.parent, os.W_OK | os.X_OK):
        raise ConfigError([f"{option}: cannot write in '{target.parent}' (permission denied); choose another path"])


def _renameat2():
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn


_EXCHANGE = _renameat2() if sys.platform == "linux" else None
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def swap_into_place(new: Path, target: Path, old: Path) -> None:
    """Put the folder ``new`` at ``target``; a folder already there ends up at ``old``."""
    if not target.exists():
        os.replace(new, target)
        return
    if _EXCHANGE is not None:
        if _EXCHANGE(_AT_FDCWD, os.fsencode(new), _AT_FDCWD, os.fsencode(target), _RENAME_EXCHANGE) == 0:
            os.replace(new, old)  # new now holds the old folder
            return
        if ctypes.get_errno() not in (errno.EINVAL, errno.ENOSYS, errno.EXDEV):
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()), str(target))
    held: list[int] = []  # Ctrl-C and SIGTERM wait until both renames are done
    main = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.signal(sig, lambda signum, frame: held.append(signum)) for sig in
                (signal.SIGINT, signal.SIGTERM)} if main else {}
    try:
        os.replace(target, old)
        os.replace(new, target)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for sig in held[:1]:  # act on what was held, as the handler in place would have
        handler = previous[sig]
        if callable(handler):
            handler(sig, None)
        elif handler == signal.SIG_DFL:
            raise KeyboardInterrupt if sig == signal.SIGINT else SystemExit(128 + sig)


class Interrupts:
    """Ctrl-C for a command that must keep finished work: the first press asks the work to stop
    at its next safe point (``requested`` is then True; a run stops after its current window of
    steps and is saved, marked interrupted) and says so; a second press stops at once
    (KeyboardInterrupt), keeping only what is already complete on disk."""

    def __init__(self, say, what: str = "stopping at the next safe point and keeping what is done"):
        self.say, self.what, self.presses = say, what, 0
        self._previous = None

    @property
    def requested(self) -> bool:
        return self.presses > 0

    def _handler(self, signum, frame) -> None:
        self.presses += 1
        if self.presses > 1:
            raise KeyboardInterrupt
        self.say(f"interrupted: {self.what} (Ctrl-C again to stop at once)")

    def __enter__(self) -> "Interrupts":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
