"""Hostile or careless YAML: alias bombs, huge, deep or recursive input, duplicate keys, binary
files and directories are refused with exit 2 and bounded work, never an internal error."""

from __future__ import annotations

import json
import pathlib
import resource
import subprocess
import sys
import time

import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.errors import MAX_LINE, MAX_PROBLEMS, ConfigError, short_repr
from twoarm_mj.model.loading import MAX_ALIASES, MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, load_config, load_yaml
from twoarm_mj.sweep.points import expand_points, point_configs
from twoarm_mj.sweep.spec import MAX_POINTS, SweepSpec, load_sweep

runner = CliRunner()

# 9 levels of 9 aliases: 10^9 leaves from 0.4 KB (it took 41 s and 3.2 GB before the caps)
BOMB = "\n".join(['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
                 + [f"{n}: &{n} [{','.join(['*' + p] * 9)}]" for p, n in zip("abcdefgh", "bcdefghi")]) + "\n"


def invoke(*args):
    return runner.invoke(cli.app, [str(a) for a in args])


def refused(text: str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_yaml(text, "T")
    return info.value.problems


@pytest.fixture(params=["libyaml", "python"])
def either_loader(request, monkeypatch):
    """Run a test with PyYAML's C loader (the default where it is built) and its pure-Python one."""
    home = sys.modules[load_yaml.__module__]  # the module whose _Loader load_yaml uses
    if request.param == "python":
        class PyLoader(yaml.SafeLoader):
            yaml_implicit_resolvers = home._Loader.yaml_implicit_resolvers  # 1e8 is a float

        monkeypatch.setattr(home, "_Loader", PyLoader)
    elif not issubclass(home._Loader, getattr(yaml, "CSafeLoader", ())):
        pytest.skip("PyYAML without libyaml")


# Alias bombs and caps ---------------------------------------------------------------------------

CHILD = """
import json, resource, sys, time
from twoarm_mj.cli import app
before, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter()
try:
    app(sys.argv[1:], prog_name="twoarm-mj")
except SystemExit as exc:
    code = exc.code
grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
print(json.dumps({"code": code, "grown_kb": grown, "seconds": time.perf_counter() - t0}))
"""


def test_the_billion_laughs_bomb_is_refused_within_seconds_and_with_bounded_memory(tmp_path):
    (tmp_path / "bomb.yaml").write_text(BOMB + "sim: {timestep: *i}\n")
    assert len(BOMB) < 512

    def address_space_2gb():  # a regression fails the test instead of eating the machine
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", CHILD, "run", "bomb.yaml", "--out", "X"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60, preexec_fn=address_space_2gb)
    wall = time.perf_counter() - t0
    child = json.loads(res.stdout.strip().splitlines()[-1])
    assert child["code"] == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        f"error: config: 'bomb.yaml': more than {MAX_NODES:,} values once aliases (*name) are expanded; "
        f"at most {MAX_NODES:,} are allowed"]
    assert child["grown_kb"] < 50_000, "peak RSS grew by more than 50 MB while refusing a 0.4 KB file"
    assert child["seconds"] < 5 and wall < 30
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.yaml"]  # no X/


def test_a_bomb_in_a_set_value_or_a_sweep_file_is_refused_naming_it(tmp_path, root):
    flow = "{" + BOMB.strip().replace("\n", ", ") + "}"  # the bomb on one line
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", tmp_path / "o", "--set", f"follower={flow}")
    assert res.exit_code == 2 and not (tmp_path / "o").exists()
    assert f"error: --set follower: more than {MAX_NODES:,} values" in res.stderr
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"base: {root / 'configs/fig3_critical.yaml'}\nx: &x [1, 2]\n" + BOMB + "grid: {follower.kp: *i}\n")
    with pytest.raises(ConfigError, match=rf"^sweep: '{sweep}': more than {MAX_NODES:,} values"):
        load_sweep(sweep)


def test_values_aliases_and_depth_are_capped_and_what_is_under_the_caps_loads(either_loader):
    assert len(load_yaml("[" + "1, " * (MAX_NODES // 10) + "1]")) == MAX_NODES // 10 + 1
    assert refused("[" + "1, " * MAX_NODES + "1]") == [
        f"T: more than {MAX_NODES:,} values once aliases (*name) are expanded; at most {MAX_NODES:,} are allowed"]
    assert load_yaml("a: &a 1\nb: [" + ", ".join(["*a"] * MAX_ALIASES) + "]")["b"] == [1] * MAX_ALIASES
    assert refused("a: &a 1\nb: [" + ", ".join(["*a"] * (MAX_ALIASES + 1)) + "]") == [
        f"T: more than {MAX_ALIASES:,} aliases (*name); at most {MAX_ALIASES:,} are allowed"]
    deepest: list = []
    for _ in range(MAX_DEPTH - 1):
        deepest = [deepest]
    assert load_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH) == deepest
    assert refused("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)) == [
        f"T: more than {MAX_DEPTH} levels of nesting; at most {MAX_DEPTH} are allowed"]
    # each anchor 40 deep, 10 of them chained: 400 levels once expanded (json.dumps would recurse)
    chain = ["a0: &a0 " + "[" * 40 + "1" + "]" * 40]
    chain += [f"a{i}: &a{i} " + "[" * 40 + f"*a{i - 1}" + "]" * 40 for i in range(1, 10)]
    assert refused("\n".join(chain)) == [f"T: more than {MAX_DEPTH} levels of nesting; at most {MAX_DEPTH} are allowed"]
    assert refused("a: &a [1, *a]") == [
        "T line 1: an alias (*name) inside the node it names; recursive structures are not allowed"]
    assert load_yaml("a: 1e8\nb: 2.5E-3\nc: 1_000\n") == {"a": 1e8, "b": 2.5e-3, "c": 1000}


def test_bombs_are_refused_by_both_loaders_in_bounded_time(either_loader):
    t0 = time.perf_counter()
    assert refused(BOMB)[0].startswith(f"T: more than {MAX_NODES:,} values once aliases")
    assert time.perf_counter() - t0 < 10


def test_a_file_over_the_size_cap_is_refused_before_it_is_parsed(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# padding\n" * (MAX_FILE_BYTES // 10 + 1))
    with pytest.raises(ConfigError) as info:
        load_config(big)
    assert info.value.problems == [f"config: '{big}' is over 4 MB; at most 4 MB is allowed"]


def test_values_that_cannot_be_built_are_exit_2_not_internal_errors(tmp_path):
    for text in ("sim: {timestep: " + "1" * 5000 + "}\n", "sim: {timestep: !!bool maybe}\n",
                 "sim: {timestep: !!timestamp soon}\n"):
        (tmp_path / "c.yaml").write_text(text)
        res = invoke("run", tmp_path / "c.yaml", "--out", tmp_path / "o")
        assert res.exit_code == 2, res.output
        assert f"error: config: '{tmp_path / 'c.yaml'}': a value cannot be built" in res.stderr


# Duplicate keys ---------------------------------------------------------------------------------

def test_a_duplicate_key_at_any_depth_is_refused_naming_key_line_and_section(tmp_path, either_loader):
    path = tmp_path / "x.yaml"
    path.write_text("sim:\n  duration: 0.5\nfollower:\n  law: paper\n  kp: [1, 1, 1]\n  kd: [2, 2, 2]\n"
                    "  kp: [900, 900, 900]\n")
    res = invoke("run", path, "--out", tmp_path / "o")
    assert res.exit_code == 2 and not (tmp_path / "o").exists()
    assert res.stderr.splitlines() == [
        f"error: config: '{path}' line 7: duplicate key 'kp' (in follower; first at line 5); give each key once"]
    assert refused("a: 1\nb: 2\na: 3\n") == ["T line 3: duplicate key 'a' (first at line 1); give each key once"]
    assert refused("d:\n  leader:\n    - {kind: step, t: 1, t: 2}\n") == [
        "T line 3: duplicate key 't' (in d.leader.0; first at line 3); give each key once"]
    assert refused("1: a\n0x1: b\n")[0].startswith("T line 2: duplicate key '0x1'")  # the same int


def test_keys_merged_with_double_angle_brackets_may_be_overridden(either_loader):
    assert load_yaml("base: &b {kp: 1, kd: 2}\nf:\n  <<: *b\n  kp: 3\n")["f"] == {"kp": 3, "kd": 2}
    assert load_yaml("a: {x: 1}\nb: {x: 1}\n") == {"a": {"x": 1}, "b": {"x": 1}}  # same key, two mappings


def test_duplicate_keys_in_set_values_and_sweep_files_are_refused(tmp_path, root):
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", tmp_path / "o",
                 "--set", "follower={kp: [1, 1, 1], kp: [2, 2, 2]}")
    assert res.exit_code == 2
    assert ("error: --set follower line 1: duplicate key 'kp' (first at line 1); give each key once"
            in res.stderr.splitlines())
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: b.yaml\ngrid:\n  follower.kp: [100, 200]\n  follower.kp: [300]\n")
    with pytest.raises(ConfigError) as info:
        load_sweep(sweep)
    assert info.value.problems == [
        f"sweep: '{sweep}' line 4: duplicate key 'follower.kp' (in grid; first at line 3); give each key once"]


# Files that are not YAML files --------------------------------------------------------------------

def test_a_directory_binary_or_unreadable_file_is_named_for_what_it_is(tmp_path, root, monkeypatch):
    res = invoke("run", tmp_path, "--out", tmp_path / "o")
    assert res.exit_code == 2 and f"error: config: '{tmp_path}' is a directory, not a YAML file" in res.stderr
    (tmp_path / "img.yaml").write_bytes(b"\x89PNG\r\n\x1a\n")
    (tmp_path / "nul.yaml").write_bytes(b"sim: {}\n\x00\x00")
    for name, byte in (("img.yaml", 0), ("nul.yaml", 8)):
        res = invoke("run", tmp_path / name, "--out", tmp_path / "o")
        assert res.exit_code == 2
        assert f"'{tmp_path / name}' is not a text file (byte {byte} is not UTF-8 text)" in res.stderr
    locked = tmp_path / "locked.yaml"
    locked.write_text("sim: {}\n")
    real_open = pathlib.Path.open

    def deny(self, *args, **kwargs):  # chmod 000 does not stop root, who may run the tests
        if self == locked:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "open", deny)
    res = invoke("run", locked, "--out", tmp_path / "o")
    assert res.exit_code == 2 and f"error: config: '{locked}' is unreadable (Permission denied)" in res.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match=rf"^sweep: '{tmp_path}' is a directory, not a YAML file$"):
        load_sweep(tmp_path)
    if pathlib.Path("/dev/null").exists():
        with pytest.raises(ConfigError, match=r"^config: '/dev/null' is not a regular file"):
            load_config("/dev/null")
    with pytest.raises(ConfigError, match=r"^config: file '.*nowhere.yaml' does not exist$"):
        load_config(tmp_path / "nowhere.yaml")


# Bounded error output ---------------------------------------------------------------------------

def test_a_config_error_lists_twenty_problems_and_counts_the_rest():
    assert ConfigError([f"p{i}" for i in range(MAX_PROBLEMS + 1)]).problems[-1] == f"p{MAX_PROBLEMS}"
    problems = ConfigError([f"p{i}" for i in range(95)]).problems
    assert len(problems) == MAX_PROBLEMS + 1 == 21
    assert problems[:2] == ["p0", "p1"] and problems[-1] == f"... and {95 - MAX_PROBLEMS} more problems"
    assert ConfigError(["a", "b"], more=1).problems == ["a", "b", "... and 1 more problem"]
    assert len(ConfigError(["k" * 10**6]).problems[0]) == MAX_LINE


def test_the_cli_prints_at_most_twenty_one_error_lines(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("".join(f"unknown_{i}: 1\n" for i in range(40)))
    res = invoke("run", path, "--out", tmp_path / "o")
    lines = res.stderr.splitlines()
    assert res.exit_code == 2 and len(lines) == 21
    assert lines[0].startswith("error: unknown_0: unknown key") and lines[-1] == "error: ... and 20 more problems"


def test_error_messages_repr_huge_values_with_bounded_work():
    bomb = ["lol"] * 9
    for _ in range(8):
        bomb = [bomb] * 9  # 9^9 leaves, shared as YAML aliases share them
    t0 = time.perf_counter()
    text = short_repr(bomb)
    assert len(text) <= 60 and text.startswith("[[[[") and time.perf_counter() - t0 < 1
    assert short_repr({"k": "v" * 10**6}, 120).endswith("...") and len(short_repr("v" * 10**6, 120)) == 120


def test_a_sweep_point_error_shows_its_values_cut_short(tmp_path, root):
    spec = SweepSpec(base=str(root / "configs/fig3_critical.yaml"), grid={"follower.kp": [[5] * 5000]})
    _, points = expand_points(spec)
    with pytest.raises(ConfigError) as info:
        point_configs(spec, tmp_path, points)
    (line,) = info.value.problems
    assert line.startswith("point 0 ({'follower.kp': [5, 5, 5,") and "...]})" in line
    assert "expected 3 values, got 5000" in line and len(line) < 300


def test_sweeps_that_would_make_too_many_points_are_refused(root):
    base = str(root / "configs/fig3_critical.yaml")
    with pytest.raises(ConfigError, match=rf"linspace needs \[start, stop, count\] with 1 <= count <= {MAX_POINTS:,}"):
        expand_points(SweepSpec(base=base, grid={"follower.kp": {"linspace": [1, 2, 1e9]}}))
    with pytest.raises(ConfigError, match=rf"grid makes 2,000,000 points \(2000 x 1000\); at most {MAX_POINTS:,}"):
        expand_points(SweepSpec(base=base, grid={"follower.kp": {"linspace": [1, 2, 2000]},
                                                 "follower.kd": {"linspace": [1, 2, 1000]}}))
    with pytest.raises(ConfigError, match=rf"random.samples: got 1,000,000,000; at most {MAX_POINTS:,}"):
        expand_points(SweepSpec(base=base, random={"samples": 10**9, "axes": {"follower.kp": {"uniform": [1, 2]}}}))
    assert len(expand_points(SweepSpec(base=base, grid={"follower.kp": {"linspace": [1, 2, 300]},
                                                        "follower.kd": [1, 2]}))[1]) == 600
