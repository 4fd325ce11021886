"""The run folder: ``trace.parquet``, ``summary.json``, ``config.yaml``, ``recording.rrd``.

Everything is written into a hidden sibling folder first and moved into place when complete,
so a failure or a kill mid-write never leaves a half-written run folder under the real name.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

from twoarm_mj.metrics import Summary, summarize
from twoarm_mj.recording import write_recording
from twoarm_mj.runner import RunResult

__all__ = ["write_run", "FILES"]

FILES = ("trace.parquet", "summary.json", "config.yaml", "recording.rrd")


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def write_run(result: RunResult, out: str | Path, *, recording: bool = True) -> Summary:
    """Write the run folder ``out`` (replacing an older one only once the new one is complete)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        summary = summarize(result)
        result.trace.write_parquet(tmp / "trace.parquet")
        (tmp / "summary.json").write_text(json.dumps(_json_safe(summary.to_dict()), indent=2, allow_nan=False) + "\n")
        (tmp / "config.yaml").write_text(result.config.to_yaml())
        if recording:
            write_recording(result, tmp / "recording.rrd")
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.{os.getpid()}.old")
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary
