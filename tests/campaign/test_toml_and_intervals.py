"""The deterministic TOML writer and the confidence intervals, against independent forms."""

from __future__ import annotations

import math

import pytest
import tomllib
from scipy.stats import binomtest

from escort.campaign.intervals import clopper_pearson, wilson
from escort.campaign.toml_text import number, toml_document


def test_documents_read_back_to_the_rounded_values():
    data = {
        "scenario": {"name": "x", "duration": 5.0, "seed": 3, "flag": True},
        "leader": {
            "robot": "kr16",
            "base": {"position": [0.1234567891, -0.0, 2.0]},
            "trajectory": {"kind": "circle", "center": [1e-9, 0.5, 1.0]},
        },
        "obstacles": [{"name": 'a "b"', "shape": {"kind": "sphere", "radius": 0.1}}],
    }
    text = toml_document(data, header="line one\nline two", subtables=("leader.trajectory",))
    back = tomllib.loads(text)
    assert text.startswith("# line one\n# line two\n")
    assert "[leader.trajectory]" in text
    assert back["leader"]["base"]["position"] == [0.1234568, 0.0, 2.0]
    assert back["leader"]["trajectory"]["center"] == [0.0, 0.5, 1.0]
    assert back["obstacles"][0]["name"] == 'a "b"'
    assert back["scenario"] == data["scenario"]
    assert toml_document(data) == toml_document(data)


def test_numbers_are_finite_and_never_negative_zero():
    assert number(-0.0) == "0.0"
    assert number(-1e-12) == "0.0"
    assert number(3.0) == "3.0"
    with pytest.raises(ValueError, match="finite"):
        number(math.inf)


@pytest.mark.parametrize(("k", "n"), [(0, 10), (0, 1000), (3, 50), (17, 1000), (50, 50)])
def test_intervals_hold_the_rate_and_match_closed_forms(k, n):
    lo, hi = wilson(k, n)
    assert lo <= k / n <= hi
    z2 = 1.959963984540054**2
    if k == 0:  # Wilson's upper end at zero events: z^2 / (n + z^2)
        assert hi == pytest.approx(z2 / (n + z2), rel=1e-12)
        assert lo == 0.0
    cp = clopper_pearson(k, n)
    exact = binomtest(k, n).proportion_ci(0.95, method="exact")
    assert cp == pytest.approx((exact.low, exact.high), rel=1e-9, abs=1e-12)
    if k == 0:  # the "rule of three" family: 1 - (alpha/2)^(1/n)
        assert cp[1] == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)
    wilson_scipy = binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert (lo, hi) == pytest.approx((wilson_scipy.low, wilson_scipy.high), rel=1e-9, abs=1e-12)


def test_intervals_refuse_impossible_counts():
    with pytest.raises(ValueError, match="k <= n"):
        wilson(5, 4)
    assert wilson(0, 0) == (0.0, 1.0)
