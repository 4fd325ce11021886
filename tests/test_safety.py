"""A user's files are never deleted, moved, hidden or overwritten: only what twoarm-mj wrote is replaced."""

from __future__ import annotations

import os

import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.io.ownership import MARKER

runner = CliRunner()
SHORT = ["--set", "sim.duration=0.02", "--no-recording"]


def _run(root, out, *extra):
    return runner.invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), *SHORT, *extra])


def _snapshot(folder):
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


def _fake_home(tmp_path):
    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    (home / ".ssh" / "id_ed25519").write_text("secret key")
    (home / "thesis.tex").write_text("\\chapter{Four years}")
    return home


def test_force_never_replaces_a_folder_twoarm_mj_did_not_write(tmp_path, root):
    home = _fake_home(tmp_path)
    before = _snapshot(home)
    res = _run(root, home, "--force")
    assert res.exit_code == 2 and str(home) in res.stderr and "never replaced" in res.stderr
    assert _snapshot(home) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"], "nothing moved aside"


def test_force_never_replaces_or_hides_a_file(tmp_path, root):
    target = tmp_path / "results.csv"
    target.write_text("a,b\n1,2\n")
    res = _run(root, target, "--force")
    assert res.exit_code == 2 and "is a file" in res.stderr
    assert target.read_text() == "a,b\n1,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"], "no .results.csv.<pid>.old"


def test_force_refuses_a_run_folder_holding_a_users_file(tmp_path, root):
    out = tmp_path / "r"
    assert _run(root, out).exit_code == 0
    assert (out / MARKER).is_file()
    (out / "notes.md").write_text("my observations")
    res = _run(root, out, "--force", "--set", "follower.kd=10")
    assert res.exit_code == 2 and "notes.md" in res.stderr
    assert (out / "notes.md").read_text() == "my observations"


def test_force_replaces_a_run_folder_it_wrote(tmp_path, root):
    out = tmp_path / "r"
    assert _run(root, out).exit_code == 0
    before = (out / "trace.parquet").read_bytes()
    assert _run(root, out, "--force", "--set", "follower.kd=10").exit_code == 0
    assert (out / "trace.parquet").read_bytes() != before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"], "no temporary or old folder left"


def test_an_empty_folder_is_used_and_a_symlink_is_refused(tmp_path, root):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run(root, empty).exit_code == 0 and (empty / "summary.json").is_file()
    real = _fake_home(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(real)
    res = _run(root, link, "--force")
    assert res.exit_code == 2 and "symbolic link" in res.stderr
    assert link.is_symlink() and (real / ".ssh" / "id_ed25519").read_text() == "secret key"


def test_figures_never_overwrites_a_users_png_nor_replaces_a_users_run_folder(tmp_path, root):
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "fig3.png").write_bytes(b"my own figure")
    res = runner.invoke(cli.app, ["figures", "--out", str(figs), "--runs", str(tmp_path / "runs"),
                                  "--configs", str(root / "configs")])
    assert res.exit_code == 2 and "fig3.png" in res.stderr
    assert (figs / "fig3.png").read_bytes() == b"my own figure" and not (tmp_path / "runs").exists()
    runs = tmp_path / "runs2"
    home = _fake_home(runs / "fig2_overdamped")
    before = _snapshot(home)
    res = runner.invoke(cli.app, ["figures", "--out", str(tmp_path / "f2"), "--runs", str(runs),
                                  "--configs", str(root / "configs"), "--force"])
    assert res.exit_code == 2 and "never replaced" in res.stderr
    assert _snapshot(home) == before


@pytest.mark.parametrize("resume", [False, True])
def test_a_sweep_never_writes_into_a_users_folder(tmp_path, root, resume):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.02"],
                                     "grid": {"follower.kd": [30, 60]}}))
    home = _fake_home(tmp_path)
    before = _snapshot(home)
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(home), *(["--resume"] if resume else [])])
    assert res.exit_code == 2 and str(home) in res.stderr
    assert _snapshot(home) == before


def test_a_leftover_temporary_folder_not_written_by_twoarm_mj_is_not_deleted(tmp_path, root):
    stray = tmp_path / f".r.{os.getpid()}.tmp"
    stray.mkdir()
    (stray / "keep.txt").write_text("mine")
    res = _run(root, tmp_path / "r")
    assert res.exit_code == 2 and (stray / "keep.txt").read_text() == "mine"


def test_sweep_force_starts_afresh_in_its_own_folder_and_never_in_a_users(tmp_path, root):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.02"],
                                     "grid": {"follower.kd": [30, 60]}}))
    out = tmp_path / "o"
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)]).exit_code == 0
    before = (out / "results.parquet").stat().st_mtime_ns
    again = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--force"])
    assert again.exit_code == 0 and "2 run in" in again.stdout
    assert (out / "results.parquet").stat().st_mtime_ns != before
    (out / "mine.txt").write_text("keep")
    refused = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--force"])
    assert refused.exit_code == 2 and "mine.txt" in refused.stderr and (out / "results.parquet").exists()
    home = _fake_home(tmp_path)
    before_home = _snapshot(home)
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(home), "--force"]).exit_code == 2
    assert _snapshot(home) == before_home
