"""Measure the report on a synthetic run: figure time, report size (not a test).

    .venv/bin/python tests/viz/measure_report.py --duration 60      # 60 s at 1 kHz
    .venv/bin/python tests/viz/measure_report.py --duration 20 --planar

Prints one JSON line: log size, seconds for the figures and for the whole report, the
report's size and its parts (three.js, replay data, figures).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic_run import write_synthetic_run

from escort.viz.figures import write_run_figures
from escort.viz.report import write_report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time [s]")
    parser.add_argument("--dt", type=float, default=0.001, help="log period [s]")
    parser.add_argument("--planar", action="store_true")
    parser.add_argument("--out", type=Path, help="keep the run directory here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = args.out or Path(tmp) / "run"
        t0 = time.perf_counter()
        write_synthetic_run(run, args.duration, args.dt, planar=args.planar)
        t_gen = time.perf_counter() - t0
        t0 = time.perf_counter()
        figs = write_run_figures(run)
        t_fig = time.perf_counter() - t0
        t0 = time.perf_counter()
        report = write_report(run)
        t_rep = time.perf_counter() - t0
        text = report.read_text(encoding="utf-8")
        frames = re.search(r'id="escort-frames">([^<]*)<', text).group(1)
        scripts = re.findall(r"<script>(.*?)</script>", text, flags=re.S)
        images = sum(len(m) for m in re.findall(r'src="(data:image/png;base64,[^"]*)"', text))
        print(
            json.dumps(
                {
                    "duration_s": args.duration,
                    "samples": round(args.duration / args.dt) + 1,
                    "planar": args.planar,
                    "log_mb": round((run / "log.npz").stat().st_size / 1e6, 1),
                    "synthetic_s": round(t_gen, 2),
                    "figures": len(figs),
                    "figures_s": round(t_fig, 2),
                    "write_report_s": round(t_rep, 2),
                    "report_mb": round(report.stat().st_size / 1e6, 2),
                    "three_js_mb": round(len(scripts[0]) / 1e6, 2) if scripts else 0,
                    "replay_mb": round(len(frames) / 1e6, 2),
                    "figures_mb": round(images / 1e6, 2),
                }
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
