"""Opening recordings: the native rerun viewer, or the web viewer for machines without a display."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Callable
from urllib.parse import quote

from twoarm_mj.errors import ConfigError, UserFacingError

__all__ = ["resolve_recording", "has_display", "open_viewer", "serve_web", "web_url"]


def resolve_recording(target: Path) -> Path:
    """``recording.rrd`` of a run folder, or the .rrd file itself."""
    path = target / "recording.rrd" if target.is_dir() else target
    if not path.is_file():
        what = "has no recording.rrd" if target.is_dir() else "does not exist"
        raise ConfigError([f"view: '{target}' {what}; pass a run folder or a .rrd file"])
    if path.suffix != ".rrd":
        raise ConfigError([f"view: '{target}' is not a .rrd file or a run folder"])
    return path


def has_display() -> bool:
    """Whether a native window can open (always on macOS and Windows; X11 or Wayland on Linux)."""
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _rerun(*args: str) -> list[str]:
    return [sys.executable, "-m", "rerun", *args]


def open_viewer(rrd: Path) -> None:
    """Start the native viewer on ``rrd`` and return (the viewer keeps running)."""
    if not has_display():
        raise UserFacingError(f"no display to open the viewer on; `twoarm-mj view {rrd} --web` serves it to a browser")
    subprocess.Popen(_rerun(str(rrd)), start_new_session=True)


def web_url(port: int, grpc_port: int, host: str = "127.0.0.1") -> str:
    return f"http://{host}:{port}/?url={quote(f'rerun+http://{host}:{grpc_port}/proxy', safe='')}"


def serve_web(rrd: Path, *, port: int, bind: str, say: Callable[[str], None], grpc_port: int | None = None) -> int:
    """Serve ``rrd`` with rerun's web viewer until interrupted; returns the server's exit status."""
    grpc_port = grpc_port or port + 1
    cmd = _rerun("--serve-web", "--web-viewer-port", str(port), "--port", str(grpc_port), "--bind", bind, str(rrd))
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    # its own process group: `python -m rerun` runs the real binary as a child, and stopping
    # the group stops both
    posix = os.name == "posix"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=posix)
    say(f"serving {rrd} at {web_url(port, grpc_port, host)}  (Ctrl-C stops)")

    def stop(signum, frame):  # SIGTERM too, so the server never outlives this process
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if posix:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        elif proc.poll() is None:
            proc.terminate()
        proc.wait()
