"""Faults a lab meets: two writers at once, kills and Ctrl-C at any moment, changed experiments,
long runs, bad output paths and lost Dask workers. Nothing of the user's is lost or hidden."""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.io import safety
from twoarm_mj.io.ownership import MARKER, write_marker
from twoarm_mj.io.rundir import read_run

runner = CliRunner()
SHORT = ["--set", "sim.duration=0.05", "--no-recording"]


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "twoarm_mj", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(predicate, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _user_file(tmp_path: Path) -> Path:
    f = tmp_path / "notes.txt"
    f.write_text("a user's file beside the runs")
    return f


def _complete(folder: Path) -> bool:
    """A run folder as twoarm-mj finishes it: marker, summary, config and a trace of summary.steps rows."""
    stored = read_run(folder)
    return (folder / MARKER).is_file() and len(stored.trace) == stored.summary.steps


# --- two writers ---------------------------------------------------------------------------


def test_a_second_writer_of_the_same_folder_fails_at_once_naming_the_first(tmp_path, root):
    out = tmp_path / "r"
    first = _cli("run", root / "configs/fig3_critical.yaml", "--out", out, "--set", "sim.duration=600",
                 "--no-recording")
    try:
        _wait_for(lambda: (tmp_path / ".r.lock").exists() and any(p.suffix == ".tmp" for p in tmp_path.iterdir()))
        t0 = time.monotonic()
        second = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT,
                                         "--force"])
        assert second.exit_code == 2 and time.monotonic() - t0 < 10
        assert f"is being written by pid {first.pid}" in second.stderr
        figures = runner.invoke(cli.app, ["figures", "--runs", str(tmp_path), "--out", str(tmp_path / "f"),
                                          "--set", "sim.duration=0.05"])
        assert figures.exit_code == 0  # its run folders are others
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert first.returncode == 130 and _complete(out)
    assert not (tmp_path / ".r.lock").exists()


def test_figures_locks_the_run_folders_it_writes(tmp_path, root):
    runs = tmp_path / "runs"
    holder = _cli("run", root / "configs/fig3_critical.yaml", "--out", runs / "fig3_critical", "--set",
                  "sim.duration=600", "--no-recording")
    try:
        _wait_for(lambda: (runs / ".fig3_critical.lock").exists())
        res = runner.invoke(cli.app, ["figures", "--runs", str(runs), "--out", str(tmp_path / "f")])
        assert res.exit_code == 2 and "is being written by" in res.stderr
    finally:
        holder.send_signal(signal.SIGINT)
        holder.communicate(timeout=60)


# --- leftovers of killed writers ---------------------------------------------------------------


def _fake_folder(path: Path, kind: str = "run") -> None:
    path.mkdir()
    (path / "summary.json").write_text("{}")
    write_marker(path, kind, ["summary.json"])


def test_the_next_command_cleans_what_a_killed_writer_left_and_puts_back_a_folder_moved_aside(tmp_path, root):
    out = tmp_path / "r"
    _fake_folder(tmp_path / ".r.99999.old")  # killed between the two renames of a replace: no r
    _fake_folder(tmp_path / ".r.99998.tmp")  # killed while writing
    (tmp_path / ".r.99997.tmp").mkdir()  # not ours: left alone
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT])
    assert res.exit_code == 2 and "already holds a run" in res.stderr, res.output  # the one put back
    assert "put back" in res.stderr and "removed '.r.99998.tmp'" in res.stderr and "left as it is" in res.stderr
    assert (out / "summary.json").read_text() == "{}" and not (tmp_path / ".r.99999.old").exists()
    assert (tmp_path / ".r.99997.tmp").is_dir() and not (tmp_path / ".r.99998.tmp").exists()


def test_a_folder_left_at_old_beside_its_replacement_is_removed(tmp_path, root):
    out = tmp_path / "r"
    assert runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out),
                                   *SHORT]).exit_code == 0
    _fake_folder(tmp_path / ".r.99999.old")
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT,
                                  "--force"])
    assert res.exit_code == 0 and "removed '.r.99999.old'" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


# --- Ctrl-C keeps what is done -----------------------------------------------------------------


def test_ctrl_c_while_analysing_still_saves_the_finished_run(tmp_path, root, monkeypatch):
    import twoarm_mj.io.rundir as rundir

    real = rundir.evaluate

    def interrupted_evaluate(result, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C after the loop, while analysing
        return real(result, **kwargs)

    monkeypatch.setattr(rundir, "evaluate", interrupted_evaluate)
    out = tmp_path / "r"
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT])
    assert res.exit_code == 130 and "the finished run is saved" in res.stderr
    assert _complete(out) and read_run(out).summary.verdict != "interrupted"


def test_a_second_ctrl_c_while_saving_stops_at_once_and_keeps_the_old_run(tmp_path, root, monkeypatch):
    import twoarm_mj.io.rundir as rundir

    out = tmp_path / "r"
    args = ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT]
    assert runner.invoke(cli.app, args).exit_code == 0
    before = (out / "trace.parquet").read_bytes()
    real = rundir.evaluate

    def twice(result, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        return real(result, **kwargs)

    monkeypatch.setattr(rundir, "evaluate", twice)
    res = runner.invoke(cli.app, [*args, "--force", "--set", "follower.kd=20"])
    assert res.exit_code == 130
    assert (out / "trace.parquet").read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_without_an_atomic_exchange_ctrl_c_between_the_two_renames_waits_for_the_second(tmp_path, monkeypatch):
    new, target, old = tmp_path / "new", tmp_path / "target", tmp_path / "old"
    for folder, text in ((new, "new"), (target, "old")):
        folder.mkdir()
        (folder / "f").write_text(text)
    monkeypatch.setattr(safety, "_EXCHANGE", None)
    real_replace, calls = os.replace, []

    def replace(a, b):
        real_replace(a, b)
        calls.append(b)
        if len(calls) == 1:
            # Ctrl-C between the renames, as Python delivers it: its handler, in the main thread
            # (os.kill may land in another thread, whose handler runs whenever the main one looks)
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)

    monkeypatch.setattr(safety.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        safety.swap_into_place(new, target, old)
    assert (target / "f").read_text() == "new" and (old / "f").read_text() == "old"


# --- kill -9 and SIGINT at random moments --------------------------------------------------------


def _sweep_file(tmp_path: Path, root: Path, points: int = 6) -> Path:
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.3"],
                                     "grid": {"follower.kd": list(range(20, 20 + 10 * points, 10))}, "chunk": 1,
                                     "certificates": False}))  # the physics alone: this is about the files
    return sweep


@pytest.mark.parametrize("command", ["run", "figures", "sweep"])
def test_kill_9_or_ctrl_c_at_random_moments_never_loses_or_half_writes_anything(tmp_path, root, command):
    rng = random.Random(f"faults-{command}")
    notes = _user_file(tmp_path)
    out = tmp_path / "out"
    if command == "run":
        args = ["run", root / "configs/fig3_critical.yaml", "--out", out, "--set", "sim.duration=2", "--force"]
    elif command == "figures":
        args = ["figures", "--out", out, "--runs", tmp_path / "runs", "--set", "sim.duration=0.3", "--force"]
    else:
        args = ["sweep", _sweep_file(tmp_path, root), "--out", out, "--resume"]
    for trial in range(3):
        proc = _cli(*args)
        try:  # a command that finished before its moment came was not interrupted: go on at once
            proc.wait(timeout=rng.uniform(0.8, 4.0))
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL if trial % 2 == 0 else signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
        assert "Traceback" not in stderr
        assert notes.read_text() == "a user's file beside the runs"
        if command == "run" and out.exists():
            assert _complete(out), "the old or the new run, complete"
        if command == "figures" and (tmp_path / "runs").exists():
            for folder in (tmp_path / "runs").iterdir():
                if not folder.name.startswith("."):
                    assert _complete(folder)
        if command == "sweep" and (out / "chunks").exists():
            for chunk in (out / "chunks").glob("chunk-*.parquet"):
                assert pq.read_table(chunk).num_rows == 1
    final = _cli(*args)
    _, stderr = final.communicate(timeout=120)
    assert final.returncode == 0, stderr
    leftovers = [p.name for p in tmp_path.rglob(".*") if p.suffix in (".tmp", ".old", ".lock")]
    assert not leftovers, leftovers
    if command == "sweep":
        assert pq.read_table(out / "results.parquet").num_rows == 6


# --- --resume refuses a changed experiment ------------------------------------------------------


def test_resume_refuses_a_sweep_whose_base_config_changed_naming_what_differs(tmp_path, root):
    base = tmp_path / "base.yaml"
    base.write_text((root / "configs/fig3_critical.yaml").read_text())
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": "base.yaml", "set": ["sim.duration=0.05"],
                                     "grid": {"follower.kp": [400, 900]}, "chunk": 1}))
    out = tmp_path / "o"
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)]).exit_code == 0
    (out / "chunks" / "chunk-00001.parquet").unlink()  # as an interrupted sweep leaves it
    base.write_text(base.read_text().replace("kd: [60, 60, 60]", "kd: [61, 61, 61]"))
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--resume"])
    assert res.exit_code == 2 and "the base config changed: follower.kd" in res.stderr
    assert "leader.kd [60.0, 60.0, 60.0] -> [61.0, 61.0, 61.0]" in res.stderr
    base.write_text(base.read_text().replace("kd: [61, 61, 61]", "kd: [60, 60, 60]"))
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--resume"]).exit_code == 0


def test_resume_refuses_chunks_that_another_code_ran(tmp_path, root, monkeypatch):
    import twoarm_mj.sweep.runner as sweep_runner

    sweep = _sweep_file(tmp_path, root, points=2)
    out = tmp_path / "o"
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)]).exit_code == 0
    (out / "chunks" / "chunk-00001.parquet").unlink()
    other = {**sweep_runner.code_version(), "source": "0123456789abcdef"}
    monkeypatch.setattr(sweep_runner, "code_version", lambda: other)
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--resume"])
    assert res.exit_code == 2 and "twoarm-mj's code changed" in res.stderr
    assert json.loads((out / "fingerprint.json").read_text())["code"]["source"] != "0123456789abcdef"


# --- memory, disk and step counts ----------------------------------------------------------------


def _peak_rss_mb(args) -> tuple[float, subprocess.CompletedProcess]:
    # VmHWM, the process's own high-water mark: ru_maxrss would start at the forking parent's size
    code = ("import runpy, sys; sys.argv = ['twoarm-mj', *sys.argv[1:]]\n"
            "try:\n    runpy.run_module('twoarm_mj', run_name='__main__')\n"
            "finally:\n    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
            "    print('PEAK', hwm.split()[1], file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, timeout=300)
    peak = [line for line in proc.stderr.splitlines() if line.startswith("PEAK")][-1]
    return int(peak.split()[1]) / 1024, proc


def test_a_run_streams_its_trace_so_memory_does_not_grow_with_its_length(tmp_path, root):
    """(bench/memory.py measures the 600-s run: about 220 MB.)"""
    peaks = {}
    for seconds in (20, 120):  # both beyond one row group, so pyarrow's reader buffers are there in both
        peaks[seconds], proc = _peak_rss_mb(["run", root / "configs/fig3_critical.yaml", "--out",
                                             tmp_path / f"r{seconds}", "--set", f"sim.duration={seconds}",
                                             "--no-recording"])
        assert proc.returncode == 0, proc.stderr
    assert read_run(tmp_path / "r120").summary.steps == 240_000
    # 120 s is 200 000 rows more: about 80 MB as a trace in memory; streamed, the peak stays put
    assert peaks[120] - peaks[20] < 40, peaks
    assert peaks[120] < 400, peaks


@pytest.mark.parametrize("duration,message", [
    ("1e9", "sim.duration: got 1000000000.0; 2e+12 steps of sim.timestep = 0.0005 s; at most 2147483647"),
    ("1e6", "need about"),
])
def test_a_run_too_long_to_count_or_store_is_refused_at_once(tmp_path, root, duration, message):
    t0 = time.monotonic()
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(tmp_path / "r"),
                                  "--set", f"sim.duration={duration}"])
    assert res.exit_code == 2 and message in res.stderr and time.monotonic() - t0 < 10
    assert list(tmp_path.iterdir()) == []


def test_a_run_that_would_not_fit_on_the_disk_is_refused_with_the_size(tmp_path, root, monkeypatch):
    import shutil as shutil_module

    monkeypatch.setattr(shutil_module, "disk_usage", lambda path: shutil_module._ntuple_diskusage(10**9, 10**9, 10**6))
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(tmp_path / "r"),
                                  "--set", "sim.duration=60"])
    assert res.exit_code == 2 and "120000 control steps need about 0.106 GiB" in res.stderr and "GiB free" in res.stderr
    assert list(tmp_path.iterdir()) == []


# --- output paths checked before the work ---------------------------------------------------------


@pytest.mark.parametrize("case", [".", "..", "under a file", "dangling symlink", "a file"])
def test_an_output_path_that_cannot_be_a_run_folder_is_refused_before_simulating(tmp_path, root, monkeypatch,
                                                                                  case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    out = {".": ".", "..": "..", "under a file": "f/run", "dangling symlink": "dangling", "a file": "f"}[case]
    t0 = time.monotonic()
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", out,
                                  "--set", "sim.duration=600"])  # a run that would take long: it must not start
    assert res.exit_code == 2 and "--out" in res.stderr and time.monotonic() - t0 < 10, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "f"]


# --- distributed faults -------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_leaves_nothing_that_blocks_a_plain_rerun(tmp_path, root):
    pytest.importorskip("dask.distributed")
    sweep, out = _sweep_file(tmp_path, root, points=2), tmp_path / "o"
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--engine", "dask",
                                  "--address", f"tcp://127.0.0.1:{_free_port()}", "--worker-timeout", "2"])
    assert res.exit_code == 1 and "cannot reach a Dask scheduler" in res.stderr
    assert not out.exists()
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)]).exit_code == 0


def test_when_every_dask_worker_dies_the_sweep_stops_naming_them_and_resume_continues(tmp_path, root):
    pytest.importorskip("dask.distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], stderr=subprocess.DEVNULL)
    workers = []

    def worker():
        w = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                              "--no-nanny", "--no-dashboard"], stderr=subprocess.DEVNULL, cwd=tmp_path)
        workers.append(w)
        return w

    try:
        w = worker()
        sweep = tmp_path / "s.yaml"
        sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=3"],
                                         "grid": {"follower.kd": list(range(20, 80, 5))}, "chunk": 1,
                                         "certificates": False}))  # the physics alone: this is about workers
        out = tmp_path / "o"
        proc = _cli("sweep", sweep, "--out", out, "--engine", "dask", "--address", address, "--worker-timeout", "3")
        _wait_for(lambda: len(list((out / "chunks").glob("chunk-*.parquet"))) >= 1, timeout=120)
        w.kill()
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 1 and "no worker left for 3 s (lost: tcp://" in stderr, stderr
        kept = len(list((out / "chunks").glob("chunk-*.parquet")))
        assert 1 <= kept < 12 and f"{12 - kept} chunks did not run" in stderr or "chunks did not run" in stderr
        worker()
        again = _cli("sweep", sweep, "--out", out, "--engine", "dask", "--address", address, "--resume")
        _, stderr = again.communicate(timeout=300)
        assert again.returncode == 0, stderr
        assert pq.read_table(out / "results.parquet").num_rows == 12
    finally:
        for p in [*workers, scheduler]:
            p.kill()
            p.wait()
