"""A 12-scene campaign end to end: serially, on an embedded LocalCluster and on a real
``dask scheduler`` with two ``dask worker`` processes, with identical results."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rich.console import Console

from escort.campaign.execute import run_campaign
from escort.campaign.results import comparable
from escort.campaign.spec import resolve_campaign
from escort.campaign.store import CampaignStore
from escort.cli import main
from escort.errors import RunDirError
from escort.provenance import source_digest

CAMPAIGN = """
[campaign]
family = "feasible"
n = 12
seed = 3
duration = 0.3
keep_worst = 1
keep_per_class = 0

[envelope]
obstacles = [0, 2]
"""


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("campaign") / "small.toml"
    path.write_text(CAMPAIGN)
    return path


@pytest.fixture(scope="module")
def serial(campaign_file, tmp_path_factory):
    """The reference: the campaign run in this process, one scene after another."""
    out = tmp_path_factory.mktemp("serial") / "campaign"
    run_campaign(resolve_campaign(str(campaign_file)), out, serial=True, quiet=True)
    return out


def _unkept(campaign_file: Path):
    """The test campaign without kept run directories (the cluster runs test execution)."""
    return dataclasses.replace(resolve_campaign(str(campaign_file)), keep_worst=0, keep_per_class=0)


def _records(directory: Path) -> dict:
    return {r["stem"]: comparable(r) for r in CampaignStore(directory).records()}


def _with_scenes_of(reference: Path, out: Path) -> Path:
    """A campaign directory holding the reference's scenes (and campaign.json), no results:
    the runs below test execution, not generation again."""
    out.mkdir(parents=True)
    shutil.copy(reference / "campaign.json", out / "campaign.json")
    shutil.copytree(reference / "scenes", out / "scenes")
    return out


def test_a_serial_campaign_writes_scenes_results_tables_and_page(serial):
    store = CampaignStore(serial)
    records = store.records()
    assert len(records) == 12
    assert len(list(store.scenes.glob("*.toml"))) == 12
    statuses = {r["status"] for r in records}
    assert statuses <= {"ok", "collision", "diverged", "lost control", "timeout", "crashed"}
    lines = (serial / "results.csv").read_text().splitlines()
    assert len(lines) == 13
    assert lines[0].startswith("stem,status,categories,follower,leader,field")
    rows = [json.loads(x) for x in (serial / "results.jsonl").read_text().splitlines()]
    assert {r["stem"] for r in rows} == {r["stem"] for r in records}
    assert all("rms_position_error_m" in r and "base_distance_m" in r for r in rows)
    page = (serial / "report.html").read_text()
    assert "collisions" in page
    cameras = [r for r in records if r["params"]["camera"]]
    assert cameras, "look-at and offset scenes carry a camera"
    assert all(r["params"]["objective"] in ("look_at", "offset") for r in cameras)
    for r in records:  # the camera's line of sight is measured exactly when there is one
        has_view = "clear_view_fraction" in r.get("summary", {})
        assert has_view == (r["params"]["camera"] and "summary" in r)
    assert all("clear_view_fraction" in row for row in rows if row["camera"])
    assert f"<td>{sum(1 for r in cameras if 'summary' in r)}</td>" in page.split("Clear view")[1]
    assert "data:image/png;base64," in page
    assert "http" not in page.replace("http-equiv", "")  # self-contained: nothing fetched
    kept = [r for r in records if r.get("run_dir")]
    assert kept, "the worst scene's run directory is kept"
    for r in kept:
        assert (store.runs / r["stem"] / "report.html").is_file()
        assert f'href="runs/{r["stem"]}/report.html"' in page


def test_a_rerun_skips_finished_scenes(serial, campaign_file):
    done = run_campaign(resolve_campaign(str(campaign_file)), serial, serial=True, quiet=True)
    assert (done.generated, done.ran) == (0, 0)


def test_an_interrupted_campaign_resumes_with_the_scenes_it_lacks(serial, campaign_file, tmp_path):
    """A campaign stopped after some scenes (here: three records taken away, as Ctrl-C
    would leave them unwritten) runs only those on the next run, under a progress bar that
    counts done, failed and collisions, and ends with the serial campaign's records."""
    out = tmp_path / "resumed"
    shutil.copytree(serial, out)
    lost = sorted(CampaignStore(out).results.glob("*.json"))[:3]
    for path in lost:
        path.unlink()
    terminal = Console(file=io.StringIO(), force_terminal=True, width=160)
    done = run_campaign(resolve_campaign(str(campaign_file)), out, serial=True, console=terminal)
    assert (done.generated, done.ran) == (0, 3)
    assert _records(out) == _records(serial)
    shown = terminal.file.getvalue()
    assert "running" in shown
    assert "3/3" in shown
    assert "failed" in shown
    assert "collisions" in shown


def test_another_campaign_in_the_same_directory_is_refused(serial, campaign_file):
    with pytest.raises(RunDirError, match="another campaign"):
        run_campaign(resolve_campaign(str(campaign_file), seed=4), serial, serial=True, quiet=True)


def test_a_local_cluster_gives_the_serial_results(serial, campaign_file, tmp_path):
    out = _with_scenes_of(serial, tmp_path / "local")
    run_campaign(_unkept(campaign_file), out, workers=2, quiet=True)
    assert _records(out) == _records(serial)


def _start(args: list[str], log: Path) -> subprocess.Popen:
    env = os.environ | {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen(
        args, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env, start_new_session=True
    )


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=15)


@pytest.fixture
def dask_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; the address."""
    dask = str(Path(sys.executable).parent / "dask")
    info = tmp_path / "scheduler.json"
    scheduler = _start(
        [
            dask,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(info),
        ],
        tmp_path / "scheduler.log",
    )
    processes = [scheduler]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline and scheduler.poll() is None:
            time.sleep(0.2)
        assert info.is_file(), (tmp_path / "scheduler.log").read_text()
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            processes.append(
                _start(
                    [
                        dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    tmp_path / f"worker{i}.log",
                )
            )
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for process in reversed(processes):
            _stop(process)


def test_a_dask_scheduler_and_two_workers_give_the_serial_results(
    serial, campaign_file, tmp_path, dask_cluster
):
    out = _with_scenes_of(serial, tmp_path / "remote")
    run_campaign(_unkept(campaign_file), out, scheduler=dask_cluster, quiet=True)
    records = CampaignStore(out).records()
    assert _records(out) == _records(serial)
    assert {r["host"] for r in records}  # recorded by the workers


def test_the_command_line_rewrites_the_page(serial, capsys):
    (serial / "report.html").unlink()
    assert main(["campaign", "report", str(serial)]) == 0
    assert (serial / "report.html").is_file()
    assert "report: file://" in capsys.readouterr().out


def test_the_command_line_says_what_is_wrong(tmp_path, capsys):
    assert main(["campaign", "run", "nowhere", "--out", str(tmp_path / "x")]) == 2
    assert "neither a family" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign]\nn = 10\n\n[envelope]\nmax_speed = 2.0\n")
    assert main(["campaign", "run", str(bad), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml, line 5: envelope.max_speed" in err
    for flags, said in (
        (["--workers", "0"], "--workers"),
        (["--seed", "-1"], "--seed"),
        (["--duration", "0.05"], "--duration"),
        (["--timeout", "0"], "--timeout"),
        (["--serial", "--workers", "2"], "--serial"),
    ):
        assert main(["campaign", "run", "feasible", "--out", str(tmp_path / "z"), *flags]) == 2
        assert said in capsys.readouterr().err
    assert not (tmp_path / "z").exists()  # refused before anything is written
    short = tmp_path / "short.toml"
    short.write_text("[campaign]\nduration = 0.01\n")
    assert main(["campaign", "generate", str(short), "--out", str(tmp_path / "g")]) == 2
    assert "short.toml, line 2: campaign.duration" in capsys.readouterr().err


def test_a_damaged_campaign_directory_is_named_with_its_file(serial, tmp_path, capsys):
    out = tmp_path / "damaged"
    shutil.copytree(serial, out)
    record = sorted(CampaignStore(out).results.glob("*.json"))[0]
    record.write_text('{"stem": "scene-0000"')  # cut short (not by escort: it writes atomically)
    assert main(["campaign", "report", str(out)]) == 2
    assert f"{record}: the scene's record is not valid JSON" in capsys.readouterr().err
    record.write_text('{"stem": "scene-0000"}')
    assert main(["campaign", "report", str(out)]) == 2
    assert f"{record}: the scene's record has no 'status'" in capsys.readouterr().err


def test_records_name_their_code_and_a_resume_with_other_code_says_so(
    serial, campaign_file, tmp_path
):
    """Each record carries the digest of the escort that ran it; a directory whose records
    come from other code (a resume after an edit) gets a warning, and its page counts the
    scenes of each version."""
    here = source_digest()
    assert {r["code"] for r in CampaignStore(serial).records()} == {here}
    assert json.loads((serial / "campaign.json").read_text())["code"] == here
    out = tmp_path / "mixed"
    shutil.copytree(serial, out)
    record = sorted(CampaignStore(out).results.glob("*.json"))[0]
    record.write_text(json.dumps(json.loads(record.read_text()) | {"code": "0123456789ab"}))
    terminal = Console(file=io.StringIO(), width=400)
    done = run_campaign(resolve_campaign(str(campaign_file)), out, serial=True, console=terminal)
    assert done.ran == 0  # kept, not rerun
    said = terminal.file.getvalue()
    assert f"1 finished scene(s) were run by other code than this escort ({here})" in said
    page = (out / "report.html").read_text()
    assert f"MIXED: {here} (11 scenes), 0123456789ab (1 scene)" in page
    assert f">{here}</td>" in (serial / "report.html").read_text()


def test_the_page_splits_collisions_by_whether_the_tool_can_outrun_the_obstacle():
    from escort.campaign.page import _outrun_table

    def record(follower, speed, escape, hit):
        params = {"follower": follower, "max_obstacle_speed_mps": speed}
        if escape is not None:
            params["escape_speed_mps"] = escape
        return {"params": params, "status": "ok", "categories": ["collision: x"] if hit else []}

    records = [
        record("panda", 1.4, 0.9, True),
        record("panda", 1.4, 0.9, False),
        record("panda", 0.5, 0.9, False),
        record("kr16", 1.0, 2.0, False),
        record("kr16", 1.0, None, True),
    ]
    html = _outrun_table(records)
    panda = html[html.index("panda") :]
    assert panda.index("0 (0.0 %") < panda.index("1 (50.0 %")  # slower: 0 of 1; faster: 1 of 2
    assert "1 scenes without the figure left out" in html
    assert "Not recorded" in _outrun_table([record("kr16", 1.0, None, False)])
