"""One contract over every shipped file and every loop that can run it (dm_control's domains_test).

For every config in configs/ and examples/, on the compiled loop and the reference loop: the
outputs are finite, a rerun is bit-identical, the verdict, settling times and peak tracking
error are those of the README's scenario table, and the two loops agree. For every sweep in
sweeps/: its points validate, and a sample of them runs, reruns bit-identically and agrees
across loops.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from conftest import ROOT, run_file
from twoarm_mj.laws import builtin_laws
from twoarm_mj.model.config import Backend
from twoarm_mj.model.loading import load_config
from twoarm_mj import simulate, summarize
from twoarm_mj.sweep.engines import run_chunk
from twoarm_mj.sweep.points import expand_points, point_configs
from twoarm_mj.sweep.spec import load_sweep

FILES = sorted((ROOT / "configs").glob("*.yaml")) + sorted((ROOT / "examples").glob("*.yaml"))
SWEEPS = sorted((ROOT / "sweeps").glob("*.yaml"))


def _loops(path) -> list[str]:
    return ["native", "python"] if builtin_laws(load_config(path)) else ["python"]


CASES = [(p, loop) for p in FILES for loop in _loops(p)]


def _readme_table() -> dict[str, list[str]]:
    """config path -> [verdict, force settles, position settles, peak tracking error] cells."""
    rows = {}
    for line in (ROOT / "README.md").read_text().splitlines():
        m = re.match(r"\| `((?:configs|examples)/[\w.]+\.yaml)` \|", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in line.strip().strip("|").split("|")][-4:]
    return rows


TABLE = _readme_table()


def _fmt(value: float | None, unit: str = " s") -> str:
    return "-" if value is None else f"{value:.3g}{unit}"


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # examples/ laws import from the working folder


@pytest.mark.parametrize("path,loop", CASES, ids=[f"{p.parent.name}/{p.stem}-{loop}" for p, loop in CASES])
def test_every_config_on_every_loop_keeps_the_contract(path, loop):
    result = run_file(path, (f"sim.backend={loop}",))
    assert result.backend == loop
    assert np.isfinite(result.trace.data).all(), "finite outputs, divergence included"
    s = summarize(result)
    key = f"{path.parent.name}/{path.name}"
    assert key in TABLE, f"add {key} to the README's scenario table"
    verdict = s.verdict if s.diverged_at is None else f"{s.verdict} at {s.diverged_at:.3g} s"
    assert [verdict, _fmt(s.settling_time_force), _fmt(s.settling_time_position),
            _fmt(s.max_tracking_error * 1e3, " mm")] == TABLE[key]
    if s.verdict != "diverged":
        assert s.steps == round(result.config.sim.duration / result.config.sim.period)
    short = load_config(path, [f"sim.backend={loop}", "sim.duration=0.2"])
    assert simulate(short).trace.data.tobytes() == simulate(short).trace.data.tobytes(), "bit-identical reruns"
    if loop == "native":  # the fast path holds to the reference
        ref = run_file(path, ("sim.backend=python",)).trace.data
        a = result.trace.data
        assert a.shape == ref.shape
        if s.verdict == "diverged":  # a blow-up's last steps amplify rounding (test_native.py, BLOWUP)
            a, ref = a[:-20], ref[:-20]
        assert np.nanmax(np.abs(a - ref) / np.maximum(np.nanmax(np.abs(ref), axis=0), 1.0)) < 1e-10


@pytest.mark.parametrize("path", SWEEPS, ids=[p.stem for p in SWEEPS])
def test_every_sweep_validates_and_a_sample_of_its_points_keeps_the_contract(path):
    spec = load_sweep(path)
    keys, points = expand_points(spec)
    configs = point_configs(spec, path.parent, points)
    assert len(configs) == len(points) > 1
    sample = [configs[i] for i in (0, len(configs) // 2, len(configs) - 1)]
    rows = {}
    for loop in ("native", "python"):
        short = [c.model_copy(update={"sim": c.sim.model_copy(update={"duration": 0.3, "backend": Backend(loop)})})
                 for c in sample]
        payload = [c.model_dump(mode="json") for c in short]
        # the loops' contract; the certificates, computed from the config alone, are test_certificates.py's
        first, again = run_chunk(payload, certificates=False)[0], run_chunk(payload, certificates=False)[0]
        for a, b in zip(first, again):
            assert {k: v for k, v in a.items() if k != "wall_time"} == {k: v for k, v in b.items() if k != "wall_time"}
        rows[loop] = first
    for n, p in zip(rows["native"], rows["python"]):
        assert (n["backend"], p["backend"]) == ("native", "python")
        for k, v in p.items():
            if isinstance(v, float) and k != "wall_time":
                assert math.isclose(v, n[k], rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(v) and math.isnan(n[k])), k
                assert math.isfinite(v), k
            elif k not in ("wall_time", "backend"):
                assert v == n[k], k
