"""What the rerun recording adds to a run's wall time, as ratios.

    python bench/recording_overhead.py [--config configs/fig3_critical.yaml] [--repeat 5]

Two measures, R of each, interleaved:
- end to end: the median wall time of ``twoarm-mj run CONFIG`` with the recording against the
  same command with ``--no-recording`` (what a user waits for: start-up, simulation, all
  files; the median, as process start-up jitters by a few hundred ms on a shared machine);
- in process: best ``simulate`` + best ``write_run`` with the recording, against the same
  without it, after a warm-up (what a script that records many runs pays per run; timing the
  parts apart keeps the simulation's own jitter out of the ratio).
Also prints the size of the fig3 ``recording.rrd``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from twoarm_mj.model.loading import load_config
from twoarm_mj.io.rundir import write_run
from twoarm_mj.loop import simulate


def cli_wall(config: str, out: Path, recording: bool) -> float:
    cmd = [sys.executable, "-m", "twoarm_mj", "run", config, "--out", str(out), "--force"]
    if not recording:
        cmd.append("--no-recording")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/fig3_critical.yaml")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    try:
        cfg = load_config(args.config)
        result = simulate(cfg)
        write_run(result, tmp / "warm", recording=True)
        ends = {True: [], False: []}
        writes = {True: [], False: []}
        sims = []
        for _ in range(args.repeat):
            sims.append(timed(lambda: simulate(cfg)))
            for rec in (False, True):
                ends[rec].append(cli_wall(args.config, tmp / f"cli{rec}", rec))
                writes[rec].append(timed(lambda rec=rec: write_run(result, tmp / f"ip{rec}", recording=rec)))
        ins = {rec: [min(sims) + min(writes[rec])] for rec in (False, True)}
        size = (tmp / "cliTrue" / "recording.rrd").stat().st_size
        print(f"{args.config}: best of {args.repeat}")
        e_without, e_with = statistics.median(ends[False]), statistics.median(ends[True])
        print(f"end to end   {e_without:.3f} s without, {e_with:.3f} s with recording (medians), "
              f"ratio {e_with / e_without:.3f}")
        print(f"in process   {min(ins[False]):.3f} s without, {min(ins[True]):.3f} s with recording, "
              f"ratio {min(ins[True]) / min(ins[False]):.3f}")
        print(f"recording.rrd {size / 1e6:.2f} MB")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
