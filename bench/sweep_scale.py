"""A sweep's costs around the physics: client memory and setup per point, at 100,000 points.

    python bench/sweep_scale.py [--points 100000] [--steps 10]

Runs ``twoarm-mj sweep`` (local engine, certificates off) on a grid of follower gains of the
paper's scenario with runs of ``--steps`` control steps, twice: with 4,096 points and with
``--points``. Prints, for each, the wall time and the client's peak resident memory (its
high-water mark, from the kernel's accounting of the finished process: the compiled batch runs
in the client, so this is all the memory the sweep used), then the cost per point from the
difference of the two (fixed costs cancel), and the bare physics per point measured here
(``--steps`` steps of ``mj_step``, divided over the threads), so that setup = cost - physics.
Targets (issue 14): under 500 MB at 100,000 points, setup under 1 ms per point.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def sweep(points: int, steps: int, tmp: Path) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one sweep of about ``points`` points."""
    side = int(math.sqrt(points))
    spec = {"base": str(ROOT / "configs/fig3_critical.yaml"), "set": [f"sim.duration={steps * 0.0005}"],
            "grid": {"follower.kp": {"linspace": [100, 2500, side]},
                     "follower.kd": {"linspace": [5, 160, points // side]}},
            "chunk": 1024, "certificates": False}
    path = tmp / f"s{points}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "twoarm_mj", "sweep", str(path), "--out", str(tmp / f"o{points}")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"sweep of {points} points failed: {proc.stderr.read().decode()[-2000:]}")
    return wall, usage.ru_maxrss / 1024  # kB on Linux


def bare_physics(steps: int) -> float:
    """Seconds of ``steps`` mj_step calls of the scene, divided over this machine's cores."""
    import mujoco

    from twoarm_mj import Simulation, load_config

    sim = Simulation(load_config(ROOT / "configs/fig3_critical.yaml"))
    m, d = sim.model, sim.params.initial_data()
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / n * steps / (os.cpu_count() or 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=10)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        small = sweep(4096, args.steps, Path(tmp))
        large = sweep(args.points, args.steps, Path(tmp))
    n_small, n_large = 64 * 64, int(math.sqrt(args.points)) * (args.points // int(math.sqrt(args.points)))
    per_point = (large[0] - small[0]) / (n_large - n_small)
    physics = bare_physics(args.steps)
    print(f"{n_small:>7} points: {small[0]:6.1f} s, client peak {small[1]:5.0f} MB")
    print(f"{n_large:>7} points: {large[0]:6.1f} s, client peak {large[1]:5.0f} MB  (target < 500 MB)")
    print(f"cost per point {per_point * 1e3:.3f} ms, of which bare physics ({args.steps} steps over "
          f"{os.cpu_count()} cores) {physics * 1e3:.3f} ms: setup {(per_point - physics) * 1e3:.3f} ms per point "
          f"(target < 1 ms); {n_large / large[0]:.0f} points/s")


if __name__ == "__main__":
    main()
