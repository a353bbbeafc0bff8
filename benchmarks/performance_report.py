"""``make bench``: measure the control step on both paths and write docs/performance.md.

Runs the benchmark scripts of this folder as subprocesses (each prints JSON lines) and writes
their figures into the generated section of docs/performance.md (between the
``<!-- bench:begin -->`` and ``<!-- bench:end -->`` markers; the rest of the file is prose
kept by hand):

- ``step_bench.py`` on 7.1 and the flagship (7.5, elbow up) with the field law, and the
  flagship with the barrier QP, each on the reference path (``ESCORT_COMPILED=0``, "before")
  and the compiled path ("after"), alternately, in the same session: median and p99 step,
  the floor of the bare pinocchio and coal calls measured in the same process, their ratio,
  and the real-time factor of the whole loop;
- ``stage_bench.py`` on the flagship, both paths: where the time goes;
- ``judge_bench.py`` (the clearance judge), ``distance_bench.py`` (the estimator against coal)
  and ``growth_bench.py`` (extra obstacles; writes docs/performance-growth.png);
- the cold start: a short flagship run in a fresh interpreter with an empty numba cache
  (``NUMBA_CACHE_DIR``), then again with the cache it wrote, and on the reference path;
- the machine: CPU model, cores, load average before and after, versions, commit.

Each goal of issue 13 (and the barrier QP's of issue 15) is then marked met or not.

    .venv/bin/python benchmarks/performance_report.py [--doc docs/performance.md]
        [--duration 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FLAGSHIP = "7.5-moving-spheres-elbow-up"
THESIS_71 = "7.1-no-obstacles"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def run_json(args: list[str], *, compiled: bool = True, env: dict | None = None) -> list[dict]:
    """Run ``python ARGS`` and return the JSON objects it printed on stdout, one per line."""
    environment = {**os.environ, **(env or {}), "ESCORT_COMPILED": "1" if compiled else "0"}
    done = subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, env=environment, cwd=ROOT
    )
    if done.returncode:
        raise SystemExit(f"{' '.join(args)} failed:\n{done.stderr[-3000:]}")
    out = []
    for line in done.stdout.splitlines():
        line = line.strip()
        if line.startswith("{"):
            out.append(json.loads(line))
    return out


def step_rows(duration: float) -> dict[tuple[str, bool], dict]:
    """step_bench rows by (scenario label, compiled), the two paths alternating."""
    rows: dict[tuple[str, bool], dict] = {}
    jobs = [
        ["--scenario", THESIS_71, FLAGSHIP, "--method", "field"],
        ["--scenario", FLAGSHIP, "--method", "cbf_qp"],
    ]
    for job in jobs:
        for compiled in (False, True):
            args = [str(HERE / "step_bench.py"), *job, "--duration", str(duration)]
            for row in run_json(args, compiled=compiled):
                rows[(row["scenario"], compiled)] = row
    return rows


def cold_start() -> dict[str, float]:
    """Seconds for a fresh interpreter to import escort and run 0.05 s of the flagship: with
    an empty numba cache, with the cache that run wrote, and on the reference path."""
    code = (
        "import time; t0 = time.perf_counter(); "
        "from escort.sim.runner import simulate; from escort.sim.scenario import load_scenario; "
        f"simulate(load_scenario({FLAGSHIP!r}).with_overrides(duration=0.05)); "
        "print(time.perf_counter() - t0)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for label, compiled in (("cold", True), ("warm", True), ("reference", False)):
            env = {
                **os.environ,
                "NUMBA_CACHE_DIR": cache,
                "ESCORT_COMPILED": "1" if compiled else "0",
            }
            t0 = time.perf_counter()
            done = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT
            )
            if done.returncode:
                raise SystemExit(f"cold start ({label}) failed:\n{done.stderr[-3000:]}")
            out[f"{label}_s"] = time.perf_counter() - t0
    out["compile_s"] = out["cold_s"] - out["warm_s"]
    return out


def machine() -> dict[str, str]:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for name in ("numpy", "numba", "pinocchio", "coal"):
        try:
            module = __import__(name)
            versions[name] = getattr(module, "__version__", "?")
        except ImportError:
            versions[name] = "not installed"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            cwd=ROOT,
        ).stdout.strip()
    except OSError:
        commit, dirty = "unknown", ""
    return {
        "cpu": model,
        "cores": str(os.cpu_count()),
        "python": platform.python_version(),
        **versions,
        "commit": commit + (" (with uncommitted changes)" if dirty else ""),
    }


def _us(x: float) -> str:
    return f"{x:,.0f} µs".replace(",", " ") if x >= 100 else f"{x:.1f} µs"


def _goal(ok: bool) -> str:
    return "**met**" if ok else "not met"


def render(
    steps: dict, stages: dict, judge: dict, distance: dict, growth: list, cold: dict, meta: dict
) -> str:
    """The generated section of docs/performance.md."""
    lines = [
        "## The control step, before and after (generated by `make bench`)",
        "",
        f"Measured {meta['date']} on {meta['cpu']} ({meta['cores']} cores, shared; load "
        f"average {meta['load_before']:.1f} before and {meta['load_after']:.1f} after), Python "
        f"{meta['python']}, numpy {meta['numpy']}, numba {meta['numba']}, pinocchio "
        f"{meta['pinocchio']}, coal {meta['coal']}, commit {meta['commit']}. *Before* is the "
        "readable reference path (`ESCORT_COMPILED=0`), *after* the compiled one, each a fresh "
        "process, one after the other in the same session, with `benchmarks/step_bench.py "
        f"--duration {meta['duration']:g}`: the step's median and p99 over the run, the floor "
        "(the bare pinocchio calls and one coal query per measured pair, timed in the same "
        "process), their ratio, and the real-time factor of the whole loop (plants, judge, "
        "summary and log included).",
        "",
        "| scenario | path | median step | p99 | floor | ratio | real-time factor |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for (name, compiled), r in sorted(steps.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        lines.append(
            f"| {name} | {'after' if compiled else 'before'} | {_us(r['control_step_median_us'])}"
            f" | {_us(r['control_step_p99_us'])} | {_us(r['floor_per_step_us'])} | "
            f"{r['ratio_step_to_floor']:.2f} | {r['real_time_factor']:.2f} |"
        )
    lines += ["", "**Where the time goes** (`benchmarks/stage_bench.py`, flagship, µs a step):"]
    lines += [""]
    ref, fast = stages.get(False), stages.get(True)
    lines += ["| stage | before | after |", "| --- | ---: | ---: |"]
    if ref and fast:
        after = {s["stage"]: s["us_per_step"] for s in fast["stages"]}
        for s in ref["stages"]:
            indent = "&nbsp;&nbsp;" * s["depth"]
            a = after.get(s["stage"])
            lines.append(
                f"| {indent}{s['stage']} | {s['us_per_step']:.1f} | "
                f"{'(in its parent row)' if a is None else f'{a:.1f}'} |"
            )
        lines.append(f"| whole loop | {ref['loop_us']:.1f} | {fast['loop_us']:.1f} |")
    d84 = next((r for r in distance["rows"] if r["case"] == "7x12"), None)
    ratios = [r["ratio"] for r in distance["rows"] if "ratio" in r]
    lines += [
        "",
        "**The estimator against coal** (`benchmarks/distance_bench.py`, after, µs per update):",
        "",
        "| case | pairs | estimator | coal | ratio | p99 error |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in distance["rows"]:
        acc = r.get("accuracy_m", {}).get("p99")
        lines.append(
            f"| {r['case']} | {r['pairs']} | {r['estimator_us_median']:.1f} | "
            f"{r.get('coal_us_median', float('nan')):.1f} | {r.get('ratio', float('nan')):.2f} | "
            f"{'' if acc is None else f'{acc * 1e3:.3f} mm'} |"
        )
    fit = next((g for g in growth if "per_far_obstacle_us" in g), {})
    lines += [
        "",
        f"**The judge**: {judge['batched_us']:.1f} µs per step on the flagship "
        f"(`benchmarks/judge_bench.py`; the pair-by-pair coal judge it replaced: "
        f"{judge['pair_by_pair_us']:.1f} µs in the same run).",
        "",
        f"**Cost growth** (`benchmarks/growth_bench.py`, after, broad phase on; figure "
        f"`docs/performance-growth.png`): per far obstacle "
        f"{fit.get('per_far_obstacle_us', float('nan')):.3f} µs a step by the fit "
        f"({fit.get('per_far_obstacle_difference_us', float('nan')):.3f} µs between the two "
        f"largest far-only configurations), per near obstacle "
        f"{fit.get('per_near_obstacle_us', float('nan')):.3f} µs.",
        "",
        f"**Cold start** (a fresh interpreter importing escort and running 0.05 s of the "
        f"flagship): {cold['cold_s']:.1f} s with an empty numba cache, {cold['warm_s']:.1f} s "
        f"with the cache it wrote, {cold['reference_s']:.1f} s on the reference path; compiling "
        f"costs {cold['compile_s']:.1f} s once.",
        "",
        "**Goals**:",
        "",
        "| goal | measured | |",
        "| --- | --- | --- |",
    ]
    f7 = steps.get((FLAGSHIP, True))
    t71 = steps.get((THESIS_71, True))
    cbf = steps.get((f"{FLAGSHIP} (cbf_qp)", True))
    goals: list[tuple[str, str, bool]] = []

    def goal(text: str, measured: str, ok: bool) -> None:
        goals.append((text, measured, ok))

    if f7:
        median, p99 = f7["control_step_median_us"], f7["control_step_p99_us"]
        ratio, rtf = f7["ratio_step_to_floor"], f7["real_time_factor"]
        goal("flagship median <= 150 µs", _us(median), median <= 150)
        goal("flagship p99 <= 300 µs", _us(p99), p99 <= 300)
        goal("flagship ratio to the floor <= 3", f"{ratio:.2f}", ratio <= 3)
        goal("flagship real-time factor >= 5", f"{rtf:.2f}", rtf >= 5)
    if t71:
        ratio, rtf = t71["ratio_step_to_floor"], t71["real_time_factor"]
        goal("7.1 ratio to the floor <= 3", f"{ratio:.2f}", ratio <= 3)
        goal("7.1 real-time factor >= 10", f"{rtf:.2f}", rtf >= 10)
    if d84:
        ratio, p99_m = d84["ratio"], d84["accuracy_m"]["p99"]
        ok = ratio <= 1 and p99_m <= 1e-3
        goal("estimator at 84 pairs <= 1x coal, p99 error <= 1 mm",
             f"{ratio:.2f}x, {p99_m * 1e3:.3f} mm", ok)  # fmt: skip
    if ratios:
        goal("every batch size <= 1x coal", f"largest {max(ratios):.2f}x", max(ratios) <= 1)
    judged = judge["batched_us"]
    goal("judge <= 10 µs per step", f"{judged:.1f} µs", judged <= 10)
    far = fit.get("per_far_obstacle_us", float("nan"))
    goal("far obstacle <= 0.2 µs per step", f"{far:.3f} µs", far <= 0.2)
    goal("cold cache adds <= 15 s once", f"{cold['compile_s']:.1f} s", cold["compile_s"] <= 15)
    if cbf:
        median = cbf["control_step_median_us"]
        goal("flagship with cbf_qp median <= 300 µs (issue 15)", _us(median), median <= 300)
    lines += [f"| {g} | {m} | {_goal(ok)} |" for g, m, ok in goals]
    return "\n".join(lines) + "\n"


def write_section(doc: Path, section: str) -> None:
    text = doc.read_text() if doc.exists() else "# Performance\n"
    block = f"{BEGIN}\n{section}{END}"
    if BEGIN in text and END in text:
        text = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, text, flags=re.S)
    else:  # after the title and its first paragraph
        head, sep, rest = text.partition("\n## ")
        if sep:
            text = f"{head.rstrip()}\n\n{block}\n{sep}{rest}"
        else:
            text = f"{text.rstrip()}\n\n{block}\n"
    doc.write_text(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doc", default=str(ROOT / "docs" / "performance.md"))
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds a run")
    parser.add_argument("--quick", action="store_true", help="shorter runs (a check, not a report)")
    args = parser.parse_args()
    duration = 1.0 if args.quick else args.duration
    load_before = os.getloadavg()[0]
    print("cold start ...", file=sys.stderr)
    cold = cold_start()
    print("step ...", file=sys.stderr)
    steps = step_rows(duration)
    print("stages ...", file=sys.stderr)
    stage_args = [str(HERE / "stage_bench.py"), "--scenario", FLAGSHIP, "--duration", str(duration)]
    stages = {c: run_json(stage_args, compiled=c)[-1] for c in (False, True)}
    print("judge ...", file=sys.stderr)
    judge_args = [str(HERE / "judge_bench.py"), "--scenario", FLAGSHIP]
    judge = run_json(judge_args + (["--duration", "1", "--repeat", "3"] if args.quick else []))[-1]
    print("distance ...", file=sys.stderr)
    distance = run_json([str(HERE / "distance_bench.py")] + (["--quick"] if args.quick else []))[-1]
    print("growth ...", file=sys.stderr)
    growth_args = [str(HERE / "growth_bench.py"), "--broad-phase", "on"]
    if args.quick:
        growth_args += ["--duration", "0.3", "--counts", "0", "1", "10", "50"]
    else:
        growth_args += ["--figure", str(ROOT / "docs" / "performance-growth.png")]
    growth = run_json(growth_args)
    meta = {
        **machine(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "duration": duration,
    }
    section = render(steps, stages, judge, distance, growth, cold, meta)
    print(section)
    if not args.quick:
        write_section(Path(args.doc), section)
        print(f"wrote {args.doc}", file=sys.stderr)


if __name__ == "__main__":
    main()
