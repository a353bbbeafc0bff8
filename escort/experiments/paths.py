"""The two paths of the control step over whole runs: do they compute the same? (issue 13)

``python -m escort.experiments.paths [SCENARIO ...] [--duration S] [--tol 1e-9]
[--method field cbf_qp velocity_damper]`` runs each scenario (default: every thesis
scenario at full length, with its own avoidance law or with each one given) on the compiled
path and on the readable reference path (escort.compiled), in one process, two ways:

- **in lockstep**: at every control step both paths compute the step from the reference's
  state, and every number of the step must agree to 1e-10 relative to max(1, |x|) (times a
  known condition number for the few outputs that amplify their inputs' rounding:
  :func:`conditioning`), as tests/test_compiled.py holds them on short runs; this is the
  verdict (exit 1 when a step disagrees, 2 on bad input);
- **free**: each path runs on its own, and their logs are compared field by field (all but
  the timings): the largest difference, and the time from which it exceeds ``--tol``. A
  free run amplifies the paths' last-bit differences wherever the reference's own decisions
  are ill-posed (a torque exactly on its limit, a contact entering the range on the same
  step): from there the two are different, equally valid trajectories, as the reference
  would be on another BLAS.

``make reproduce`` runs it after the reproduction, whose claims are measured on the
compiled path.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator, Sequence

import numpy as np
from rich.console import Console
from rich.table import Table

from escort import compiled
from escort.errors import ScenarioError
from escort.experiments.compare import METHODS, with_method
from escort.sim.loop import Simulation, Step
from escort.sim.runner import simulate
from escort.sim.scenario import SCENARIO_ROOT, Scenario, load_scenario

__all__ = [
    "TOL",
    "compare_logs",
    "conditioning",
    "disagreements",
    "lockstep",
    "main",
    "numeric_leaves",
    "path_difference",
]

#: agreement of the two paths' steps, relative to max(1, |x|)
TOL = 1e-10

#: log fields that measure time, not the run
TIMINGS = ("control_step_us",)


def numeric_leaves(value: object, path: str = "step") -> Iterator[tuple[str, np.ndarray]]:
    """Every number in a step's output, by its attribute path (callables and the robot
    models, constants of the run, are skipped)."""
    if value is None or (callable(value) and not isinstance(value, np.ndarray)):
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fiub":
            yield path, np.asarray(value, dtype=float)
        return
    if isinstance(value, bool | int | float | np.number):
        yield path, np.asarray(float(value))
        return
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
        for name in value._fields:
            yield from numeric_leaves(getattr(value, name), f"{path}.{name}")
        return
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from numeric_leaves(item, f"{path}[{i}]")
        return
    if hasattr(value, "__dict__") or hasattr(value, "__slots__"):
        names = list(getattr(value, "__dict__", {})) or list(getattr(value, "__slots__", ()))
        for name in names:
            if not name.startswith("_") and name != "robot":
                yield from numeric_leaves(getattr(value, name, None), f"{path}.{name}")


def disagreements(
    fast: object, reference: object, conditioning: dict[str, float] | None = None
) -> list[str]:
    """The outputs where the two differ by more than :data:`TOL` (relative), times the
    ``conditioning`` given for an output: the condition number of an output that amplifies
    its inputs' rounding (a direction normalized from a small difference of large terms)."""
    out = []
    ref_leaves = dict(numeric_leaves(reference))
    fast_leaves = dict(numeric_leaves(fast))
    if ref_leaves.keys() != fast_leaves.keys():
        out.append(f"different outputs: {sorted(ref_leaves.keys() ^ fast_leaves.keys())}")
    for key in ref_leaves.keys() & fast_leaves.keys():
        if key.endswith("_us"):
            continue
        a, b = ref_leaves[key], fast_leaves[key]
        if a.shape != b.shape:
            out.append(f"{key}: shape {b.shape} != {a.shape}")
            continue
        finite = np.isfinite(a)
        if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(
            a[~finite], b[~finite], equal_nan=True
        ):
            out.append(f"{key}: non-finite entries differ")
            continue
        if not finite.any():
            continue
        scale = max(1.0, float(np.max(np.abs(a[finite]))))
        scale *= (conditioning or {}).get(key, 1.0)
        err = float(np.max(np.abs(a[finite] - b[finite])))
        if err > TOL * scale:
            out.append(f"{key}: {err:.3g} > {TOL:g} x {scale:.3g}")
    return sorted(out)


def conditioning(step: Step) -> dict[str, float]:
    """Outputs that carry the rounding of larger terms. W_p and W_o (in extra_position and
    extra_orientation) are parts of one product W = J^-T tau: relative to |W|. The barrier
    QP's logged direction n = W_p / |W_p|, W = J (ddq - ddq_0) (and the
    projector I - n n^T), amplifies the rounding of ddq and ddq_0 by |J| |ddq| / |W_p|: a
    QP that changes ddq mostly in the null space leaves a small W_p (8e-6 m/s^2 where
    |ddq| = 23 rad/s^2 in panda-escape-at-rated-speed)."""
    if step.avoidance is None:
        return {}
    out = {}
    W_size = float(np.max(np.abs(step.avoidance.W)))
    for part in ("extra_position", "extra_orientation"):  # parts of W = J^-T tau (+ gamma)
        value = getattr(step.avoidance, part)
        if value is not None and np.isfinite(W_size):
            out[f"step.avoidance.{part}"] = max(1.0, W_size) / max(1.0, np.max(np.abs(value)))
    if step.barrier is None:
        return out
    W = float(np.linalg.norm(step.avoidance.W[:3]))
    if W <= 1e-12:
        return out
    terms = np.linalg.norm(step.kin.J[:3], 2) * (
        np.linalg.norm(step.control.ddq) + np.linalg.norm(step.avoidance.joint_force)
    )
    kappa = max(1.0, float(terms) / W)
    return {**out, "step.avoidance.normal": kappa, "step.avoidance.projector": kappa}


def _set_state(sim: Simulation, state: dict[str, np.ndarray]) -> None:
    for key, value in state.items():
        setattr(sim, key, value.copy())


def lockstep(scenario: Scenario) -> tuple[int, list[str]]:
    """(steps, problems): ``scenario`` stepped on both paths from the reference's state at
    every step; each problem names the step and the output that disagreed."""
    fast = Simulation(scenario)
    with compiled.reference_path():
        reference = Simulation(scenario)
    keys = [key for key in ("q_f", "dq_f", "q_l", "dq_l") if hasattr(reference, key)]
    problems: list[str] = []
    for k in range(reference.n_steps + 1):
        step_ref, step_fast = reference.step(k), fast.step(k)
        found = disagreements(step_fast, step_ref, conditioning(step_ref))
        problems += [f"step {k}: {p}" for p in found]
        if k == reference.n_steps or len(problems) > 20:
            return k + 1, problems
        reference.advance(step_ref)
        _set_state(fast, {key: getattr(reference, key) for key in keys})
    return reference.n_steps + 1, problems


def compare_logs(fast: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> dict[str, float]:
    """Per field, the largest |fast - reference| / max(1, |reference|) (inf where the
    fields' shapes or non-finite entries differ); timings are left out."""
    out: dict[str, float] = {}
    for key in sorted(set(fast) | set(reference)):
        if key in TIMINGS or key.endswith("_us"):
            continue
        if key not in fast or key not in reference:
            out[key] = float("inf")
            continue
        a = np.asarray(reference[key])
        b = np.asarray(fast[key])
        if a.dtype.kind not in "fiub" or b.dtype.kind not in "fiub":
            out[key] = 0.0 if np.array_equal(a, b) else float("inf")
            continue
        a, b = a.astype(float), b.astype(float)
        if a.shape != b.shape:
            out[key] = float("inf")
            continue
        finite = np.isfinite(a)
        if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(
            a[~finite], b[~finite], equal_nan=True
        ):
            out[key] = float("inf")
            continue
        if not finite.any():
            out[key] = 0.0
            continue
        scale = np.maximum(1.0, np.abs(a[finite]))
        out[key] = float(np.max(np.abs(a[finite] - b[finite]) / scale))
    return out


def parting_time(
    fast: dict[str, np.ndarray], reference: dict[str, np.ndarray], tol: float
) -> tuple[float, str]:
    """(t [s], field): the first logged sample at which some field differs by more than
    ``tol`` (relative, as :func:`compare_logs`), and that field; (inf, "") if none does."""
    t = np.asarray(reference["t"], dtype=float)
    first, which = len(t), ""
    for key in sorted(set(fast) & set(reference)):
        if key in TIMINGS or key.endswith("_us") or np.asarray(reference[key]).dtype.kind == "U":
            continue
        a = np.asarray(reference[key], dtype=float).reshape(len(t), -1)
        b = np.asarray(fast[key], dtype=float).reshape(len(t), -1)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        with np.errstate(invalid="ignore"):
            close = np.abs(a - b) <= tol * np.maximum(1.0, np.abs(a))
        bad = np.flatnonzero(~(same | close).all(axis=1))
        if len(bad) and bad[0] < first:
            first, which = int(bad[0]), key
    return (float(t[first]), which) if which else (math.inf, "")


def path_difference(scenario: Scenario, tol: float = 1e-9) -> tuple[dict[str, float], float, str]:
    """``scenario`` run freely on both paths: (:func:`compare_logs`, and the
    :func:`parting_time` at ``tol`` with its field)."""
    fast = simulate(scenario)
    with compiled.reference_path():
        reference = simulate(scenario)
    return (compare_logs(fast.log, reference.log), *parting_time(fast.log, reference.log, tol))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help="names or paths (default: the thesis's)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds")
    parser.add_argument("--tol", type=float, default=1e-9, help="largest relative difference")
    parser.add_argument(
        "--method", nargs="+", choices=list(METHODS), default=None, help="avoidance laws"
    )
    args = parser.parse_args(argv)
    console = Console()
    names = args.scenarios or sorted(p.stem for p in (SCENARIO_ROOT / "thesis").glob("*.toml"))
    try:
        scenarios = [load_scenario(name) for name in names]
    except ScenarioError as err:
        console.print(f"[red]error:[/red] {err}")
        return 2
    if args.duration is not None:
        scenarios = [s.with_overrides(duration=args.duration) for s in scenarios]
    if args.method:
        runs = []
        for scenario in scenarios:
            for method in args.method:
                changed = with_method(scenario, method)
                if isinstance(changed, str):
                    console.print(f"[red]error:[/red] {scenario.name}: {changed}")
                    return 2
                runs.append((f"{scenario.name} ({method})", changed))
    else:
        runs = [(scenario.name, scenario) for scenario in scenarios]
    table = Table(title=f"the compiled and the reference path (free runs: tolerance {args.tol:g})")
    for column in (
        "scenario",
        "lockstep steps",
        "disagreeing",
        "free runs: worst",
        "apart from",
        "",
    ):
        table.add_column(column)
    failed = 0
    for label, scenario in runs:
        steps, problems = lockstep(scenario)
        diff, t_apart, field = path_difference(scenario, args.tol)
        worst = max(diff, key=lambda k: diff[k]) if diff else "-"
        apart = "never" if not math.isfinite(t_apart) else f"t = {t_apart:.3f} s ({field})"
        ok = not problems
        failed += not ok
        table.add_row(
            label,
            str(steps),
            str(len(problems)),
            f"{worst} {diff.get(worst, 0.0):.2g}",
            apart,
            "ok" if ok else "[red]DIFFERS",
        )
        for problem in problems[:5]:
            console.print(f"  {label}: {problem}")
    console.print(table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
