"""How conservative is the paper's sufficient condition? A gain sweep, checked against physics.

    python studies/conservativeness.py [--duration 3.0]

For three scenes (the paper's, with its follower law; the paper's with the decoupled law; arms
and object ten times heavier with the decoupled law) it runs a grid of gains, leader and
follower alike: K_p = omega^2 for omega in 10..50 rad/s and K_d = 2 zeta omega for zeta in
0.3..3. For each scene it prints how many runs were stable (not diverged), how many of those
the condition lambda_2 < Lambda_2 certifies, and whether every certified run did what its
theorem predicts.
"""

from __future__ import annotations

import argparse
import itertools

from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.model.loading import load_config
from twoarm_mj.loop import simulate

HEAVY = ["scene.links=[{length: 1, mass: 20, inertia: 2}, {length: 1, mass: 20, inertia: 2}, "
         "{length: 0.5, mass: 10, inertia: 1}]", "scene.object.mass=5", "scene.object.inertia=0.4"]
SCENES = {
    "paper scene, paper law": ["follower.law=paper"],
    "paper scene, decoupled law": ["follower.law=decoupled"],
    "10x heavier, decoupled law": ["follower.law=decoupled", *HEAVY],
}
OMEGAS = (10, 15, 20, 30, 40, 50)
ZETAS = (0.3, 0.7, 1.0, 2.0, 3.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args()
    print(f"{'scene':30s} {'runs':>5s} {'stable':>7s} {'certified':>10s} {'fraction':>9s} {'certified ran as predicted':>27s}")
    for name, sets in SCENES.items():
        stable = certified = kept = 0
        lam2 = []
        for w, z in itertools.product(OMEGAS, ZETAS):
            gains = [f"{arm}.{g}={v}" for arm in ("leader", "follower")
                     for g, v in (("kp", w * w), ("kd", 2 * z * w))]
            cfg = load_config(None, [*sets, *gains, f"sim.duration={args.duration}"])
            s = evaluate(simulate(cfg)).stability
            lam2.append(s.lambda_2)
            if s.observed != "diverged":
                stable += 1
                certified += s.condition_holds
            if s.condition_holds:
                kept += bool(s.agrees)
        runs = len(OMEGAS) * len(ZETAS)
        frac = certified / stable if stable else float("nan")
        print(f"{name:30s} {runs:5d} {stable:7d} {certified:10d} {frac:9.0%} {f'{kept} of {certified}':>27s}"
              f"   lambda_2 in [{min(lam2):.3g}, {max(lam2):.3g}]")


if __name__ == "__main__":
    main()
