"""Property test: random mutations of the shipped configs and random --set strings never break
the CLI. Every invocation exits 0 (it ran) or 2 (bad input, with an `error:` line), never 1,
never a traceback."""

from __future__ import annotations

import itertools
import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from conftest import CONFIGS
from twoarm_mj import cli
from twoarm_mj.model.loading import config_reference

runner = CliRunner()
KEYS = [key.replace(".<i>.", ".1.") for key, _, _ in config_reference()]
_counter = itertools.count()

scalars = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(-1e3, 1e3), st.booleans(), st.none(), st.text(max_size=8),
    st.sampled_from(["paper", "decoupled", "RK4", "Euler", "decay", "sine", ".nan", "-.inf", "1e400", "[", "{a: 1}"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=6)


def _yaml(value) -> str:
    if isinstance(value, str):
        return value  # raw: may be YAML of any kind, or not YAML at all
    return json.dumps(value, allow_nan=True).replace("NaN", ".nan").replace("Infinity", ".inf")


mutation = st.one_of(
    st.tuples(st.sampled_from(KEYS), values).map(lambda kv: f"{kv[0]}={_yaml(kv[1])}"),
    st.tuples(st.sampled_from(KEYS), st.text(max_size=12)).map(lambda kv: f"{kv[0]}{kv[1]}"),
    st.text(max_size=20),  # anything at all
    st.sampled_from(["disturbance.leader=[{kind: noise, amplitude: 1}]", "controller_model={object: {mass: 2}}",
                     "sensing.filter_tau=0.01", "actuation.follower_torque_limit=5", "sim.control_period=0.001"]),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(config=st.sampled_from(CONFIGS), mutations=st.lists(mutation, max_size=3), certificates=st.booleans())
def test_random_input_gives_exit_0_or_2_with_a_message_and_never_a_traceback(tmp_path, config, mutations,
                                                                              certificates):
    args = ["run", str(config), "--out", str(tmp_path / f"run{next(_counter)}"), "--no-recording"]
    args += [] if certificates else ["--no-certificates"]  # half of them through the certificates too
    for m in mutations:
        args += ["--set", m]
    # keep every example short: a few control steps at the physics' own rate
    args += ["--set", "sim.duration=0.004", "--set", "sim.timestep=0.0005", "--set", "sim.control_period=null"]
    res = runner.invoke(cli.app, args)
    text = res.stdout + res.stderr
    assert res.exit_code in (0, 2), (args, text, res.exception)
    assert "Traceback" not in text
    if res.exit_code == 2:
        assert res.stderr.startswith("error: "), (args, res.stderr)
    else:
        assert "verdict" in res.stdout
