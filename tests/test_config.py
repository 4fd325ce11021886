"""The config boundary: defaults are the paper's, overrides address any key, the README lists them."""

from __future__ import annotations

import pytest

from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import apply_overrides, config_reference, load_config
from twoarm_mj.errors import ConfigError


def test_defaults_are_the_papers_numerical_example():
    cfg = Config()
    assert [(l.length, l.mass, l.inertia) for l in cfg.scene.links] == [(1, 2, 0.2), (1, 2, 0.2), (0.5, 1, 0.1)]
    assert (cfg.scene.object.length, cfg.scene.object.mass, cfg.scene.object.inertia) == (0.135, 0.5, 0.04)
    assert cfg.task.object_start[:2] == (1.346, 0.0) and cfg.task.object_goal[:2] == (1.8, 0.0)
    assert cfg.task.initial_force == (20.0, 25.0, 0.0)
    assert cfg.scene.gripper_stiffness[:2] == (100.0, 100.0)


def test_overrides_reach_nested_keys_and_list_items_and_broadcast_scalars():
    cfg = load_config(None, ["scene.links.2.mass=1.5", "leader.kp=400", "follower.law=decoupled",
                             "task.initial_force=[10, 0, 1]"])
    assert cfg.scene.links[2].mass == 1.5 and cfg.scene.links[1].mass == 2.0
    assert cfg.leader.kp == (400.0, 400.0, 400.0)
    assert cfg.follower.law == "decoupled" and cfg.task.initial_force == (10.0, 0.0, 1.0)


def test_override_of_a_list_index_out_of_range_is_reported():
    with pytest.raises(ConfigError, match="'3' is not an index of a list of 3"):
        apply_overrides(Config().model_dump(mode="json"), ["scene.links.3.mass=1"])


def test_several_problems_are_all_reported_at_once():
    with pytest.raises(ConfigError) as info:
        load_config(None, ["sim.duration=-1", "leader.kd=[1,2]", "scene.object.mas=1"])
    text = "\n".join(info.value.problems)
    assert len(info.value.problems) == 3
    assert "sim.duration" in text and "leader.kd" in text and "did you mean 'mass'" in text


def test_resolved_yaml_round_trips(tmp_path):
    cfg = load_config(None, ["follower.kp=[49,64,36]", "scene.follower_base.yaw_deg=170"])
    path = tmp_path / "c.yaml"
    path.write_text(cfg.to_yaml())
    assert load_config(path) == cfg


def test_readme_documents_every_config_key(root):
    readme = (root / "README.md").read_text()
    for key, default, meaning in config_reference():
        assert f"| `{key}` | {default} | {meaning} |" in readme, key


def test_a_set_can_open_a_null_section():
    cfg = load_config(None, ["controller_model.object.mass=0.45"])
    assert cfg.controller_model.object.mass == 0.45 and cfg.controller_model.links == cfg.scene.links


def test_exponents_without_sign_or_dot_are_floats_in_files_and_overrides(tmp_path):
    # PyYAML alone (YAML 1.1) reads 1e3 as the string '1e3'; a config would then be refused
    path = tmp_path / "c.yaml"
    path.write_text("follower:\n  kp: [1e3, 2.5e3, 4E2]\n")
    assert load_config(path).follower.kp == (1000.0, 2500.0, 400.0)
    assert load_config(None, ["leader.kp=9e2", "sim.max_force=1e4"]).leader.kp == (900.0,) * 3
    assert load_config(None, ["task.move_time=1"]).task.move_time == 1  # integers stay integers
