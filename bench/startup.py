"""Start-up cost of the CLI: how much of a ``twoarm-mj`` command is imports, not work.

    python bench/startup.py [--repeat R]

Measures, as wall times, best of R (interleaved, so background load affects all alike):

- ``python -c "import mujoco, numpy"``: the floor any MuJoCo tool pays;
- ``twoarm-mj --help``, ``twoarm-mj keys`` and ``twoarm-mj --version``: targets under 0.5 s;
- ``twoarm-mj run configs/fig3_critical.yaml --no-recording`` from a fresh process, and the same
  job in this warm process (``write_run(simulate(load_config(...)), recording=False)``: the
  simulation, its analysis and certificates and the run folder, with every import already paid).

The start-up ratio is (CLI wall - warm work) / (import mujoco, numpy): what a command costs beyond
its work, in units of the floor. Target: at most 2.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "fig3_critical.yaml"


def wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    from twoarm_mj import load_config, simulate, write_run
    from twoarm_mj.analysis.certificates import _certify

    cli = [sys.executable, "-m", "twoarm_mj"]
    best: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        write_run(simulate(load_config(CONFIG)), Path(tmp) / "warmup", recording=False)  # imports and native build
        for i in range(args.repeat):
            cases = {
                "import mujoco, numpy": lambda: wall([sys.executable, "-c", "import mujoco, numpy"]),
                "--help": lambda: wall([*cli, "--help"]),
                "--version": lambda: wall([*cli, "--version"]),
                "keys": lambda: wall([*cli, "keys"]),
                "run --no-recording": lambda: wall([*cli, "run", str(CONFIG), "--no-recording", "--out",
                                                    str(Path(tmp) / f"cli{i}")]),
            }
            for name, case in cases.items():
                best[name] = min(best.get(name, float("inf")), case())
            _certify.cache_clear()  # the warm work computes its certificates, as the CLI's run does
            t0 = time.perf_counter()
            write_run(simulate(load_config(CONFIG)), Path(tmp) / f"warm{i}", recording=False)
            best["warm work"] = min(best.get("warm work", float("inf")), time.perf_counter() - t0)

    for name, seconds in best.items():
        print(f"{name:22s} {seconds:6.3f} s")
    ratio = (best["run --no-recording"] - best["warm work"]) / best["import mujoco, numpy"]
    print(f"start-up ratio (run wall - warm work) / (import mujoco, numpy): {ratio:.2f}  (target <= 2)")


if __name__ == "__main__":
    main()
