"""Run figures and the standalone geometry / 1-D figures."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from matplotlib.colors import to_hex
from PIL import Image

from escort.viz.data import decimation_indices, load_run, rpy
from escort.viz.examples import (
    implicit_contour_figure,
    implicit_surface_figure,
    scalar_response_figure,
)
from escort.viz.figures import RUN_FIGURES, write_run_figures
from escort.viz.plotting import envelope, save_figure, spans

ALWAYS = {"overview", "position", "orientation", "errors", "det_j", "torques", "path_projections"}
AVOIDANCE = {"clearance", "repulsive_force"}


def _check_files(infos):
    for info in infos:
        assert [f.suffix for f in info.files] == [".png", ".svg"]
        with Image.open(info.png) as im:
            w, h = im.size
            assert 500 < w < 1200, (info.name, im.size)
            assert 250 < h < 1300, (info.name, im.size)
            pixels = np.asarray(im.convert("L"), dtype=float)
            assert pixels.std() > 5, f"{info.name} looks blank"
        root = ET.parse(info.svg).getroot()
        assert root.tag.endswith("svg")


def _written(run) -> list:
    from escort.viz.report import _existing_figures

    return _existing_figures(load_run(run))


def test_3d_run_figures(run3d, reports):
    infos = _written(run3d)
    names = [i.name for i in infos]
    assert set(names) == ALWAYS | AVOIDANCE | {"path_3d", "control_time"}
    # report order is the registry's
    order = [s.name for s in RUN_FIGURES]
    assert names == sorted(names, key=order.index)
    _check_files(infos)
    for info in infos:
        assert info.caption
        assert info.title


def test_planar_run_has_snapshots_and_no_3d_path(run_planar, reports):
    infos = _written(run_planar)
    names = {i.name for i in infos}
    assert "planar_snapshots" in names
    assert "path_3d" not in names
    assert AVOIDANCE <= names
    _check_files([i for i in infos if i.name == "planar_snapshots"])


def test_figures_skip_what_the_log_lacks(run_free, reports):
    infos = _written(run_free)
    names = {i.name for i in infos}
    assert not (names & AVOIDANCE)
    assert "planar_snapshots" not in names
    assert ALWAYS <= names
    _check_files(infos)


def test_figures_survive_a_minimal_log(run_free, tmp_path):
    """Only t and the follower's position: the figures needing more are skipped quietly."""
    with np.load(run_free / "log.npz") as log:
        keep = {k: log[k] for k in ("t", "follower_position", "reference_position")}
    run = tmp_path / "run"
    run.mkdir()
    np.savez(run / "log.npz", **keep)
    names = {i.name for i in write_run_figures(run)}
    assert names == {"overview", "position", "path_3d", "path_projections"}


def test_figures_are_fast_and_reproducible(run3d, reports, tmp_path):
    _, seconds = reports["3d"]
    assert seconds < 20.0, f"the report of a 3 s run took {seconds:.1f} s"
    write_run_figures(run3d, tmp_path, names=["overview", "clearance"])
    for name in ("overview.png", "overview.svg", "clearance.svg"):
        assert (tmp_path / name).read_bytes() == (run3d / "figures" / name).read_bytes()


def test_no_temporary_files_left(run3d, tmp_path):
    write_run_figures(run3d, tmp_path, names=["overview"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["overview.png", "overview.svg"]


def test_envelope_keeps_extremes():
    t = np.linspace(0, 20, 20001)
    y = np.sin(t)
    y[12345] = -7.0  # a one-sample spike
    tt, yy = envelope(t, y, 1000)
    assert len(tt) <= 1000 + 40
    assert yy.min() == -7.0
    assert yy.max() == y.max()
    assert tt[0] == t[0]
    assert tt[-1] == t[-1]
    assert np.all(np.diff(tt) >= 0)


def test_spans_and_decimation_indices():
    t = np.arange(10) * 0.1
    m = np.array([0, 1, 1, 0, 0, 1, 0, 0, 1, 1], dtype=bool)
    found = spans(t, m)
    np.testing.assert_allclose(found, [(0.1, 0.3), (0.5, 0.6), (0.8, 0.9)])
    t = np.arange(0, 60001) * 1e-3
    idx = decimation_indices(t, 30.0)
    assert idx[0] == 0
    assert idx[-1] == 60000
    assert np.allclose(np.diff(t[idx])[:-1], 0.033)
    assert len(decimation_indices(t, 30.0, max_points=500)) <= 501


def test_rpy_of_known_rotations():
    from escort.spatial import quaternion_matrices

    q = np.array([[0.0, 0.0, np.sin(0.3), np.cos(0.3)], [np.sin(0.2), 0.0, 0.0, np.cos(0.2)]])
    # thesis order (3.44): phi about z first, psi about x last
    np.testing.assert_allclose(rpy(q[:1])[0], [0.6, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rpy(q[1:])[0], [0.0, 0.0, 0.4], atol=1e-12)
    R = quaternion_matrices(q)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12
    )


# ------------------------------------------------------------------ standalone figures
def _cube(P):
    """Example 1 of section 4.1: Z1(|x| - 1/2, |y| - 1/2) = |x| + |y| + ||x| - |y|| - 1."""
    x, y = np.abs(P[..., 0]), np.abs(P[..., 1])
    return x + y + np.abs(x - y) - 1.0


def _cross(P):
    """Example 2: the strange cross (figure 4.3), R-function union and intersection."""
    x, y = P[..., 0], P[..., 1]

    def z1(a, b):
        return a + b + np.abs(a - b)

    def z2(a, b):
        return a + b - np.abs(a - b)

    z = z2(z1(np.abs(x) - 2, np.abs(y) - 0.5), z1(np.abs(x) - 0.5, np.abs(y) - 2))
    for cx, cy in ((2, 0), (-2, 0), (0, 2), (0, -2)):
        z = z2(z, (x - cx) ** 2 + (y - cy) ** 2 - 1)
    return z


def test_geometry_example_figures(tmp_path):
    figs = {
        "fig4_1": implicit_contour_figure(_cube, title="A cube in R^2 (figure 4.1)"),
        "fig4_2": implicit_surface_figure(_cube, title="Z1 (figure 4.2)"),
        "fig4_3": implicit_contour_figure(
            _cross, (-3.5, 3.5), (-3.5, 3.5), levels=4, title="A strange cross (figure 4.3)"
        ),
        "fig4_9": implicit_surface_figure(
            _cube, transform=np.square, zlabel="Z^2", title="Z^2 (figure 4.9)"
        ),
    }
    for name, fig in figs.items():
        png, svg = save_figure(fig, tmp_path, name)
        assert png.stat().st_size > 5000
        assert svg.stat().st_size > 5000


def test_geometry_figures_take_escort_shapes(tmp_path):
    geometry = pytest.importorskip("escort.geometry.shapes")
    box = geometry.Box(center=(0.0, 0.0), half_extents=(0.5, 0.5))
    fig = implicit_contour_figure(box, title="Box from escort.geometry")
    (png,) = save_figure(fig, tmp_path, "box", ("png",))
    assert png.is_file()


def test_scalar_response_figure(tmp_path):
    t = np.linspace(0, 5, 5001)
    fig = scalar_response_figure(
        t,
        {"distance (5.1)": 0.9 * (1 - np.exp(-2 * t)), "time to collision (5.4)": 1 - np.exp(-t)},
        obstacle=1.0,
        reference=1.5,
    )
    (svg,) = save_figure(fig, tmp_path, "fig6_5", ("svg",))
    text = svg.read_text()
    assert "time to collision (5.4)" in text
    assert "obstacle boundary" in text


def test_write_run_figures_accepts_a_path_and_a_run(run3d, tmp_path):
    a = write_run_figures(load_run(run3d), tmp_path / "a", names=["det_j"], formats=("png",))
    copy = tmp_path / "copy"
    shutil.copytree(run3d, copy, ignore=shutil.ignore_patterns("figures", "report.html"))
    b = write_run_figures(copy, names=["det_j"], formats=("png",))
    assert a[0].png.read_bytes() == b[0].png.read_bytes()
    assert b[0].png.parent == copy / "figures"


# ------------------------------------------------------------------ torque limits
def _limit_lines(fig) -> dict[str, list[float]]:
    """{joint panel's y label: the heights of its dashed limit lines}."""
    return {
        ax.get_ylabel(): sorted(
            float(line.get_ydata()[0]) for line in ax.get_lines() if line.get_linestyle() == "--"
        )
        for ax in fig.axes
        if ax.get_visible() and ax.get_ylabel().startswith("joint")
    }


def test_torque_limits_come_from_scene_json(run3d):
    from escort.viz.figures.robot import fig_torques

    run = load_run(run3d)
    recorded = run.scene["robots"]["follower"]["torque_limits"]
    assert len(recorded) == 6
    run.scene["robots"]["follower"]["torque_limits"] = [100.0, None, 50.0, None, None, 2.5]
    lines = _limit_lines(fig_torques(run))
    assert lines == {
        "joint 1 [N m]": [-100.0, 100.0],
        "joint 2 [N m]": [],
        "joint 3 [N m]": [-50.0, 50.0],
        "joint 4 [N m]": [],
        "joint 5 [N m]": [],
        "joint 6 [N m]": [-2.5, 2.5],
    }


def test_no_torque_limits_are_guessed_for_older_runs(run3d):
    """A scene.json without torque_limits (runs before the simulator recorded them): no
    limit is drawn, though the log says the torques saturated; the spans are still shaded."""
    from escort.viz.figures.robot import fig_torques

    run = load_run(run3d)
    del run.scene["robots"]["follower"]["torque_limits"]
    assert run.log["follower_tau_saturated"].any()
    fig = fig_torques(run)
    assert all(v == [] for v in _limit_lines(fig).values())
    assert "saturated" in fig.legends[0].get_texts()[-1].get_text()


def test_torque_limits_of_the_wrong_length_are_an_error(run3d):
    from escort.errors import EscortError
    from escort.viz.figures.robot import fig_torques

    run = load_run(run3d)
    run.scene["robots"]["follower"]["torque_limits"] = [1.0, 2.0]
    with pytest.raises(EscortError, match=r"torque_limits must list 6 values"):
        fig_torques(run)


# ------------------------------------------------------------------ legends off the data
def _dense(xy: np.ndarray) -> np.ndarray:
    """Points along a polyline (N, 2) [px] at most a pixel apart."""
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return xy
    n = np.maximum(np.ceil(np.hypot(*np.diff(xy, axis=0).T)).astype(int), 1)
    seg = np.repeat(np.arange(len(n)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 1) / np.repeat(n, n)
    return np.concatenate([xy[:1], xy[seg] + (xy[seg + 1] - xy[seg]) * frac[:, None]])


def _data_points(ax) -> np.ndarray:
    """Every line (densely), marker, scatter point and bar corner of ``ax`` in display px."""
    pts = []
    for line in ax.get_lines():
        path = line.get_transform().transform_path(line.get_path())
        if line.get_linestyle() not in ("None", ""):
            pts += [_dense(p) for p in path.to_polygons(closed_only=False)]
        if line.get_marker() not in ("None", "", None):
            pts.append(line.get_transform().transform(line.get_xydata()))
    for coll in ax.collections:
        if hasattr(coll, "get_segments"):
            pts += [_dense(coll.get_transform().transform(s)) for s in coll.get_segments()]
        elif hasattr(coll, "get_offsets") and len(coll.get_offsets()):
            pts.append(coll.get_offset_transform().transform(coll.get_offsets()))
    for container in ax.containers:
        for patch in getattr(container, "patches", []):
            b = patch.get_window_extent()
            xs, ys = np.linspace(b.x0, b.x1, 20), np.linspace(b.y0, b.y1, 20)
            pts.append(np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def _inside(points: np.ndarray, box) -> np.ndarray:
    return (
        (points[:, 0] >= box.x0)
        & (points[:, 0] <= box.x1)
        & (points[:, 1] >= box.y0)
        & (points[:, 1] <= box.y1)
    )


def _legend_problems(fig) -> list[str]:
    """What is wrong with the figure's legends, measured on matplotlib's own boxes at the
    saved resolution: an axes legend must lie inside its axes and cover none of the data of
    its axes (and of twins drawn on them); a figure legend inside the figure, off every
    axes."""
    fig.set_dpi(110)  # savefig.dpi: the figure as written
    fig.draw_without_rendering()
    problems = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box, frame = legend.get_window_extent(), ax.get_window_extent()
        if not (
            box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0 and box.y1 <= frame.y1
        ):
            problems.append(f"legend of {ax.get_ylabel()!r} leaves its axes")
        twins = [
            o for o in fig.axes if np.allclose(o.get_position().bounds, ax.get_position().bounds)
        ]
        covered = sum(int(_inside(_data_points(o), box).sum()) for o in twins)
        if covered:
            problems.append(f"legend of {ax.get_ylabel()!r} covers {covered} data points")
    for legend in fig.legends:
        box = legend.get_window_extent()
        if not (box.x0 >= 0 and box.y0 >= 0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1):
            problems.append("a figure legend leaves the figure")
        for ax in fig.axes:
            if ax.get_visible() and box.overlaps(ax.get_window_extent()):
                problems.append(f"a figure legend overlaps the axes {ax.get_ylabel()!r}")
    return problems


@pytest.mark.parametrize("which", ["run3d", "run_planar", "run_free"])
def test_no_legend_covers_the_data(request, which):
    """Every run figure's legends, on the synthetic 3-D, planar and obstacle-free runs (the
    overview's and errors' used to sit on the peaks)."""
    from matplotlib import rc_context

    from escort.viz.plotting import STYLE

    run = load_run(request.getfixturevalue(which))
    checked = 0
    for spec in RUN_FIGURES:
        with rc_context(STYLE):
            fig = spec.make(run)
            if fig is None:
                continue
            assert _legend_problems(fig) == [], spec.name
        checked += bool(fig.legends or any(ax.get_legend() for ax in fig.axes))
    assert checked >= 7


def test_the_legend_check_sees_a_covering_legend():
    """The measurement itself: a legend put on a line's peak is found covering it."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3), layout="constrained")
    ax = fig.add_subplot()
    t = np.linspace(0, 1, 200)
    ax.plot(t, np.exp(-(((t - 0.85) / 0.05) ** 2)), label="a peak under the legend")
    ax.legend(loc="upper right")
    assert any("covers" in p for p in _legend_problems(fig))
    from escort.viz.plotting import finished

    assert _legend_problems(finished(fig)) == []  # and placing it fixes it


# ------------------------------------------------------------------ colours
def test_every_clearance_series_has_its_own_colour_shared_with_the_3d_view(run3d):
    """No obstacle takes the leader's, the follower's or contact's colour (the first obstacle
    was the leader's blue, the second the zero line's red), no two series share colour and
    style, and each obstacle's colour is the one the 3-D view draws it in."""
    from escort.viz.figures.avoidance import fig_clearance
    from escort.viz.palette import COLORS
    from escort.viz.replay import replay_payload

    run = load_run(run3d)
    fig = fig_clearance(run)
    lines = {
        line.get_label(): (to_hex(line.get_color()), line.get_linestyle())
        for line in fig.axes[0].get_lines()
        if not line.get_label().startswith("_")
    }
    meta, _ = replay_payload(run)
    obstacles = {o["name"]: o["color"] for o in meta["obstacles"]}
    assert len(set(lines.values())) == len(lines)
    reserved = {to_hex(COLORS[k]) for k in ("leader", "follower", "collision")}
    for name, (color, _) in lines.items():
        if name in obstacles:
            assert color == to_hex(obstacles[name]), name
            assert color not in reserved, name
    assert lines["leader (all capsules)"][0] == to_hex(COLORS["leader"])
    zero = [ln for ln in fig.axes[0].get_lines() if list(ln.get_ydata()) == [0.0, 0.0]]
    assert to_hex(zero[0].get_color()) == to_hex(COLORS["collision"])
    assert meta["colors"]["leader"] == COLORS["leader"]


def test_torques_say_limits_only_when_there_are_some(run3d):
    from escort.viz.figures.registry import RUN_FIGURES as SPECS
    from escort.viz.figures.robot import fig_torques

    spec = next(s for s in SPECS if s.name == "torques")
    run = load_run(run3d)
    fig = fig_torques(run)
    assert "limits" in fig.get_suptitle()
    assert "limits" in spec.caption_for(run)
    run.scene["robots"]["follower"]["torque_limits"] = [None] * 6  # 7.x scenarios: none
    run._cache.clear()
    fig = fig_torques(run)
    words = [fig.get_suptitle(), spec.caption_for(run)]
    words += [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert not any("limit" in w for w in words), words


def test_the_estimated_minimum_skips_pairs_beyond_the_sensing_range(run3d):
    """estimated_distance is NaN for pairs beyond the sensing range; in a real run some pair
    always is, and a NaN-blind minimum drew no estimated curve at all."""
    from escort.viz.figures.avoidance import fig_clearance

    run = load_run(run3d)
    d = np.array(run.log["estimated_distance"], dtype=float)
    d[:, 0, 0] = np.nan
    run.log = {**run.log, "estimated_distance": d}
    line = next(
        ln for ln in fig_clearance(run).axes[0].get_lines() if "estimated" in ln.get_label()
    )
    np.testing.assert_allclose(
        np.nanmin(line.get_ydata()), np.nanmin(d), err_msg="the estimate's minimum is drawn"
    )
    assert np.isfinite(line.get_ydata()).all()


def test_a_camera_run_has_its_line_of_sight_figure_and_replay_data(tmp_path):
    """A real 2.3 s ball-crossing run without the term (the ball cuts the line at 1.98 s):
    the line-of-sight figure is drawn (not for runs without a camera: test_3d_run_figures),
    its caption gives the run's clear-view fraction, and the replay packs the camera's pose,
    its target and the clear flags frame by frame, as the log has them."""
    from escort.sim.runner import run
    from escort.sim.scenario import load_scenario
    from escort.viz.replay import replay_payload

    run(load_scenario("ball-crossing-off"), out_dir=tmp_path / "run", duration=2.3)
    data = load_run(tmp_path / "run")
    infos = write_run_figures(data, tmp_path / "figures", names=["line_of_sight"])
    assert [i.name for i in infos] == ["line_of_sight"]
    _check_files(infos)
    fraction = data.summary["clear_view_fraction"]
    assert fraction < 1.0
    assert f"{100 * fraction:.2f} %" in infos[0].caption
    meta, _ = replay_payload(data)
    camera = meta["camera"]
    assert camera["targets"] == 1
    assert camera["horizontal_fov_deg"] == 60.0
    assert not camera["clear_view"]
    F = meta["frames"]
    assert meta["arrays"]["camera_pose"]["shape"] == [F, 7]
    assert meta["arrays"]["target_position"]["shape"] == [F, 1, 3]
    assert meta["arrays"]["sight_clear"]["shape"] == [F, 1]
