"""Opening recordings: the native rerun viewer, or the web viewer for machines without a display.

``serve_web`` runs ``python -m rerun --serve-web`` in its own process group: the page on
``--port`` PORT and rerun's gRPC data server on PORT + 1. It checks the options and both ports
before it starts anything, says "serving" only once the server listens, and never leaves the
server running behind it.
"""

from __future__ import annotations

import errno
import ipaddress
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable
from urllib.parse import quote

from twoarm_mj.errors import ConfigError, UserFacingError

__all__ = ["resolve_recording", "has_display", "open_viewer", "check_web_options", "serve_web", "web_url"]

START_TIMEOUT_S = 20.0  # how long the web viewer may take to listen
_POSIX = os.name == "posix"
_BIND_ALLOWED = ("allowed: 127.0.0.1 (this machine only, the default), an address of this machine, "
                 "or 0.0.0.0 / :: (all interfaces)")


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
    """The address to open in a browser: the page, told where the gRPC data server is."""
    host = f"[{host}]" if ":" in host else host  # an IPv6 address
    return f"http://{host}:{port}/?url={quote(f'rerun+http://{host}:{grpc_port}/proxy', safe='')}"


def _bind_socket(family: int, ip: str, port: int, reuse: bool = False) -> None:
    """Bind a TCP socket to ``ip:port`` and close it; raises the OSError if it cannot be bound."""
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, int(reuse))
        if family == socket.AF_INET6 and hasattr(socket, "IPV6_V6ONLY"):
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 0)  # `::` is IPv6 and IPv4, as for rerun
        sock.bind((ip, port))


def _resolve_bind(bind: str) -> tuple[int, str]:
    """``--bind`` as (address family, IP address); raises ValueError naming the option if it is unusable."""
    try:
        infos = socket.getaddrinfo(bind, None, 0, socket.SOCK_STREAM) if bind.strip() else []
    except (OSError, UnicodeError, ValueError):  # gaierror is an OSError; ValueError: a NUL in it
        infos = []
    infos = [i for i in infos if i[0] in (socket.AF_INET, socket.AF_INET6)]
    if not infos:
        raise ValueError(f"--bind: got {bind!r}, which is neither an IP address nor a host name that resolves; "
                         f"{_BIND_ALLOWED}")
    family, _, _, _, addr = sorted(infos, key=lambda i: i[0] != socket.AF_INET)[0]  # IPv4 first
    ip = addr[0]
    try:
        _bind_socket(family, ip, 0)
    except OSError as exc:
        local = exc.errno == errno.EADDRNOTAVAIL
        why = "which is not an address of this machine" if local else "which cannot be bound"
        shown = repr(bind) if bind == ip else f"{bind!r} ({ip})"
        raise ValueError(f"--bind: got {shown}, {why} ({exc.strerror}); {_BIND_ALLOWED}") from None
    return family, ip


def check_web_options(port: int, bind: str) -> tuple[int, str]:
    """Check ``--port`` and ``--bind`` before anything starts; returns ``--bind`` as (family, IP address).

    Raises:
        ConfigError: one line per bad option, naming it, the value and what is allowed.
    """
    problems = []
    if not 1 <= port <= 65534:
        problems.append(f"--port: got {port}; allowed: 1 to 65534 (the web viewer serves on PORT and its gRPC "
                        f"server on PORT + 1, which must be 65535 or less)")
    try:
        resolved = _resolve_bind(bind)
    except ValueError as exc:
        problems.append(str(exc))
    if problems:
        raise ConfigError(problems)
    return resolved


def _check_free(family: int, ip: str, port: int, role: str) -> None:
    """Raise UserFacingError if ``port`` on ``ip`` cannot be bound (SO_REUSEADDR off, so a listener counts).

    On Linux a port that fails only because of an earlier server's closing connections (TIME_WAIT)
    is free: rerun binds with SO_REUSEADDR, and Linux refuses that too while anything listens there.
    """
    try:
        _bind_socket(family, ip, port)
        return
    except OSError as exc:
        error = exc
    if error.errno == errno.EADDRINUSE and sys.platform.startswith("linux"):
        try:
            _bind_socket(family, ip, port, reuse=True)
            return
        except OSError:
            pass
    if error.errno == errno.EADDRINUSE:
        raise UserFacingError(f"port {port} on {ip} is in use ({role}); choose another --port")
    if error.errno == errno.EACCES:
        raise UserFacingError(f"port {port} on {ip} needs administrator rights ({error.strerror}); "
                              f"choose --port 1024 or above")
    raise UserFacingError(f"port {port} on {ip} cannot be bound ({error.strerror}); choose another --port")


def _public_host() -> str:
    """This machine's primary non-loopback IPv4 address (the one its default route uses), else its host name."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.connect(("10.255.255.255", 1))  # UDP: picks a route, sends nothing
            ip = sock.getsockname()[0]
        if not ipaddress.ip_address(ip).is_loopback and ip != "0.0.0.0":
            return ip
    except OSError:
        pass
    return socket.gethostname()


def _listens(family: int, ip: str, port: int) -> bool:
    try:
        with socket.socket(family, socket.SOCK_STREAM) as sock:
            sock.settimeout(1.0)
            sock.connect((ip, port))
        return True
    except OSError:
        return False


def _status(code: int) -> str:
    return f"killed by signal {-code}" if code < 0 else f"exited with status {code}"


def _did_not_start(proc: subprocess.Popen, log: Path) -> UserFacingError:
    return UserFacingError(f"the web viewer did not start: rerun {_status(proc.returncode)}; "
                           f"its last lines:\n{_tail(log)}")


def _tail(log: Path, lines: int = 6) -> str:
    """The last lines the server printed, without colour codes or log timestamps, indented."""
    try:
        with open(log, "rb") as fh:
            fh.seek(max(0, fh.seek(0, os.SEEK_END) - 65536))
            text = fh.read().decode("utf-8", "replace")
    except OSError:
        return "  (its output could not be read)"
    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text)
    kept = [re.sub(r"^\d{4}-\d\d-\d\dT[\d:.]+Z\s+", "", ln).rstrip() for ln in text.splitlines() if ln.strip()]
    return "\n".join(f"  {ln}" for ln in kept[-lines:]) or "  (it printed nothing)"


def _wait_group(proc: subprocess.Popen, seconds: float) -> bool:
    """Wait until no process of the server's group is left; False if some still are after ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        proc.poll()  # reap the wrapper, or its group never empties
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _stop(proc: subprocess.Popen) -> None:
    """Stop the server's process group (the ``python -m rerun`` wrapper and the binary it runs)."""
    if not _POSIX:
        if proc.poll() is None:
            proc.terminate()
    else:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            if _wait_group(proc, 5.0):
                break
    proc.wait()


def _sigterm(signum, frame):  # SIGTERM stops the server as Ctrl-C does
    raise KeyboardInterrupt


def serve_web(rrd: Path, *, port: int, bind: str, say: Callable[[str], None],
              warn: Callable[[str], None] = lambda line: print(line, file=sys.stderr)) -> None:
    """Serve ``rrd`` with rerun's web viewer on ``bind``: the page on ``port``, gRPC on ``port + 1``.

    Checks the options and that both ports are free before it starts anything, waits until the
    server listens, then ``say``s the address and serves until Ctrl-C or SIGTERM, which stop the
    server's process group and raise KeyboardInterrupt here. ``warn`` (stderr by default) gets the
    warning that a non-loopback ``bind`` exposes the unauthenticated viewer to the network.

    Raises:
        ConfigError: a bad ``--port`` or ``--bind``.
        UserFacingError: a port is in use, or the server did not start or stopped on its own
            (with the last lines it printed).
        KeyboardInterrupt: after Ctrl-C or SIGTERM, once the server is stopped.
    """
    family, ip = check_web_options(port, bind)
    grpc_port = port + 1
    _check_free(family, ip, port, "by another program; the web viewer needs it for its page")
    _check_free(family, ip, grpc_port, "by another program; the web viewer's gRPC server needs --port + 1")

    addr = ipaddress.ip_address(ip)
    everywhere = addr.is_unspecified
    host = _public_host() if everywhere else ip
    probe = ("::1" if family == socket.AF_INET6 else "127.0.0.1") if everywhere else ip
    fd, name = tempfile.mkstemp(prefix="twoarm-mj-view-", suffix=".log")
    os.close(fd)
    log = Path(name)
    try:
        previous = signal.signal(signal.SIGTERM, _sigterm)
    except ValueError:  # not the main thread: signals stay as they are
        previous = None
    proc = None
    try:
        with open(log, "ab") as out:  # append mode: reading the log never moves the server's writes
            cmd = _rerun("--serve-web", "--web-viewer-port", str(port), "--port", str(grpc_port), "--bind", ip,
                         str(rrd))
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                    env={**os.environ, "NO_COLOR": "1"}, start_new_session=_POSIX)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (_listens(family, probe, port) and _listens(family, probe, grpc_port)):
            if proc.poll() is not None:
                raise _did_not_start(proc, log)
            if time.monotonic() > deadline:
                raise UserFacingError(f"the web viewer did not listen on {ip}:{port} within {START_TIMEOUT_S:g} s, "
                                      f"so it was stopped; rerun's last lines:\n{_tail(log)}")
            time.sleep(0.1)
        if proc.poll() is not None:  # something else answered while rerun was failing
            raise _did_not_start(proc, log)
        if not addr.is_loopback:
            shown = bind if bind == ip else f"{bind} ({ip})"
            where = "listens on all interfaces" if everywhere else "is not a loopback address"
            reach = "this machine" if everywhere else ip
            warn(f"warning: --bind {shown} {where}, and the web viewer has no authentication: anyone who can "
                 f"reach {reach} on ports {port} and {grpc_port} can see the recording "
                 f"(--bind 127.0.0.1 keeps it to this machine)")
        say(f"serving {rrd} at {web_url(port, grpc_port, host)}  (Ctrl-C stops)")
        code = proc.wait()
        raise UserFacingError(f"the web viewer stopped on its own: rerun {_status(code)}; its last lines:\n"
                              f"{_tail(log)}")
    finally:
        if previous is not None:  # a second Ctrl-C or SIGTERM must not cut the stopping short
            interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if proc is not None:
            _stop(proc)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, interrupt)
        log.unlink(missing_ok=True)
