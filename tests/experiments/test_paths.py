"""escort.experiments.paths: the two paths' logs, whole runs apart."""

from __future__ import annotations

import numpy as np
import pytest

from escort.experiments.paths import compare_logs, main


def test_compare_logs_finds_each_kind_of_difference() -> None:
    base = {"a": np.array([1.0, 2.0, np.nan]), "n": np.array([3, 4]), "control_step_us": [1.0]}
    assert compare_logs(base, base) == {"a": 0.0, "n": 0.0}
    moved = {**base, "a": np.array([1.0, 2.0 + 4e-9, np.nan]), "control_step_us": [9.0]}
    assert compare_logs(moved, base)["a"] == pytest.approx(2e-9, rel=1e-6)
    assert compare_logs({**base, "a": np.array([1.0, 2.0, 0.0])}, base)["a"] == np.inf
    assert compare_logs({**base, "a": np.zeros(2)}, base)["a"] == np.inf
    assert compare_logs({"n": base["n"]}, base)["a"] == np.inf


def test_a_short_run_agrees_and_bad_input_is_refused(capsys) -> None:
    assert main(["7.5-moving-spheres-elbow-up", "--duration", "0.05", "--method", "cbf_qp"]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["no-such-scene"]) == 2
    assert "no-such-scene" in capsys.readouterr().out
    with pytest.raises(SystemExit) as refused:
        main(["7.1-no-obstacles", "--method", "nope"])
    assert refused.value.code == 2
