"""Whole-run cost of the paper's experiments in simulated time.

For each shipped config: the wall time of ``run_experiment`` (logger start to summary,
median of ``--repeat`` runs) and the loop's own time (the sum of the per-tick compute
times, i.e. read → write of every tick, from the summary's columns). The issue's aim:
the 10 s Whitworth simulation at 1 kHz in ≤ 1 s of loop time.

    .venv/bin/python bench/paper_runs.py [--repeat N]

writes bench/results/paper_runs.json and .md. Figures for this machine, never assertions.
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from daemon import logsetup  # noqa: E402
from daemon.config import load_experiment  # noqa: E402
from daemon.log.reader import read_log  # noqa: E402
from daemon.loop.runner import run_experiment  # noqa: E402

RESULTS = ROOT / "bench" / "results"


def one_run(config: Path, log_dir: Path) -> dict:
    exp = load_experiment(config)
    log_path = log_dir / f"{config.stem}-{time.monotonic_ns()}.mcap"
    t0 = time.perf_counter()
    result = run_experiment(exp, log_path=log_path, status=False)
    wall_s = time.perf_counter() - t0
    ticks = read_log(log_path).ticks
    return {
        "wall_s": wall_s,
        "loop_s": float(ticks["compute_ns"].sum()) * 1e-9,
        "ticks": int(ticks.size),
        "sim_s": result.summary["duration_s"],
        "per_tick_us": float(ticks["compute_ns"].mean()) * 1e-3,
        "exit_code": result.exit_code,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    logsetup.configure(level=logging.WARNING)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for config in sorted((ROOT / "config").glob("*.yaml")):
            runs = [one_run(config, Path(tmp)) for _ in range(args.repeat)]
            row = {"config": config.name, "ticks": runs[0]["ticks"], "sim_s": runs[0]["sim_s"],
                   "exit_code": runs[0]["exit_code"]}
            for key in ("wall_s", "loop_s", "per_tick_us"):
                row[key] = statistics.median(r[key] for r in runs)
            rows.append(row)
            print(f"{config.name:32s} {row['sim_s']:6.1f} s simulated: loop {row['loop_s']:.3f} s, "
                  f"whole run {row['wall_s']:.3f} s, {row['per_tick_us']:.1f} µs/tick")
    meta = {"when": time.strftime("%Y-%m-%d %H:%M"), "platform": platform.platform(),
            "python": platform.python_version(), "repeat": args.repeat}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "paper_runs.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    lines = [
        "# Paper experiments in simulated time",
        "",
        f"`bench/paper_runs.py`, {meta['when']}, {meta['platform']}, Python {meta['python']}; "
        f"median of {args.repeat} runs. *loop* = Σ per-tick compute (read → write), "
        "*whole run* = logger start to summary.",
        "",
        "| config | simulated | ticks | loop time | whole run | per tick |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['config']} | {r['sim_s']:g} s | {r['ticks']} | {r['loop_s']:.3f} s | "
                     f"{r['wall_s']:.3f} s | {r['per_tick_us']:.1f} µs |")
    (RESULTS / "paper_runs.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
