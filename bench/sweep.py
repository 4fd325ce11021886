"""A compiled sweep's cost per simulation-step against bare MuJoCo batch physics, in one process.

    python bench/sweep.py [--nsim 1024] [--steps 400] [--threads 2] [--repeat 3]

The points are a gain grid around the paper's Fig. 3 scenario (all stable), each on its own
model as in a sweep. Printed, best of R interleaved repeats of each:

- bare ``Batch.step(nstep=N)``: the same models, batch size, integrator and threads, all N
  steps in one call: the best way to do the bare job, and the baseline of every ratio;
- bare ``Batch.step()`` called N times (what a Python-side controller would pay per step);
- the sweep's batch (:func:`twoarm_mj.loop.native.run_batch`: terms, both laws, checks and
  streamed metrics in C, windows of inputs from Python), per simulation-step;
- per-core efficiency: the sweep's cost per simulation-step times the threads over a bare
  single ``mj_step`` (1.0: every core does nothing but physics);
- the single-run path (``simulate``, compiled and reference) per step, over the batch's.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj import load_config
from twoarm_mj.analysis.metrics import POSITION_BAND, force_band
from twoarm_mj.loop import Simulation
from twoarm_mj.loop.native import run_batch
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.model.config import Backend


def configs(nsim: int, steps: int):
    dt = 0.0005
    omegas = np.linspace(25, 45, nsim)
    return [load_config(None, [f"sim.duration={steps * dt}", f"leader.kp={w * w}", f"follower.kp={w * w}",
                               f"leader.kd={2 * w}", f"follower.kd={2 * w}"]) for w in omegas]


def bare_batch(points: list[LoopParams], steps: int, threads: int, one_call: bool) -> float:
    """Seconds per simulation-step of Batch.step alone on the points' models and initial states."""
    b = mjbatch.Batch(points[0].model, nsim=len(points), nthread=threads)
    b.set_models([p.model for p in points])
    qpos = b.bind("qpos")
    ix = points[0].index
    qpos[:, ix.qpos_b] = [p.q_start for p in points]
    qpos[:, ix.qpos_a] = [p.q_init_a for p in points]
    t0 = time.perf_counter()
    if one_call:
        b.step(nstep=steps)
    else:
        for _ in range(steps):
            b.step()
    return (time.perf_counter() - t0) / (steps * b.nsim)


def bare_single(p: LoopParams, steps: int) -> float:
    d = p.initial_data()
    t0 = time.perf_counter()
    mujoco.mj_step(p.model, d, steps)
    return (time.perf_counter() - t0) / steps


def sweep_batch(points: list[LoopParams], steps: int, threads: int) -> float:
    bands = [(force_band(p.cfg), POSITION_BAND) for p in points]
    t0 = time.perf_counter()
    out = run_batch(points, nthread=threads, bands=bands)
    wall = time.perf_counter() - t0
    assert all(r.res.done == steps and r.res.code == 0 for r in out)
    return wall / (steps * len(points))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nsim", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cfgs = configs(args.nsim, args.steps)
    points = [LoopParams(c) for c in cfgs]
    t = {k: [] for k in ("one_call", "per_step", "sweep", "mj_step", "single", "reference")}
    for _ in range(args.repeat):
        t["one_call"].append(bare_batch(points, args.steps, args.threads, True))
        t["per_step"].append(bare_batch(points, args.steps, args.threads, False))
        t["sweep"].append(sweep_batch(points, args.steps, args.threads))
        t["mj_step"].append(bare_single(points[0], 20 * args.steps))
    for cfg in cfgs[:: max(1, args.nsim // 4)][:4]:
        for key, backend in (("single", "native"), ("reference", "python")):
            sim = Simulation(cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"backend": Backend(backend)})}))
            t0 = time.perf_counter()
            assert sim.run().backend == backend
            t[key].append((time.perf_counter() - t0) / args.steps)
    best = {k: min(v) for k, v in t.items()}
    base = best["one_call"]

    def line(label: str, key: str, note: str = "") -> None:
        print(f"{label:34s} {best[key] * 1e6:8.3f} us   ({min(t[key]) * 1e6:.3f}-{max(t[key]) * 1e6:.3f})  {note}")

    print(f"{args.nsim} simulations, {args.steps} steps, {args.threads} threads, RK4 0.5 ms; per simulation-step, "
          f"best of {args.repeat} (min-max)")
    line("bare Batch.step(nstep=N), 1 call", "one_call", "baseline")
    line("bare Batch.step() x N", "per_step", f"{best['per_step'] / base:.2f} x baseline")
    line("sweep batch (compiled)", "sweep", f"{best['sweep'] / base:.2f} x baseline")
    line("bare mj_step, one simulation", "mj_step")
    print(f"{'per-core efficiency':34s} {best['sweep'] * args.threads / best['mj_step']:8.2f}     "
          f"(sweep x threads / bare mj_step; 1.0 = only physics)")
    line("single run, compiled", "single", f"{best['single'] / best['sweep']:.1f} x the sweep's")
    line("single run, reference loop", "reference", f"{best['reference'] / best['sweep']:.1f} x the sweep's, "
         f"{best['reference'] / best['mj_step']:.1f} x bare mj_step")
    print(f"{'sweep throughput':34s} {1 / (best['sweep'] * 6000):8.1f} points/s for 3-s runs (6000 steps)")


if __name__ == "__main__":
    main()
