"""Failure categories of a run, from synthetic logs whose answer is known."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from escort.campaign.outcome import LIMIT_SLACK, TRACKING_LOST, outcome
from escort.campaign.results import failure_classes, kept_failures, worst

T = 100
DT = 0.001


def _run(**changes):
    """A quiet 0.1 s run of a two-capsule follower: capsules far apart, nothing near."""
    t = np.arange(T) * DT
    caps = np.zeros((T, 2, 2, 3))
    caps[:, 0] = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]]
    caps[:, 1] = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.5]]
    log = {
        "t": t,
        "follower_q": np.zeros((T, 2)),
        "follower_dq": np.zeros((T, 2)),
        "follower_capsules": caps,
        "clearance": np.full((T, 2, 2), 0.5),
        "projected_position_error": np.zeros((T, 3)),
        "repulsive_force": np.zeros((T, 6)),
        "cond_j": np.full(T, 10.0),
    }
    scene = {
        "robots": {
            "follower": {
                "capsule_names": ["arm", "tool"],
                "capsule_radii": [0.1, 0.1],
                "joint_lower": [-1.0, -1.0],
                "joint_upper": [1.0, 1.0],
            },
            "leader": {"capsule_names": ["base"]},
        },
        "obstacles": [{"name": "sphere 0"}],
    }
    summary = {"dt_s": DT, "steps": T, "saturated_steps": 0}
    run = SimpleNamespace(log=log, scene=scene, summary=summary, interrupted=False, stop_reason="")
    for key, value in changes.items():
        setattr(run, key, value)
    return run


def _outcome(run):
    return outcome(run, self_pairs=[(0, 1)], rated_speed=np.array([2.0, 2.0]), repulsion_cap=1000.0)


def test_a_quiet_run_is_ok():
    out = _outcome(_run())
    assert out["status"] == "ok"
    assert out["categories"] == []
    assert out["metrics"]["contact_pairs"] == 0


def test_collisions_are_named_by_body_pair_with_time_and_depth():
    run = _run()
    run.log["clearance"][40:60, 1, 0] = -0.01  # tool into the obstacle
    run.log["clearance"][70, 0, 1] = -0.002  # arm into the leader's base
    out = _outcome(run)
    assert out["status"] == "collision"
    assert out["categories"] == ["collision: arm / leader base", "collision: tool / sphere 0"]
    assert out["metrics"]["first_contact_s"] == 40 * DT
    assert out["metrics"]["contact_steps"] == 21
    assert out["metrics"]["deepest_penetration_m"] == -0.01
    assert failure_classes(out | {"stem": "x"}) == {
        "collision: arm / the leader",
        "collision: tool / sphere",
    }


def test_self_collisions_are_measured_from_the_logged_capsules():
    run = _run()
    run.log["follower_capsules"][50:, 1] = [[0.15, 0.0, 0.0], [0.15, 0.0, 0.5]]  # 0.05 m overlap
    out = _outcome(run)
    assert out["categories"] == ["collision: arm / tool (self)"]
    assert abs(out["metrics"]["deepest_penetration_m"] + 0.05) < 1e-9


def test_a_stopped_run_names_its_divergence_cause():
    run = _run(interrupted=True, stop_reason="the follower's state became diverging")
    run.log["cond_j"][-5:] = 5e3
    assert _outcome(run)["categories"] == ["divergence: singularity"]
    run = _run(interrupted=True, stop_reason="diverging")
    run.log["repulsive_force"][-1] = [995.0, 0, 0, 0, 0, 0]
    assert _outcome(run)["categories"] == ["divergence: repulsion at its cap"]
    assert _outcome(_run(interrupted=True, stop_reason="x"))["status"] == "diverged"


def test_an_unflagged_loss_of_control_is_a_failure():
    run = _run()
    run.log["follower_q"][80:, 0] = 1.0 + 20 * LIMIT_SLACK
    out = _outcome(run)
    assert out["status"] == "lost control"
    assert "joint limits exceeded" in out["categories"]
    run = _run()
    run.log["follower_dq"][10, 1] = 4.5  # 2.25 x its rating of 2 rad/s
    assert _outcome(run)["status"] == "lost control"


def test_recovery_time_is_the_longest_stretch_of_lost_tracking():
    run = _run()
    run.log["projected_position_error"][10:30, 0] = 2 * TRACKING_LOST
    run.log["projected_position_error"][50:55, 0] = 2 * TRACKING_LOST
    assert abs(_outcome(run)["metrics"]["recovery_time_s"] - 20 * DT) < 1e-12


def test_worst_and_kept_failures():
    def rec(stem, status, clearance, error, categories=()):
        return {
            "stem": stem,
            "status": status,
            "categories": list(categories),
            "summary": {"min_clearance_m": clearance, "rms_projected_position_error_m": error},
        }

    records = [rec(f"s{i}", "ok", 0.1 * i, 0.01 * (10 - i)) for i in range(1, 6)]
    assert [r["stem"] for r in worst(records, 1)] == ["s1"]
    assert [r["stem"] for r in worst(records, 2)] == ["s1", "s2"]
    failures = [
        rec(f"f{i}", "collision", -0.1, 0, ["collision: tool / sphere 3"]) for i in range(5)
    ]
    failures.append(rec("g", "diverged", 0.2, 0, ["divergence: singularity"]))
    kept = kept_failures(failures, 2)
    assert [r["stem"] for r in kept] == ["f0", "f1", "g"]


def test_kept_runs_put_failures_first_and_stop_at_the_cap():
    from escort.campaign.envelope import FAMILIES
    from escort.campaign.execute import kept_runs
    from escort.campaign.spec import Campaign

    def rec(stem, status, clearance, categories=()):
        summary = {"min_clearance_m": clearance, "rms_projected_position_error_m": 0.01}
        return {"stem": stem, "status": status, "categories": list(categories), "summary": summary}

    records = [rec(f"ok{i}", "ok", 0.1 * i) for i in range(1, 6)]
    hits = [[f"collision: tool / sphere {i}"] for i in range(3)]
    records += [rec(f"f{i}", "collision", -0.1, hits[i]) for i in range(3)]
    records.append(rec("lost", "lost control", 0.3, ["lost control"]))
    records.append(rec("slow", "timeout", 0.3, ["timeout"]))  # nothing to keep: no run

    def campaign(**kept):
        return Campaign("feasible", FAMILIES["feasible"], 10, 0, 1.0, **kept)

    everything = kept_runs(records, campaign(keep_worst=2, keep_per_class=1, max_kept_runs=50))
    assert everything == ["f0", "lost", "ok1", "ok2"]  # one collision per class "sphere"
    assert kept_runs(records, campaign(keep_worst=2, keep_per_class=1, max_kept_runs=3)) == [
        "f0",
        "lost",
        "ok1",
    ]
    assert kept_runs(records, campaign(keep_worst=2, keep_per_class=1, max_kept_runs=0)) == []
