"""Data that loads anywhere: provenance in every file, units on every column, integer counts,
SQL-friendly names, and the trace as Arrow (or pandas) from Python."""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
from datetime import datetime, timezone

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

import twoarm_mj
from conftest import ROOT
from twoarm_mj import cli, load_config, read_run, simulate, write_run
from twoarm_mj.loop.trace import COLUMNS

runner = CliRunner()
SHORT = ["sim.duration=0.2"]


def _check_provenance(prov: dict, cfg_json: str | None) -> None:
    assert prov["twoarm_mj"] == twoarm_mj.__version__ and prov["mujoco"] == mujoco.__version__
    assert prov["python"] == platform.python_version() and prov["platform"].startswith(sys.platform)
    assert prov["git"] == subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                                         text=True).stdout.strip()
    age = datetime.now(timezone.utc) - datetime.fromisoformat(prov["created"])
    assert 0 <= age.total_seconds() < 600
    if cfg_json is not None:
        assert prov["config_sha256"] == hashlib.sha256(cfg_json.encode()).hexdigest()[:16]


def test_a_run_folder_carries_its_provenance_and_units(tmp_path):
    cfg = load_config(ROOT / "configs" / "torque_limits.yaml", SHORT)
    result = simulate(cfg)
    write_run(result, tmp_path / "r", recording=False)
    stored = read_run(tmp_path / "r")
    _check_provenance(stored.provenance, cfg.model_dump_json())
    assert stored.provenance["backend"] == result.backend
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["provenance"] == stored.provenance

    schema = pq.read_schema(tmp_path / "r" / "trace.parquet")
    assert json.loads(schema.metadata[b"twoarm_mj"]) == stored.provenance
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units["time"] == "s" and units["force_phi"] == "N m" and units["error_dot_q2"] == "rad/s"
    assert units["leader_y_des"] == "m" and units["tau_follower_3"] == "N m" and set(units) == {"step", *COLUMNS}
    assert schema.field("step").type == pa.int64()
    assert schema.field("sat_leader").type == pa.int32() and schema.field("sat_follower").type == pa.int32()
    sat = pq.read_table(tmp_path / "r" / "trace.parquet", columns=["sat_leader"]).column(0).to_numpy()
    assert sat.max() >= 1, "torque_limits.yaml clips at the start: the count must survive as an integer"
    assert len({n.lower() for n in schema.names}) == len(schema.names)


def test_the_trace_to_arrow_from_memory_and_from_the_file_agree(tmp_path):
    result = simulate(load_config(ROOT / "configs" / "fig3_critical.yaml", SHORT))
    in_memory = result.trace.to_arrow()
    assert in_memory.column_names == ["step", *COLUMNS]
    np.testing.assert_array_equal(in_memory.column("force_y").to_numpy(), result.trace["force_y"])
    np.testing.assert_array_equal(result.trace["step"], np.arange(len(result.trace)))
    write_run(result, tmp_path / "r", recording=False)
    on_disk = read_run(tmp_path / "r").trace.to_arrow()
    assert on_disk.select(in_memory.column_names).equals(in_memory)  # the data; the file adds provenance
    if not _has_pandas():
        with pytest.raises(ImportError, match="pip install pandas"):
            result.trace.to_pandas()
    else:
        frame = result.trace.to_pandas()
        assert list(frame.columns) == ["step", *COLUMNS] and len(frame) == len(result.trace)


def _has_pandas() -> bool:
    try:
        import pandas  # noqa: F401
    except ImportError:
        return False
    return True


def test_results_parquet_names_axes_for_sql_and_carries_units_and_provenance(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(ROOT / "configs/fig3_critical.yaml"), "set": SHORT,
                                     "grid": {"follower.kp": [400, 900], "scene.object.mass": [0.5, 0.6]},
                                     "chunk": 2, "certificates": False}, sort_keys=False))
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    schema = pq.read_schema(tmp_path / "o" / "results.parquet")
    assert schema.names[:3] == ["point", "follower_kp", "scene_object_mass"]
    assert all(n.replace("_", "").isalnum() for n in schema.names)  # plain identifiers: no quoting in SQL
    assert len({n.lower() for n in schema.names}) == len(schema.names)
    kp = schema.field("follower_kp").metadata
    assert kp[b"key"] == b"follower.kp" and kp[b"unit"] == b"1/s^2"
    assert schema.field("scene_object_mass").metadata[b"unit"] == b"kg"
    assert schema.field("settling_time_force").metadata[b"unit"] == b"s"
    assert schema.field("max_tracking_error").metadata[b"unit"] == b"m"
    assert schema.field("steps").type == pa.int64() and schema.field("saturated_steps").type == pa.int64()
    prov = json.loads(schema.metadata[b"twoarm_mj"])
    _check_provenance(prov, load_config(ROOT / "configs/fig3_critical.yaml", SHORT).model_dump_json())
    assert prov["points"] == 4


def test_axes_that_would_share_a_column_are_refused(tmp_path):
    from twoarm_mj.errors import ConfigError
    from twoarm_mj.sweep.points import expand_points
    from twoarm_mj.sweep.spec import SweepSpec

    spec = SweepSpec(base=str(ROOT / "configs/fig3_critical.yaml"),
                     grid={"task.object_goal.0": [1.7], "task.object_goal_0": [1.8]})
    with pytest.raises(ConfigError, match="same results column 'task_object_goal_0'"):
        expand_points(spec)
