"""`twoarm-mj view`: the native viewer's checks, and the web viewer's options, ports, start-up and stopping.

The web tests start real servers (`python -m twoarm_mj view ... --web`) in subprocesses on free
ports and always stop them; the start-up and crash paths use a stand-in for rerun.
"""

from __future__ import annotations

import http.client
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from conftest import run_config
from twoarm_mj import cli
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.io import viewer
from twoarm_mj.io.recording import write_recording

runner = CliRunner()
posix_only = pytest.mark.skipif(os.name != "posix", reason="signals and process groups as on POSIX")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run folder holding the recording of a short run."""
    result = run_config("fig3_critical")
    folder = tmp_path_factory.mktemp("run")
    write_recording(result, evaluate(result), folder / "recording.rrd")
    return folder


def _free_pair(host: str = "127.0.0.1") -> int:
    """A port PORT with PORT + 1 free as well on ``host``, found by binding to port 0."""
    for _ in range(100):
        with socket.socket() as first:
            first.bind((host, 0))
            port = first.getsockname()[1]
            if port >= 65535:
                continue
            with socket.socket() as second:
                try:
                    second.bind((host, port + 1))
                except OSError:
                    continue
        return port
    raise AssertionError("no two free ports in a row")


def _answers(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket() as sock:
        sock.settimeout(2)
        return sock.connect_ex((host, port)) == 0


def _closes(*ports: int, within: float = 10.0) -> bool:
    deadline = time.monotonic() + within
    while any(_answers(p) for p in ports):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def _view_web(run_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """Run `view --web` to its end (it must end: these are the cases that start nothing)."""
    return subprocess.run([sys.executable, "-m", "twoarm_mj", "view", str(run_dir), "--web", *args],
                          capture_output=True, text=True, timeout=60)


def _serve(run_dir: Path, *args: str) -> subprocess.Popen:
    """Start `view --web` in a session of its own, as a terminal's foreground job."""
    return subprocess.Popen([sys.executable, "-m", "twoarm_mj", "view", str(run_dir), "--web", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _halt(proc: subprocess.Popen, sig: int = signal.SIGINT) -> tuple[str, str]:
    """Send ``sig`` to the command's process group (what Ctrl-C does), wait, and return its output."""
    try:
        if proc.poll() is None:
            os.killpg(proc.pid, sig)
        return proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _get(url: str) -> int:
    with urllib.request.urlopen(url, timeout=10) as page:
        return page.status


# -- the native viewer and the target -------------------------------------------------------------

def test_view_without_a_display_says_so_in_one_line_and_offers_web(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    rrd = tmp_path / "recording.rrd"
    rrd.write_bytes(b"")
    res = runner.invoke(cli.app, ["view", str(tmp_path)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "--web" in lines[0]


def test_view_of_something_that_is_not_a_recording_is_bad_input(tmp_path):
    res = runner.invoke(cli.app, ["view", str(tmp_path)])
    assert res.exit_code == 2 and "has no recording.rrd" in res.stderr


# -- options checked before anything starts ---------------------------------------------------------

def test_view_help_documents_that_the_grpc_server_takes_port_plus_one():
    params = {p.name: p for p in typer.main.get_command(cli.app).commands["view"].params}
    assert "PORT + 1" in params["port"].help
    assert "authentication" in params["bind"].help


@pytest.mark.parametrize("port", ["0", "65535", "99999"])
def test_view_web_with_a_port_out_of_range_is_bad_input(run_dir, port):
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--port", port])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip() == (f"error: --port: got {port}; allowed: 1 to 65534 (the web viewer serves on PORT "
                                  f"and its gRPC server on PORT + 1, which must be 65535 or less)")
    assert "serving" not in res.stdout


@pytest.mark.parametrize("bind, why", [("10.255.255.1", "which is not an address of this machine"),
                                       ("not-an-address", "which is neither an IP address nor a host name")])
def test_view_web_with_a_bind_address_it_cannot_bind_is_bad_input(run_dir, bind, why):
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--bind", bind])
    assert res.exit_code == 2, res.output
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith(f"error: --bind: got '{bind}', {why}") and "allowed: 127.0.0.1" in line
    assert "serving" not in res.stdout


def test_view_web_names_every_bad_option_at_once(run_dir):
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--port", "99999", "--bind", "not-an-address"])
    assert res.exit_code == 2
    assert [ln.split(":")[1] for ln in res.stderr.strip().splitlines()] == [" --port", " --bind"]


# -- ports in use ---------------------------------------------------------------------------------------

def test_view_web_on_a_port_in_use_says_so_and_starts_nothing(run_dir):
    port = _free_pair()
    with socket.socket() as other:  # another server, holding the page port
        other.bind(("127.0.0.1", port))
        other.listen()
        res = _view_web(run_dir, "--port", str(port))
        assert res.returncode == 1, res.stderr
        assert res.stderr.strip() == (f"error: port {port} on 127.0.0.1 is in use (by another program; the web "
                                      f"viewer needs it for its page); choose another --port")
        assert "serving" not in res.stdout  # no address handed out that shows the other server
        assert not _answers(port + 1)  # and no gRPC server left behind
        other.setblocking(False)
        with pytest.raises(BlockingIOError):
            other.accept()  # nothing even connected to the other server


def test_view_web_with_the_grpc_port_in_use_says_so_and_starts_nothing(run_dir):
    port = _free_pair()
    with socket.socket() as other:
        other.bind(("127.0.0.1", port + 1))
        other.listen()
        res = _view_web(run_dir, "--port", str(port))
        assert res.returncode == 1, res.stderr
        assert res.stderr.strip() == (f"error: port {port + 1} on 127.0.0.1 is in use (by another program; the web "
                                      f"viewer's gRPC server needs --port + 1); choose another --port")
        assert "serving" not in res.stdout and not _answers(port)


# -- the real server ------------------------------------------------------------------------------------

@posix_only
def test_view_web_serves_the_recording_on_localhost_and_prints_the_address(run_dir):
    port = _free_pair()
    proc = _serve(run_dir, "--port", str(port))
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {run_dir / 'recording.rrd'} at "), line + proc.stderr.read()
        assert f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port + 1}%2Fproxy" in line
        assert _get(f"http://127.0.0.1:{port}/") == 200  # "serving" comes once it listens: no waiting here
    finally:
        _, err = _halt(proc, signal.SIGTERM)
    assert proc.returncode == 130, err  # SIGTERM stops it as Ctrl-C does
    assert _closes(port, port + 1)


@posix_only
def test_view_web_serves_again_on_the_port_it_has_just_stopped_serving_on(run_dir):
    port = _free_pair()
    for _ in range(2):  # the first server's closed connections (TIME_WAIT) do not count as "in use"
        proc = _serve(run_dir, "--port", str(port))
        browser = http.client.HTTPConnection("127.0.0.1", port, timeout=10)  # keeps its connection open
        try:
            line = proc.stdout.readline()
            assert line.startswith("serving"), proc.stderr.read()
            browser.request("GET", "/")
            page = browser.getresponse()
            page.read()
            assert page.status == 200
        finally:
            _, err = _halt(proc)  # the server closes first, as when a browser tab is still open
            browser.close()
        assert proc.returncode == 130, err


@posix_only
def test_view_web_ctrl_c_stops_the_server_and_exits_130(run_dir):
    port = _free_pair()
    proc = _serve(run_dir, "--port", str(port))
    try:
        deadline = time.monotonic() + 60
        while not _answers(port):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the web viewer never answered"
            time.sleep(0.1)
    finally:
        out, err = _halt(proc, signal.SIGINT)
    assert proc.returncode == 130, err
    assert "stopped" in err and "Traceback" not in err
    assert _closes(port, port + 1), "the server outlived the command"


@posix_only
def test_view_web_on_all_interfaces_warns_that_anyone_can_see_it_and_prints_a_reachable_address(run_dir):
    port = _free_pair("0.0.0.0")
    proc = _serve(run_dir, "--port", str(port), "--bind", "0.0.0.0")
    try:
        line = proc.stdout.readline()
        match = re.search(r" at http://([^:/]+):(\d+)/\?url=rerun%2Bhttp%3A%2F%2F([^%]+)%3A(\d+)%2Fproxy", line)
        assert match, line + proc.stderr.read()
        host, page, grpc_host, grpc = match.groups()
        assert host == grpc_host and host not in ("127.0.0.1", "0.0.0.0", "localhost")
        assert (int(page), int(grpc)) == (port, port + 1)
        assert _get(f"http://127.0.0.1:{port}/") == 200
    finally:
        _, err = _halt(proc)
    assert proc.returncode == 130
    assert (f"warning: --bind 0.0.0.0 listens on all interfaces, and the web viewer has no authentication: anyone "
            f"who can reach this machine on ports {port} and {port + 1} can see the recording") in err
    assert _closes(port, port + 1)


# -- a server that fails (a stand-in for rerun) -------------------------------------------------------

def _stand_in(monkeypatch, code: str) -> None:
    """Run ``code`` (given rerun's arguments in sys.argv) instead of `python -m rerun`."""
    monkeypatch.setattr(viewer, "_rerun", lambda *args: [sys.executable, "-c", code, *args])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for its new parent is gone for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] != "Z"
    except OSError:
        return True


def test_view_web_when_the_server_exits_at_start_shows_what_it_printed(run_dir, monkeypatch):
    _stand_in(monkeypatch, "import sys; print('Error: the stand-in cannot serve', file=sys.stderr); sys.exit(3)")
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--port", str(_free_pair())])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith("error: the web viewer did not start: rerun exited with status 3; its last lines:")
    assert "  Error: the stand-in cannot serve" in res.stderr
    assert "serving" not in res.stdout


@posix_only
def test_view_web_when_the_server_never_listens_stops_its_process_group(run_dir, monkeypatch, tmp_path):
    pids = tmp_path / "pids"
    _stand_in(monkeypatch, "import os, subprocess, sys, time\n"
                           "child = subprocess.Popen(['sleep', '600'])\n"
                           f"open({str(pids)!r}, 'w').write(f'{{os.getpid()}} {{child.pid}}')\n"
                           "print('loading forever', flush=True); time.sleep(600)")
    monkeypatch.setattr(viewer, "START_TIMEOUT_S", 2.0)
    port = _free_pair()
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--port", str(port)])
    assert res.exit_code == 1, res.output
    assert f"error: the web viewer did not listen on 127.0.0.1:{port} within 2 s" in res.stderr
    assert "  loading forever" in res.stderr and "serving" not in res.stdout
    deadline = time.monotonic() + 10
    while any(_alive(int(pid)) for pid in pids.read_text().split()):  # the stand-in and its child
        assert time.monotonic() < deadline, "the server's process group outlived the command"
        time.sleep(0.1)


def test_view_web_when_the_server_dies_while_serving_exits_1_with_its_output(run_dir, monkeypatch):
    _stand_in(monkeypatch, "import socket, sys, time\n"
                           "args = sys.argv[1:]\n"
                           "held = []\n"
                           "for flag in ('--web-viewer-port', '--port'):\n"
                           "    s = socket.socket(); s.bind(('127.0.0.1', int(args[args.index(flag) + 1])))\n"
                           "    s.listen(); held.append(s)\n"
                           "time.sleep(1); print('Error: lost the recording', file=sys.stderr); sys.exit(4)")
    res = runner.invoke(cli.app, ["view", str(run_dir), "--web", "--port", str(_free_pair())])
    assert res.exit_code == 1, res.output
    assert res.stdout.startswith("serving")
    assert res.stderr.startswith("error: the web viewer stopped on its own: rerun exited with status 4")
    assert "  Error: lost the recording" in res.stderr
