"""Peak resident memory of `twoarm-mj run` against the run's length: the trace streams to disk,
so a long run should cost about what a short one does.

    python bench/memory.py [--seconds 600] [--config configs/fig3_critical.yaml] [--recording]

Runs the config for 2 s and for ``--seconds`` (600 s is 1.2 M control steps at 0.5 ms), each in
a fresh process, and prints each one's peak RSS (the child's own high-water mark, VmHWM; ``ru_maxrss`` would start
at the forking parent's size), wall time, and
the difference. A trace held in memory would add about 0.4 KB per step (480 MB for 600 s).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = ("import runpy, sys; sys.argv = ['twoarm-mj', *sys.argv[1:]]\n"
         "try:\n    runpy.run_module('twoarm_mj', run_name='__main__')\n"
         "finally:\n    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
         "    print('PEAK', hwm.split()[1], file=sys.stderr)")


def peak(config: str, seconds: float, out: Path, recording: bool) -> tuple[float, float]:
    args = ["run", config, "--out", str(out), "--set", f"sim.duration={seconds}"] + ([] if recording else
                                                                                      ["--no-recording"])
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    kb = [int(line.split()[1]) for line in proc.stderr.splitlines() if line.startswith("PEAK")][-1]
    return kb / 1024, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--config", default="configs/fig3_critical.yaml")
    parser.add_argument("--recording", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        short = peak(args.config, 2.0, Path(tmp) / "short", args.recording)
        long = peak(args.config, args.seconds, Path(tmp) / "long", args.recording)
    print(f"{args.config}, {'with' if args.recording else 'without'} recording")
    print(f"2 s run        peak {short[0]:7.1f} MB   wall {short[1]:6.1f} s")
    print(f"{args.seconds:g} s run    peak {long[0]:7.1f} MB   wall {long[1]:6.1f} s")
    print(f"difference     {long[0] - short[0]:+7.1f} MB for {int((args.seconds - 2) / 0.0005)} more steps")


if __name__ == "__main__":
    main()
