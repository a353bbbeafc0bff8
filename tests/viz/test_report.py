"""The report page: self-contained, offline, decodable replay data, atomic writes."""

from __future__ import annotations

import base64
import json
import re
import shutil
import zlib
from html.parser import HTMLParser

import numpy as np
import pytest

from escort.errors import EscortError
from escort.geometry import shape_from_table
from escort.viz.data import decimation_indices, load_run
from escort.viz.replay import DISPLAY_RATE_HZ, replay_payload
from escort.viz.report import report_url, write_report
from escort.viz.shapes import PLANAR_THICKNESS, render_items, scene_shapes


class _Page(HTMLParser):
    """Collects what a browser would fetch: script src, link href, img src, and the scripts."""

    def __init__(self) -> None:
        super().__init__()
        self.fetches: list[str] = []
        self.images: list[str] = []
        self.scripts: dict[str, str] = {}
        self._script: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script":
            if "src" in a:
                self.fetches.append(a["src"])
            self._script = a.get("id", f"script{len(self.scripts)}")
            self.scripts[self._script] = ""
        if tag == "link" and a.get("rel") in ("stylesheet", "preload", "icon"):
            self.fetches.append(a.get("href", ""))
        if tag in ("img", "iframe", "video", "audio", "source", "embed"):
            self.images.append(a.get("src", ""))

    def handle_endtag(self, tag):
        if tag == "script":
            self._script = None

    def handle_data(self, data):
        if self._script is not None:
            self.scripts[self._script] += data


def _parse(path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def _decode(meta, blob_b64: str) -> dict[str, np.ndarray]:
    raw = np.frombuffer(zlib.decompress(base64.b64decode(blob_b64)), dtype=np.uint8)
    buf = raw.reshape(4, -1).T.copy().tobytes()
    out = {}
    for name, a in meta["arrays"].items():
        dtype = "<u4" if a["dtype"] == "u32" else "<f4"
        arr = np.frombuffer(buf, dtype=dtype, count=a["length"], offset=a["offset"])
        out[name] = arr.reshape(a["shape"])
    return out


@pytest.mark.parametrize("name", ["3d", "planar", "free"])
def test_report_is_self_contained(reports, name):
    path, _ = reports[name]
    assert path.name == "report.html"
    page = _parse(path)
    assert page.fetches == [], "the report must not load anything"
    assert page.images
    assert all(src.startswith("data:image/png;base64,") for src in page.images)
    text = path.read_text(encoding="utf-8")
    # no network addresses outside the inlined three.js bundle's own string constants
    outside = text.replace(page.scripts.get("script2", ""), "")
    assert not re.search(r"(src|href)=\"(https?:)?//", outside)
    assert "escort-meta" in page.scripts
    assert "THREE" in page.scripts["script2"]
    assert "escortReplay" in page.scripts["script3"]


def test_report_has_header_summary_figures_and_links(reports, run3d):
    path, _ = reports["3d"]
    text = path.read_text(encoding="utf-8")
    scene = json.loads((run3d / "scene.json").read_text())
    assert scene["scenario"] in text
    assert scene["description"] in text
    for key in ("rms_position_error_m", "min_clearance_m", "control_step_us"):
        assert f'data-key="{key}"' in text
    for link in ("log.npz", "scene.json", "summary.json", "scenario.toml"):
        assert f'href="{link}"' in text
    for fig in ("overview", "clearance", "path_3d", "path_projections"):
        assert f'data-figure="{fig}"' in text
        assert f'href="figures/{fig}.svg"' in text
    assert 'id="time-slider"' in text
    assert 'id="play"' in text
    assert 'id="speed"' in text


def test_report_size_is_small(reports):
    for name, (path, _) in reports.items():
        size = path.stat().st_size
        assert size < 2.5e6, f"{name}: {size / 1e6:.2f} MB"


def test_replay_data_round_trips(reports, run3d):
    path, _ = reports["3d"]
    page = _parse(path)
    meta = json.loads(page.scripts["escort-meta"])
    arrays = _decode(meta, page.scripts["escort-frames"])
    run = load_run(run3d)
    idx = decimation_indices(run.t, DISPLAY_RATE_HZ)
    assert meta["frames"] == len(idx)
    np.testing.assert_allclose(arrays["t"], run.t[idx], rtol=1e-6)
    np.testing.assert_allclose(
        arrays["follower_capsules"], run.log["follower_capsules"][idx], atol=1e-5
    )
    pose = arrays["reference_pose"]
    np.testing.assert_allclose(pose[:, :3], run.log["reference_position"][idx], atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, atol=1e-5)
    # the moving ball is per frame, the walls are not
    names = [o["name"] for o in meta["obstacles"]]
    assert meta["obstacles"][names.index("ball")]["moving"]
    assert not meta["obstacles"][names.index("floor")]["moving"]
    assert "obstacle4_pose" in arrays
    assert "obstacle0_pose" not in arrays
    # closest-point lines: at most MAX_LINES, distances are the log's clearances
    assert 0 < len(meta["lines"]) <= 24
    assert arrays["line_distance"].shape == (len(idx), len(meta["lines"]))
    assert arrays["line_distance"].min() == pytest.approx(
        float(run.log["clearance"][idx].min()), abs=1e-6
    )


def test_replay_is_decimated_to_the_display_rate(run3d):
    meta, blob = replay_payload(load_run(run3d), rate_hz=10.0)
    assert meta["frames"] == 31
    assert meta["rate_hz"] == pytest.approx(10.0)
    assert len(blob) < 60_000


def test_write_report_without_figures_reuses_them(run3d, reports, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run3d, copy)
    before = {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()}
    out = write_report(copy, figures=False)
    after = {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()}
    assert before == after
    assert 'data-figure="overview"' in out.read_text()
    # no figures folder: the page says so instead of failing
    shutil.rmtree(copy / "figures")
    text = write_report(copy, figures=False).read_text()
    assert "No figures" in text
    assert sorted(p.name for p in copy.iterdir() if p.name.startswith(".")) == []


def test_write_report_rejects_a_non_run_directory(tmp_path):
    with pytest.raises(EscortError, match=r"no log\.npz"):
        write_report(tmp_path)
    with pytest.raises(EscortError, match="not a run directory"):
        write_report(tmp_path / "missing")


def test_report_url_is_a_file_url(reports):
    path, _ = reports["free"]
    url = report_url(path)
    assert url.startswith("file:///")
    assert url.endswith("/report.html")


# --------------------------------------------------------------------------- shapes
SPECS = [
    {"kind": "sphere", "center": [0.1, 0.2, 0.3], "radius": 0.4},
    {"kind": "box", "half_extents": [0.3, 0.2, 0.1], "rotation": 0.5},
    {"kind": "halfspace", "normal": [0, 0, 2], "offset": 1.0},
    {"kind": "ellipsoid", "radii": [0.3, 0.2, 0.1]},
    {"kind": "cylinder", "radius": 0.2, "half_length": 0.4},
    {"kind": "capsule", "p0": [0, 0, 0], "p1": [0, 0, 0.5], "radius": 0.1},
    {"kind": "superellipsoid", "radii": [0.4, 0.3, 0.2], "exponent": 4.0},
    {"kind": "superellipse", "radii": [0.6, 0.15], "exponent": 4.0},
    {
        "kind": "intersection",
        "shapes": [
            {"kind": "sphere", "radius": 0.5},
            {"kind": "box", "half_extents": [0.4, 0.4, 0.4]},
        ],
    },
    {
        "kind": "union",
        "shapes": [
            {"kind": "box", "half_extents": [0.06, 0.06, 0.25]},
            {"kind": "sphere", "center": [0.0, 0.0, 0.3], "radius": 0.12},
        ],
    },
]


@pytest.mark.parametrize("spec", SPECS, ids=[s["kind"] for s in SPECS])
def test_every_shape_kind_is_drawn(spec):
    shape = shape_from_table(spec)
    items = render_items(shape)
    assert items
    types = {i["type"] for i in items}
    native = {
        "sphere": "sphere",
        "box": "box",
        "halfspace": "plane",
        "ellipsoid": "ellipsoid",
        "cylinder": "cylinder",
        "capsule": "capsule",
    }
    if spec["kind"] in native:
        assert types == {native[spec["kind"]]}
    elif spec["kind"] == "union":
        assert types == {"box", "sphere"}
    else:  # marching cubes: the vertices lie on the zero set
        assert types == {"mesh"}
        mesh = items[0]
        assert mesh["faces"].max() < len(mesh["vertices"])
        v = mesh["vertices"].astype(float)
        values = shape.value(v)
        if spec["kind"] == "superellipse":  # a prism: drawn as a slab closed by two caps
            values = np.maximum(values, (np.abs(v[:, 2]) - PLANAR_THICKNESS / 2) * 4.0)
        assert np.abs(values).max() < 0.08


def _parameters(item):
    return {k: v for k, v in item.items() if k not in ("center", "quat", "type")}


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        (
            {"kind": "sphere", "center": [0.1, 0.2, 0.3], "radius": 0.4},
            {"type": "sphere", "center": [0.1, 0.2, 0.3], "radius": 0.4},
        ),
        (  # a disc: a short cylinder along z
            {"kind": "sphere", "center": [0.1, 0.2], "radius": 0.4},
            {"type": "cylinder", "center": [0.1, 0.2, 0.0], "radius": 0.4, "axis": "z"},
        ),
        (
            {"kind": "box", "center": [0, 1, 2], "half_extents": [0.3, 0.2, 0.1]},
            {"type": "box", "center": [0, 1, 2], "size": [0.6, 0.4, 0.2]},
        ),
        (  # a rectangle: a slab PLANAR_THICKNESS thick
            {"kind": "box", "center": [0.5, 0], "half_extents": [0.3, 0.2]},
            {"type": "box", "center": [0.5, 0, 0], "size": [0.6, 0.4, PLANAR_THICKNESS]},
        ),
        (  # the normal is scaled to unit length, and the offset with it
            {"kind": "halfspace", "normal": [0, 0, 2], "offset": 1.0},
            {"type": "plane", "normal": [0, 0, 1], "offset": 0.5},
        ),
        (
            {"kind": "halfspace", "normal": [0, -1], "offset": -1.1},
            {"type": "plane", "normal": [0, -1, 0], "offset": -1.1},
        ),
        (
            {"kind": "ellipsoid", "center": [0, 0, 1], "radii": [0.3, 0.2, 0.1]},
            {"type": "ellipsoid", "center": [0, 0, 1], "radii": [0.3, 0.2, 0.1]},
        ),
        (
            {"kind": "cylinder", "center": [1, 0, 0], "radius": 0.2, "half_length": 0.4},
            {"type": "cylinder", "center": [1, 0, 0], "radius": 0.2, "length": 0.8, "axis": "z"},
        ),
        (
            {"kind": "capsule", "p0": [0, 0], "p1": [0.5, 0], "radius": 0.1},
            {"type": "capsule", "p0": [0, 0, 0], "p1": [0.5, 0, 0], "radius": 0.1},
        ),
    ],
    ids=lambda x: x.get("kind", "") if isinstance(x, dict) else "",
)
def test_native_items_carry_the_shapes_parameters(spec, expected):
    (item,) = render_items(shape_from_table(spec))
    assert item["type"] == expected["type"]
    np.testing.assert_allclose(item["center"], expected.get("center", [0, 0, 0]), atol=1e-15)
    got, want = _parameters(item), _parameters(expected)
    if expected["type"] == "cylinder" and "length" not in want:
        want["length"] = PLANAR_THICKNESS
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, str):
            assert got[key] == value
        else:
            np.testing.assert_allclose(got[key], value, atol=1e-15, err_msg=key)


def test_degree_parameters_are_read():
    spec = {"kind": "box", "half_extents": [0.3, 0.2, 0.1], "rotation_deg": 90.0}
    shape = shape_from_table(spec)
    (item,) = render_items(shape)
    np.testing.assert_allclose(item["quat"], [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    # rotated by 90 degrees about z: the long side lies along y
    assert shape.value(np.array([0.0, 0.25, 0.0])) < 0
    assert shape.value(np.array([0.25, 0.0, 0.0])) > 0


def test_an_unreadable_obstacle_is_left_out_not_fatal(run3d, tmp_path):
    """A scene.json shape escort.geometry cannot build (another tool's, a newer version's):
    the page still renders, without that obstacle, and says why in its data."""
    run = tmp_path / "run"
    shutil.copytree(run3d, run, ignore=shutil.ignore_patterns("figures", "report.html"))
    scene = json.loads((run / "scene.json").read_text())
    names = [o["name"] for o in scene["obstacles"]]
    crate = names.index("crate")
    scene["obstacles"][crate]["shape"] = {"kind": "torus", "radii": [0.3, 0.1]}
    (run / "scene.json").write_text(json.dumps(scene))
    loaded = load_run(run)
    built = scene_shapes(loaded)
    assert built[crate].shape is None
    assert built[crate].error.startswith(f"obstacles[{crate}].shape.kind: unknown shape 'torus'")
    assert all(b.shape is not None for j, b in enumerate(built) if j != crate)
    meta, _ = replay_payload(loaded)
    entry = meta["obstacles"][crate]
    assert entry["items"] == []
    assert "torus" in entry["error"]
    assert all(o["items"] for j, o in enumerate(meta["obstacles"]) if j != crate)
    assert 'data-figure="path_projections"' in write_report(run).read_text()


@pytest.mark.parametrize("fixture", ["run3d", "run_planar"])
def test_tool_only_witness_points(request, tmp_path, fixture):
    """End-effector-only avoidance logs witness points of one body (the tool), while the
    exact clearance still covers every capsule: the report draws the tool's lines."""
    src = request.getfixturevalue(fixture)
    run = tmp_path / "run"
    shutil.copytree(src, run, ignore=shutil.ignore_patterns("figures", "report.html"))
    with np.load(run / "log.npz") as log:
        arrays = {k: log[k] for k in log.files}
    for key in ("closest_robot_point", "closest_obstacle_point", "estimated_distance"):
        arrays[key] = arrays[key][:, -1:]
    # as the simulator logs it: NaN while a pair is beyond the sensing range (a NaN-blind
    # minimum over the run used to drop every such pair, and so every rod of real runs)
    arrays["estimated_distance"] = arrays["estimated_distance"].copy()
    arrays["estimated_distance"][:5] = np.nan
    np.savez(run / "log.npz", **arrays)
    loaded = load_run(run)
    w = loaded.witness()
    assert w.bodies == ["tool"]
    assert w.distance.shape == arrays["estimated_distance"].shape
    meta, _ = replay_payload(loaded)
    assert meta["lines"]
    assert {line["capsule"] for line in meta["lines"]} == {"tool"}
    if fixture == "run_planar":
        from escort.viz.figures import write_run_figures

        (info,) = write_run_figures(loaded, names=["planar_snapshots"], formats=("png",))
        assert info.png.is_file()


def test_viz_imports_neither_the_simulator_nor_the_robots(run3d, tmp_path):
    """escort.viz reads run directories; it needs escort.geometry for the shapes, never the
    simulator or the robot models (docs/report.md)."""
    import subprocess
    import sys

    run = tmp_path / "run"
    shutil.copytree(run3d, run, ignore=shutil.ignore_patterns("figures", "report.html"))
    code = (
        "import sys\n"
        "from escort.viz.report import write_report\n"
        "import escort.viz.examples\n"
        "write_report(sys.argv[1])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
        "(['escort', 'sim'], ['escort', 'robots'], ['escort', 'control'])))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(run)], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"
    assert (run / "report.html").is_file()


def test_vendored_three_js_is_the_recorded_build():
    """The bundle is upstream's, as built (escort/viz/assets/README.md records its size and
    sha256): never edited by hand."""
    import hashlib
    from importlib import resources

    assets = resources.files("escort.viz").joinpath("assets")
    readme = assets.joinpath("README.md").read_text(encoding="utf-8")
    size, digest = re.search(
        r"bundle of this commit: ([\d,]+) bytes, sha256\s+`([0-9a-f]{64})`", readme
    ).groups()
    data = assets.joinpath("three-escort.min.js").read_bytes()
    assert len(data) == int(size.replace(",", ""))
    assert hashlib.sha256(data).hexdigest() == digest
