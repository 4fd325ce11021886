"""What the rerun recording adds to a run's wall time, as ratios.

    python bench/recording_overhead.py [--config configs/fig3_critical.yaml] [--repeat 5]

Two measures, best of R each, interleaved:
- end to end: the wall time of ``twoarm-mj run CONFIG`` with the recording against the same
  command with ``--no-recording`` (what a user waits for: start-up, simulation, all files);
- in process: ``simulate`` + ``write_run`` with the recording against without, after a warm-up
  run (what a script that records many runs pays per run).
Also prints the size of the fig3 ``recording.rrd``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from twoarm_mj.config import load_config
from twoarm_mj.rundir import write_run
from twoarm_mj.runner import simulate


def cli_wall(config: str, out: Path, recording: bool) -> float:
    cmd = [sys.executable, "-m", "twoarm_mj", "run", config, "--out", str(out), "--force"]
    if not recording:
        cmd.append("--no-recording")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def in_process(cfg, out: Path, recording: bool) -> float:
    t0 = time.perf_counter()
    write_run(simulate(cfg), out, recording=recording)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/fig3_critical.yaml")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    try:
        cfg = load_config(args.config)
        in_process(cfg, tmp / "warm", True)
        ends = {True: [], False: []}
        ins = {True: [], False: []}
        for _ in range(args.repeat):
            for rec in (False, True):
                ends[rec].append(cli_wall(args.config, tmp / f"cli{rec}", rec))
                ins[rec].append(in_process(cfg, tmp / f"ip{rec}", rec))
        size = (tmp / "cliTrue" / "recording.rrd").stat().st_size
        print(f"{args.config}: best of {args.repeat}")
        print(f"end to end   {min(ends[False]):.3f} s without, {min(ends[True]):.3f} s with recording, "
              f"ratio {min(ends[True]) / min(ends[False]):.3f}")
        print(f"in process   {min(ins[False]):.3f} s without, {min(ins[True]):.3f} s with recording, "
              f"ratio {min(ins[True]) / min(ins[False]):.3f}")
        print(f"recording.rrd {size / 1e6:.2f} MB")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
