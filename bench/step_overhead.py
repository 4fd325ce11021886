"""Per-step cost of a run against a bare ``mj_step`` loop on the same model, in one process.

    python bench/step_overhead.py [--steps N] [--repeat R]

Prints both per-step wall times and their ratio (the run: dynamics terms, both control laws,
divergence checks, buffering the trace; the recording is written after the loop and is not
counted). Best of R repeats for each, interleaved, so background load affects both alike.
The run uses the compiled loop (``sim.backend=native``, the default where a C compiler is
found); the Python reference loop's ratio is printed for comparison.
"""

from __future__ import annotations

import argparse
import time

import mujoco

from twoarm_mj.model.config import Backend
from twoarm_mj.model.loading import load_config
from twoarm_mj.loop import Simulation


def bare_step(sim: Simulation, steps: int) -> float:
    """Seconds per step of mj_step alone from the run's initial state, constant ctrl."""
    m, d = sim.model, sim.params.initial_data()
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / steps


def run_step(cfg, steps: int, backend: str) -> float:
    sim = Simulation(cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"backend": Backend(backend)})}))
    t0 = time.perf_counter()
    result = sim.run()
    assert result.divergence is None and len(result.trace) == steps and result.backend == backend
    return (time.perf_counter() - t0) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--config", default="configs/fig3_critical.yaml")
    args = parser.parse_args()
    cfg = load_config(args.config, [f"sim.duration={args.steps * 0.0005}", "sim.timestep=0.0005"])
    sim = Simulation(cfg)
    bare, ours, ref = [], [], []
    for _ in range(args.repeat):
        bare.append(bare_step(sim, args.steps))
        ours.append(run_step(cfg, args.steps, "native"))
        ref.append(run_step(cfg, args.steps, "python"))
    b, o, p = min(bare), min(ours), min(ref)
    print(f"integrator {cfg.sim.integrator.value}, {args.steps} steps, best of {args.repeat}")
    print(f"bare mj_step              {b * 1e6:8.2f} us/step")
    print(f"twoarm-mj run (native)    {o * 1e6:8.2f} us/step")
    print(f"  Python reference loop   {p * 1e6:8.2f} us/step   ratio {p / b:6.2f}")
    print(f"ratio                     {o / b:8.2f}")


if __name__ == "__main__":
    main()
