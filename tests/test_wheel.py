"""The package as a wheel: built, installed in a fresh venv, used from an empty folder.

The venv borrows this environment's dependencies (a ``.pth`` naming its site-packages: the
folders a ``.pth`` adds are not themselves scanned for ``.pth`` files, so the editable install
of the checkout stays out) and gets twoarm-mj from the wheel alone.
"""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from conftest import ROOT

pytestmark = pytest.mark.skipif(not (ROOT / "pyproject.toml").exists(), reason="needs the checkout")


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv's bin/ with the wheel of this checkout installed in it."""
    tmp = tmp_path_factory.mktemp("wheel")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist"), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next((tmp / "dist").glob("twoarm_mj-*.whl"))
    venv.create(tmp / "venv", with_pip=False)
    purelib = next((tmp / "venv" / "lib").glob("python*/site-packages"))
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (purelib / "zz_borrowed_deps.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([*pip, "--python", str(tmp / "venv" / "bin" / "python"), "install", "--no-deps", str(wheel)],
                   check=True, capture_output=True)
    return tmp / "venv" / "bin"


def _cli(bin_dir: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(bin_dir / "twoarm-mj"), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_the_wheel_runs_a_built_in_config_and_the_figures_from_an_empty_folder(installed, tmp_path):
    where = subprocess.run([str(installed / "python"), "-c", "import twoarm_mj; print(twoarm_mj.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where).is_relative_to(installed.parent), where  # the wheel's copy, not the checkout
    assert not (Path(where).parent / "bundled").is_symlink()

    short = ["--set", "sim.duration=1.5"]  # the paper's regimes are told apart by then; the test is the package
    run = _cli(installed, tmp_path, "run", "fig3_critical", "--no-recording", *short)
    assert run.returncode == 0, run.stderr
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("fig3_critical-")
    assert json.loads((folder / "summary.json").read_text())["verdict"] == "converged"

    figs = _cli(installed, tmp_path, "figures", *short)
    assert figs.returncode == 0, figs.stderr
    assert sorted(p.name for p in (tmp_path / "figures").glob("*.png")) == \
        ["compare.png", "fig2.png", "fig3.png", "fig4.png", "fig5.png"]
    assert "reused" in figs.stdout  # fig3's run from above, found in runs/


def test_init_copies_the_examples_out_and_they_run_where_copied(installed, tmp_path):
    init = _cli(installed, tmp_path, "init", "lab")
    assert init.returncode == 0, init.stderr
    shipped = sorted(p.relative_to(tmp_path / "lab").as_posix() for p in (tmp_path / "lab").rglob("*") if p.is_file())
    repo = sorted(p.relative_to(ROOT).as_posix() for folder in ("configs", "sweeps", "examples")
                  for p in (ROOT / folder).iterdir() if p.is_file() and p.suffix in (".yaml", ".py", ".ipynb"))
    assert shipped == repo
    again = _cli(installed, tmp_path, "init", "lab")
    assert again.returncode == 2 and "never overwrites" in again.stderr
    run = _cli(installed, tmp_path / "lab", "run", "examples/integral_force.yaml", "--no-recording",
               "--no-certificates")
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "lab" / "runs" / "integral_force" / "trace.parquet").is_file()
