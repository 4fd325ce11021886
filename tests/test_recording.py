"""The rerun recording read back: series equal the trace sample for sample, the file is whole,
the default blueprint puts x, y and phi on plots of their own with legends at the right."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rerun.blueprint as rrb

from conftest import run_config
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.metrics import summarize
from twoarm_mj.io.recording import SERIES, write_recording
from twoarm_mj.io.recording_scene import ARROW_SCALE, scene_rows


def read_entities(path):
    """{entity: [record batches]} of the recording store in an .rrd file."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches, name):
    """(sim_time ns, values) of a temporal column over all of an entity's chunks, time-ordered."""
    parts = [b for b in batches if name in b.schema.names and "sim_time" in b.schema.names]
    t = np.concatenate([b.column("sim_time").cast("int64").to_numpy() for b in parts])
    v = np.concatenate([np.array(b.column(name).to_pylist(), dtype=float) for b in parts])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


@pytest.fixture(scope="module")
def fig3_recording(tmp_path_factory):
    result = run_config("fig3_critical")
    path = tmp_path_factory.mktemp("rec") / "recording.rrd"
    write_recording(result, evaluate(result), path)
    return result, path, read_entities(path)


def test_every_series_equals_the_trace_sample_for_sample(fig3_recording):
    result, _, entities = fig3_recording
    tr = result.trace
    expected_t = np.arange(len(tr), dtype=np.int64) * 500_000  # integer nanoseconds, no float drift
    for entity, (source, _, _) in SERIES.items():
        if f"/{entity}" not in entities:  # measured force and saturation: only when configured
            assert entity in ("force/F_measured", "torque/saturated_leader", "torque/saturated_follower")
            continue
        t, values = column(entities[f"/{entity}"], "Scalars:scalars")
        expected = tr[source] if isinstance(source, str) else np.column_stack([tr[c] for c in source])
        np.testing.assert_array_equal(t, expected_t, err_msg=entity)
        np.testing.assert_array_equal(values, expected, err_msg=entity)
    steps = np.concatenate([b.column("step").to_numpy() for b in entities["/force/F"] if "step" in b.schema.names])
    np.testing.assert_array_equal(np.sort(steps), np.arange(len(tr)))


def test_the_file_has_its_footer_and_no_temporary_is_left(fig3_recording):
    _, path, _ = fig3_recording
    assert b"RRF2FOOT" in path.read_bytes()[-16:]
    assert [p.name for p in path.parent.iterdir()] == ["recording.rrd"]


def test_the_scene_moves_and_the_force_arrow_is_F_at_the_grasp_point(fig3_recording):
    result, _, entities = fig3_recording
    tr = result.trace
    rows = scene_rows(len(tr), result.config.sim.timestep)
    t, vectors = column(entities["/scene/force"], "Arrows3D:vectors")
    vectors = vectors.reshape(-1, 3)  # one arrow instance per row
    np.testing.assert_array_equal(t, rows * 500_000)
    np.testing.assert_allclose(vectors[:, :2], tr["force"][rows, :2] * ARROW_SCALE, rtol=1e-6, atol=1e-9)
    assert np.linalg.norm(vectors[0]) > 0.3 and np.linalg.norm(vectors[-1]) < 1e-6, "the arrow shrinks to zero"
    _, links = column(entities["/scene/links"], "Capsules3D:translations")
    assert links.shape == (len(rows), 6, 3) and not np.allclose(links[0], links[-1]), "the arms move"
    _, grasp = column(entities["/scene/grasp"], "Points3D:positions")
    grasp = grasp.reshape(-1, 3)
    np.testing.assert_allclose(grasp[-1, 0], result.config.task.object_goal[0] + 0.0675, atol=1e-3)


def test_the_verdict_is_marked_where_the_run_diverged(tmp_path):
    result = run_config("fig5_small_gains")
    summary = summarize(result)
    write_recording(result, evaluate(result), tmp_path / "r.rrd")
    entities = read_entities(tmp_path / "r.rrd")
    t, _ = column(entities["/force/verdict"], "Scalars:scalars")
    assert t.tolist() == [int(round(summary.diverged_at * 1e9))]
    text = [b.column("TextLog:text").to_pylist() for b in entities["/events"]]
    assert "diverged" in str(text) and summary.reason[:30] in str(text)


def test_the_recording_carries_V_beside_the_certified_level(tmp_path):
    result = run_config("disturbed_persistent")
    ev = evaluate(result)
    write_recording(result, ev, tmp_path / "r.rrd")
    entities = read_entities(tmp_path / "r.rrd")
    _, V = column(entities["/stability/V"], "Scalars:scalars")
    np.testing.assert_array_equal(V.ravel(), ev.V)
    _, z = column(entities["/stability/z"], "Scalars:scalars")
    np.testing.assert_array_equal(z[:, 0], ev.z_norm)
    sdp = ev.stability["sdp"]
    _, V_sdp = column(entities["/stability/V_sdp"], "Scalars:scalars")
    assert sdp["level"] is not None and V_sdp.shape == (len(ev.rows), 2)
    np.testing.assert_array_equal(V_sdp[:, 0], ev.V_sdp)
    assert (V_sdp[:, 1] == sdp["level"]).all()
    assert math.isclose(V_sdp[0, 0], sdp["initial_level"], rel_tol=1e-12), "the run starts at V(z0)"
    assert math.isclose(V_sdp[:, 0].max(), sdp["max_level"], rel_tol=1e-9)


def test_x_y_and_phi_of_the_object_are_entities_of_their_own_beside_their_desired_values(fig3_recording):
    result, _, entities = fig3_recording
    tr = result.trace
    assert "/leader/pose" not in entities and "/leader/pose_des" not in entities
    for s in ("x", "y", "phi"):
        _, values = column(entities[f"/leader/{s}"], "Scalars:scalars")
        assert values.shape == (len(tr), 2)
        np.testing.assert_array_equal(values[:, 0], tr[f"leader_{s}"])
        np.testing.assert_array_equal(values[:, 1], tr[f"leader_{s}_des"])
    names = [n for b in entities["/leader/y"] if "SeriesLines:names" in b.schema.names
             for n in b.column("SeriesLines:names").to_pylist()]
    assert names == [["y [m]", "y desired [m]"]]


def read_blueprint(path):
    """{view id: {"origin", "name", "kind", "query", "legend"}} and {container id: (kind, contents)}
    of the default blueprint stored in an .rrd file."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    (store,) = reader.blueprints()
    views, containers = {}, {}
    fields = {"ViewBlueprint:space_origin": "origin", "ViewBlueprint:display_name": "name",
              "ViewBlueprint:class_identifier": "kind", "ViewContents:query": "query", "PlotLegend:corner": "legend",
              "PlotLegend:visible": "legend_visible"}
    for chunk in reader.stream(store=store):
        batch, path_ = chunk.to_record_batch(), chunk.entity_path.strip("/").split("/")
        if path_[0] == "view":
            view = views.setdefault(path_[1], {})
            for name, key in fields.items():
                if name in batch.schema.names:
                    view[key] = batch.column(name).to_pylist()[-1][0] if key != "query" else \
                        batch.column(name).to_pylist()[-1]
        elif path_[0] == "container" and "ContainerBlueprint:contents" in batch.schema.names:
            containers[path_[1]] = (batch.column("ContainerBlueprint:container_kind").to_pylist()[-1][0],
                                    [c.split("/")[-1] for c in batch.column("ContainerBlueprint:contents").to_pylist()[-1]])
    return views, containers


def test_the_blueprint_plots_x_y_and_phi_apart_with_legends_at_the_right(fig3_recording):
    _, path, entities = fig3_recording
    views, containers = read_blueprint(path)
    plots = {v["origin"]: (vid, v) for vid, v in views.items() if v.get("kind") == "TimeSeries"}
    # x, y and phi each on a plot of its own, showing that entity alone, and together in one container
    ids = []
    for s in ("x", "y", "phi"):
        vid, view = plots[f"/leader/{s}"]
        assert view["query"] == ["$origin/**"] and f"/leader/{s}" in entities
        ids.append(vid)
    assert len(set(ids)) == 3
    assert any(set(ids) <= set(contents) for _, contents in containers.values())
    # no plot shows the old shared pose axis, and each plot's origin holds data
    assert "/leader" not in plots
    for origin in plots:
        assert any(e == origin or e.startswith(origin + "/") for e in entities), origin
    # every legend sits in a right-hand corner (the transient of the first 0.3 s is on the left)
    right = {rrb.Corner2D.RightTop.value, rrb.Corner2D.RightBottom.value}
    for origin, (_, view) in plots.items():
        assert view.get("legend_visible") is False or view.get("legend") in right, origin
    # the joint error and its rate on plots of their own: three entries a legend, not six
    assert "/error/E" in plots and "/error/dE" in plots and "/error" not in plots
