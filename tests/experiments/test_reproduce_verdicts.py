"""How the reproduction turns findings into a table and an exit status."""

from __future__ import annotations

from escort.experiments import reproduce as rp


def test_a_refuted_observation_is_reported_but_a_failed_requirement_fails(monkeypatch, tmp_path):
    observation = rp.Finding("7.2", "TTC is calmer", "it is not", holds=False, required=False)
    requirement = rp.Finding("7.2", "no collision", "0 collision steps", holds=True)
    assert observation.verdict == "refuted"
    assert requirement.verdict == "yes"

    monkeypatch.setattr(rp, "reproduce", lambda out, tables=None: [observation, requirement])
    doc = tmp_path / "reproduction.md"
    assert rp.main(["--doc", str(doc)]) == 0
    assert "| it is not | refuted |" in doc.read_text()
    pipes = rp.Finding("7.3", "|e| < 1 cm", "yes", holds=True)
    assert r"\|e\| < 1 cm" in rp.markdown([pipes], 1.0)

    broken = rp.Finding("7.2", "no collision", "3 collision steps", holds=False)
    monkeypatch.setattr(rp, "reproduce", lambda out, tables=None: [observation, broken])
    assert rp.main(["--doc", str(doc)]) == 1
    assert "| 3 collision steps | **no** |" in doc.read_text()


def test_an_observation_that_holds_only_sometimes_depends():
    mixed = rp.Finding("7.2", "TTC is calmer", "at 1 mm no, at 5 mm yes", False, False, True)
    assert mixed.verdict == "depends"
