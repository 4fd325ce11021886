"""The CLI's conventions: --version, -h, completion, fixed choices, YAML defaults, the JSON Schema,
built-in names, and imports paid only where they are used."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from conftest import ROOT
from twoarm_mj import cli
from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import config_reference, load_config

runner = CliRunner()


def invoke(*args, **kw):
    return runner.invoke(cli.app, [str(a) for a in args], **kw)


def test_version_comes_from_the_package_metadata():
    import twoarm_mj

    assert twoarm_mj.__version__ == metadata.version("twoarm-mj")
    result = invoke("--version")
    assert result.exit_code == 0 and result.stdout.strip() == f"twoarm-mj {metadata.version('twoarm-mj')}"


def test_short_help_defaults_survive_and_completion_is_offered():
    top = invoke("-h")
    assert top.exit_code == 0 and "--install-completion" in top.stdout
    run = invoke("run", "-h")
    assert run.exit_code == 0
    assert "[default: runs/<config stem>/" in run.stdout  # not eaten as rich markup


def test_engine_is_a_fixed_choice(tmp_path):
    result = invoke("sweep", ROOT / "sweeps" / "mass_error.yaml", "--engine", "slurm", "--out", tmp_path / "s")
    assert result.exit_code == 2 and "local" in result.output and "dask" in result.output
    assert not (tmp_path / "s").exists()


def _defaults(cfg: dict, key: str):
    value = cfg
    for part in key.split("."):
        value = value[part]
    return value


def test_keys_prints_defaults_as_yaml_that_reads_back_as_the_default():
    dumped = Config().model_dump(mode="json")
    checked = 0
    for key, default, _ in config_reference():
        if "<i>" in key or default.endswith(" items"):
            continue
        expected = _defaults(dumped, key)
        got = yaml.safe_load(default)
        if isinstance(expected, str):
            got = str(got)
        assert got == expected or (isinstance(expected, list) and np.allclose(got, expected)), (key, default)
        checked += 1
    assert checked > 30
    assert "None" not in invoke("keys").stdout


def test_schema_is_the_configs_json_schema_and_names_every_section():
    result = invoke("schema")
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    assert set(schema["properties"]) == set(Config.model_fields)
    assert schema["additionalProperties"] is False  # a misspelt section is flagged by an editor too
    sim = schema["$defs"]["SimConfig"]["properties"]
    assert set(sim) == set(type(Config().sim).model_fields)


def test_a_built_in_name_runs_the_shipped_config_and_a_local_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = invoke("run", "fig5_small_gains", "--no-recording", "--no-certificates", "--set", "sim.duration=0.2")
    assert result.exit_code == 0, result.output
    (stored,) = (tmp_path / "runs").iterdir()
    assert stored.name.startswith("fig5_small_gains-")  # the overrides' own folder
    assert load_config(stored / "config.yaml").follower.kp == \
        load_config(ROOT / "configs" / "fig5_small_gains.yaml").follower.kp
    (tmp_path / "fig5_small_gains.yaml").write_text("sim: {duration: 0.1}\n")  # the user's own file, same name
    own = invoke("run", "fig5_small_gains.yaml", "--no-recording", "--no-certificates", "--out", tmp_path / "own")
    assert own.exit_code == 0, own.output
    assert load_config(tmp_path / "own" / "config.yaml").sim.duration == 0.1
    missing = invoke("run", "fig9", "--no-recording")
    assert missing.exit_code == 2 and "fig3_critical" in missing.output and "'fig9'" in missing.output
    nowhere = invoke("run", "configs/fig3_critical.yaml", "--no-recording")  # the README's path, in an empty folder
    assert nowhere.exit_code == 2 and "'fig3_critical' is also a built-in name" in nowhere.output


def test_a_bare_name_finds_the_copy_init_made_before_the_built_in_and_says_which(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert invoke("init", ".").exit_code == 0
    copy = tmp_path / "configs" / "fig3_critical.yaml"
    copy.write_text(copy.read_text().replace("duration: 3.0", "duration: 0.5"))
    assert load_config(copy).sim.duration == 0.5, "the shipped file's duration line moved: update this test"
    result = invoke("run", "fig3_critical", "--no-recording", "--no-certificates")
    assert result.exit_code == 0, result.output
    assert "config: configs/fig3_critical.yaml" in result.stderr
    assert load_config(tmp_path / "runs" / "fig3_critical" / "config.yaml").sim.duration == 0.5
    (tmp_path / "fig3_critical.yaml").write_text("sim: {duration: 0.1}\n")  # one beside it wins over configs/
    beside = invoke("run", "fig3_critical", "--no-recording", "--no-certificates", "--out", tmp_path / "b")
    assert beside.exit_code == 0 and "config: fig3_critical.yaml" in beside.stderr
    builtin = invoke("run", "fig5_small_gains", "--no-recording", "--no-certificates", "--set", "sim.duration=0.1",
                     "--out", tmp_path / "c")
    assert builtin.exit_code == 0 and "config: configs/fig5_small_gains.yaml" in builtin.stderr  # init copied it too
    (tmp_path / "configs" / "fig5_small_gains.yaml").unlink()
    gone = invoke("run", "fig5_small_gains", "--no-recording", "--no-certificates", "--set", "sim.duration=0.1",
                  "--out", tmp_path / "d")
    assert gone.exit_code == 0 and "config: the built-in fig5_small_gains" in gone.stderr


def test_init_refuses_a_folder_that_holds_any_file_it_would_write(tmp_path):
    (tmp_path / "lab" / "configs").mkdir(parents=True)
    mine = tmp_path / "lab" / "configs" / "fig3_critical.yaml"
    mine.write_text("# my edits\n")
    result = invoke("init", tmp_path / "lab")
    assert result.exit_code == 2 and "never overwrites" in result.output
    assert mine.read_text() == "# my edits\n"
    assert sorted(p.name for p in (tmp_path / "lab").rglob("*")) == ["configs", "fig3_critical.yaml"]


HEAVY = ("mujoco", "pyarrow", "rerun", "matplotlib", "scipy", "pydantic", "pandas")


@pytest.mark.parametrize("argv, allowed", [
    (["--help"], ()),
    (["--version"], ()),
    (["keys"], ("pydantic",)),
])
def test_light_commands_do_not_import_the_heavy_libraries(argv, allowed):
    code = ("import sys; from twoarm_mj.cli import app\n"
            "try:\n    app(" + repr(argv) + ", prog_name='twoarm-mj')\nexcept SystemExit:\n    pass\n"
            "print(' '.join(m for m in " + repr(HEAVY) + " if m in sys.modules), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    imported = set(done.stderr.split()) - set(allowed)
    assert not imported, f"{argv} imported {sorted(imported)}"


def test_a_run_and_reading_it_back_do_not_import_pandas(tmp_path):
    pytest.importorskip("pandas")  # installed with the test extra; without it this tests nothing
    # pyarrow imports pandas (a quarter of a second) when asked to convert numpy arrays; the trace
    # crosses through buffers instead (pandas is installed with the test extra, so this can fail)
    code = ("import sys; from twoarm_mj.cli import app\n"
            "try:\n    app(['run', 'fig3_critical', '--no-recording', '--out', sys.argv[1]], prog_name='twoarm-mj')\n"
            "except SystemExit as e:\n    assert e.code == 0, e.code\n"
            "from twoarm_mj import read_run\n"
            "trace = read_run(sys.argv[1]).trace\n"
            "assert trace['force'].shape == (len(trace), 3) and trace.data.shape[0] == len(trace)\n"
            "assert sum(len(rows) for _, rows in trace.chunks()) == len(trace)\n"
            "print('IMPORTED', *(m for m in ('pandas', 'rerun', 'matplotlib') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.splitlines()[-1] == "IMPORTED", done.stdout[-2000:]


def test_messages_speak_the_testbeds_words(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("simulation: {duration: 1}\nleader: {kd: 5x}\nsensing: {force_noise: x}\ntask: {move_time: y}\n")
    result = invoke("run", bad, "--no-recording")
    assert result.exit_code == 2
    lines = result.output.splitlines()
    assert any(line.startswith("error: simulation: unknown key (did you mean 'sim'?)") for line in lines), lines
    assert "error: leader.kd: got '5x'; must be a number (the same on all three) or a list of three numbers" in lines
    assert "error: sensing.force_noise: got 'x'; must be a list of three numbers" in lines
    assert "error: task.move_time: got 'y'; must be a number" in lines
    assert "valid tuple" not in result.output and "Input should" not in result.output


@pytest.mark.parametrize("body, line", [
    ({"grid": {"follower.kp": [1, 2]}, "chunk": 0}, "error: sweep.chunk: got 0; must be greater than 0"),
    ({"gird": {"follower.kp": [1, 2]}}, "error: sweep.gird: unknown key (did you mean 'grid'?); allowed here: base,"),
    ({"grid": {"follower.kp": [1, 2]}, "random": {"samples": 2, "axes": {}, "sed": 1}},
     "error: sweep.random.sed: unknown key (did you mean 'seed'?); allowed here: samples, seed, axes"),
    ({"grid": {"follower.kp": [1, 2]}, "refine": {"start": 4}}, "error: sweep: refine needs a grid of exactly two axes"),
    ({"grid": {"follower.kp": [1, 2]}, "base": "nothere.yaml"}, "error: sweep.base: got 'nothere.yaml'; no such file"),
    ({"grid": {"follower.kp": [1, 2]}, "base": None}, "error: sweep.base: missing, and required"),
    ({"random": {"samples": 2, "axes": {"follower.kp": {"choice": []}}}},
     "error: sweep.random.axes: follower.kp: choice needs at least one value"),
    ({"grid": {"follower.kp": [1, 2]}, "set": "x=1"}, "error: sweep.set: got 'x=1'; must be a list"),
    ({"grid": {"follower.kp": [1, 2]}, "refine": 4}, "error: sweep.refine: got 4; must be a mapping with keys start"),
])
def test_a_sweep_files_mistakes_are_named_as_a_configs_are(tmp_path, body, line):
    spec = {"base": str(ROOT / "configs/fig3_critical.yaml"), **body}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({k: v for k, v in spec.items() if v is not None}))
    result = invoke("sweep", tmp_path / "s.yaml", "--out", tmp_path / "o")
    assert result.exit_code == 2 and not (tmp_path / "o").exists()
    assert any(out.startswith(line) for out in result.output.splitlines()), result.output
    assert "Input should" not in result.output and "sweep sweep" not in result.output


def test_a_sweep_reports_each_problem_once_not_once_per_point(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(ROOT / "configs/fig3_critical.yaml"),
                                     "grid": {"follower.kp": [-1, -2, -3, 400], "follower.kd": [1, 2, 3]}}, sort_keys=False))
    result = invoke("sweep", sweep, "--out", tmp_path / "o")
    assert result.exit_code == 2 and not (tmp_path / "o").exists()
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert errors == ["error: point 0 ({'follower.kd': 1, 'follower.kp': -1}): follower.kp: got -1; "
                      "must be greater than or equal to 0; the same at 8 more points"], errors


def test_figures_refuses_before_drawing_anything_when_a_run_folder_it_needs_is_taken(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    other = invoke("run", ROOT / "configs" / "fig2_overdamped.yaml", "--no-recording", "--no-certificates",
                   "--set", "sim.duration=0.1", "--out", tmp_path / "runs" / "fig5_small_gains")
    assert other.exit_code == 0, other.output  # fig5's folder now holds fig2's run
    result = invoke("figures", "--configs", ROOT / "configs")
    assert result.exit_code == 2 and "runs/fig5_small_gains" in result.output and "--force" in result.output
    assert not (tmp_path / "figures").exists() and sorted(p.name for p in (tmp_path / "runs").iterdir()) == \
        ["fig5_small_gains"], "nothing simulated, nothing drawn"


def test_every_shipped_config_and_a_scalar_gain_pass_the_json_schema_and_bad_ones_do_not():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(invoke("schema").stdout)
    shipped = sorted((ROOT / "configs").glob("*.yaml")) + sorted((ROOT / "examples").glob("*.yaml"))
    for path in shipped:
        jsonschema.validate(yaml.safe_load(path.read_text()) or {}, schema)
    scalar = {"follower": {"kp": 400, "kd": 40}, "disturbance": {"leader": [{"kind": "sine", "amplitude": 0.5,
                                                                            "frequency": 2.0}]}}
    jsonschema.validate(scalar, schema)
    load_config(None, ["follower.kp=400", "follower.kd=40"])  # what the schema takes, the loader takes
    for bad in ({"follower": {"kp": [1, 2]}}, {"simulation": {}}, {"sim": {"timestep": "fast"}}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)


def test_a_folder_named_like_a_built_in_does_not_shadow_it_but_a_file_does(tmp_path, monkeypatch):
    from pathlib import Path

    from twoarm_mj.io.bundled import bundled, resolve

    monkeypatch.chdir(tmp_path)
    (tmp_path / "gains").mkdir()  # what `twoarm-mj sweep gains --out gains` leaves
    assert resolve(Path("gains"), "sweeps", "SWEEP") == bundled("sweeps") / "gains.yaml"
    (tmp_path / "fig3_critical.yaml").write_text("sim: {duration: 0.1}\n")
    assert resolve(Path("fig3_critical.yaml"), "configs", "CONFIG") == Path("fig3_critical.yaml")
    assert resolve(Path("sub/none.yaml"), "configs", "CONFIG") == Path("sub/none.yaml")  # its loading reports it


def test_figures_finds_each_paper_config_as_run_does_so_its_runs_are_reused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert invoke("init", ".").exit_code == 0
    (tmp_path / "fig3_critical.yaml").write_text(  # the user's own, beside init's copy: run and figures take it
        (tmp_path / "configs" / "fig3_critical.yaml").read_text().replace("duration: 3.0", "duration: 0.4"))
    assert invoke("run", "fig3_critical", "--no-recording").exit_code == 0
    result = invoke("figures")
    assert result.exit_code == 0, result.output
    assert "fig3: fig3_critical.yaml" in result.stderr and "reused runs/fig3_critical" in result.stdout
    assert load_config(tmp_path / "runs" / "fig3_critical" / "config.yaml").sim.duration == 0.4
