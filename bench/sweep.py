"""Batched sweep cost per simulation-step against a bare ``Batch.step``, and against single runs.

    python bench/sweep.py [--nsim 1024] [--steps 400] [--threads 2]

Prints two ratios from one process:
- batched / bare: a BatchedRun step (terms from bound fields, both laws along the batch axis,
  checks, per-point aggregates) over a bare ``Batch.step()`` of the same models, batch size,
  integrator and threads (target <= 1.3). The bare step with ``stage=mjSTAGE_VEL``, which
  the controller needs to read the current state's terms, is printed too;
- single / batched: the single-run path (``Simulation.run``) per point-step over the batched
  one (target >= 10), for the compiled single run (the default) and for the Python reference
  loop (``sim.backend=python``).
Both paths run the compiled loop (twoarm_mj/native). Its batched form runs each point a chunk
of steps at a time on the batch's threads, so its cost per simulation-step is the physics
divided by the threads; single / batched is therefore bounded by about the thread count.
The points are a gain grid around the paper's Fig. 3 scenario (all of them stable).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.batched import BatchedRun
from twoarm_mj.config import Backend, load_config
from twoarm_mj.runner import Simulation


def configs(nsim: int, steps: int):
    dt = 0.0005
    omegas = np.linspace(25, 45, nsim)
    return [load_config(None, [f"sim.duration={steps * dt}", f"leader.kp={w * w}", f"follower.kp={w * w}",
                               f"leader.kd={2 * w}", f"follower.kd={2 * w}"]) for w in omegas]


def bare(run: BatchedRun, steps: int, threads: int, stage) -> float:
    """Seconds per simulation-step of Batch.step alone on the run's models and initial state."""
    b = mjbatch.Batch(run.model, nsim=len(run.models), nthread=threads, persistent=True)
    b.set_models(run.models)
    qpos = b.bind("qpos")
    qpos[:, run.index.qpos_b], qpos[:, run.index.qpos_a] = run.q_b0, run.q_a0
    b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    t0 = time.perf_counter()
    for _ in range(steps):
        b.step(stage=stage)
    return (time.perf_counter() - t0) / (steps * b.nsim)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nsim", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cfgs = configs(args.nsim, args.steps)
    b_times, v_times, r_times = [], [], []
    for _ in range(args.repeat):
        run = BatchedRun(cfgs, nthread=args.threads)
        b_times.append(bare(run, args.steps, args.threads, mujoco.mjtStage.mjSTAGE_NONE))
        v_times.append(bare(run, args.steps, args.threads, mujoco.mjtStage.mjSTAGE_VEL))
        t0 = time.perf_counter()
        out = run.run()
        r_times.append((time.perf_counter() - t0) / (args.steps * args.nsim))
        assert all(s.steps == args.steps for s in out)
    single = {"native": [], "python": []}
    for cfg in cfgs[:: max(1, args.nsim // 8)][:8]:
        for backend, times in single.items():
            sim = Simulation(cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"backend": Backend(backend)})}))
            t0 = time.perf_counter()
            sim.run()
            times.append((time.perf_counter() - t0) / args.steps)
    b, v, r = min(b_times), min(v_times), min(r_times)
    s, p = float(np.median(single["native"])), float(np.median(single["python"]))
    print(f"{args.nsim} simulations, {args.steps} steps, {args.threads} threads, RK4 0.5 ms")
    print(f"bare Batch.step        {b * 1e6:8.3f} us per simulation-step")
    print(f"  with stage=VEL       {v * 1e6:8.3f} us per simulation-step   (the stages the controller reads)")
    print(f"batched sweep          {r * 1e6:8.3f} us per simulation-step   ratio batched/bare {r / b:6.2f}")
    print(f"single-run path        {s * 1e6:8.3f} us per simulation-step   ratio single/batched {s / r:6.1f}")
    print(f"  Python reference     {p * 1e6:8.3f} us per simulation-step   ratio single/batched {p / r:6.1f}")
    print(f"sweep throughput       {1 / (r * 6000):8.1f} points/s for 3-s runs (6000 steps)")


if __name__ == "__main__":
    main()
