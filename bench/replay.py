"""Replay benchmark: a synthetic 1-hour 1 kHz log (3.6 M ticks) through ``sliderctl
replay`` as whole processes.

Budgets (issue 6): replay summary ≤ 10 s and plot ≤ 20 s whole-process, memory ≤ 2 GiB.

Steps:

1. build the log with the real file writer (:func:`daemon.replay.synthetic.write_log`:
   ``LogFileWriter``, zstd chunks, one flush per 1000 ticks as ``log.flush_s: 1`` gives);
   its experiment YAML is ``tests/golden/pp.yaml`` when present, so ``--verify`` has a
   config to re-run (it then reports a difference at once — the synthetic commands are
   not that chain's — but only after re-running every tick, which is what is timed);
2. time, each in its own process, wall time and peak RSS (``os.wait4``):
   ``replay LOG --json``, ``replay LOG --plot PNG``, ``replay LOG --csv CSV``,
   ``replay LOG --verify --json``;
3. in-process: the bulk reader alone, and the ``mcap`` package's per-message reader on
   a 200 k-tick log for comparison (ticks/s).

Writes bench/results/replay.json and .md. Never part of the test suite (it measures
time). ``--hours 0.1`` for a quick look.

    .venv/bin/python bench/replay.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from daemon.replay.synthetic import synthetic_metadata, synthetic_ticks, write_log  # noqa: E402

RESULTS = REPO / "bench" / "results"
GOLDEN_YAML = REPO / "tests" / "golden" / "pp.yaml"
BUDGETS_S = {"summary": 10.0, "plot": 20.0}
BUDGET_RSS_MIB = 2048.0
REPEATS = {"summary": 3, "plot": 3}
PERIOD_NS = 1_000_000


def build_log(path: Path, n: int) -> dict:
    t0 = time.perf_counter()
    ticks = synthetic_ticks(n, PERIOD_NS, seed=1)
    meta = synthetic_metadata(ticks, PERIOD_NS)
    if GOLDEN_YAML.is_file():
        import yaml

        raw = yaml.safe_load(GOLDEN_YAML.read_text())
        raw["experiment"]["duration_s"] = n * PERIOD_NS * 1e-9
        raw["log"]["dir"] = tempfile.gettempdir()
        meta["yaml"] = yaml.safe_dump(raw, sort_keys=False)
    write_log(path, ticks, metadata=meta, period_ns=PERIOD_NS, ticks_per_flush=1000)
    return {"ticks": n, "build_s": time.perf_counter() - t0,
            "file_mib": path.stat().st_size / 2**20}


def timed_process(argv: list[str]) -> dict:
    """Wall time, exit status and peak RSS of one whole process. Its output goes to
    files, not pipes: a pipe's 64 KiB buffer would block the child while we wait."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=err, cwd=REPO)
        _, status, usage = os.wait4(proc.pid, 0)
        wall_s = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout_bytes = len(out.read())
        err_text = err.read().decode(errors="replace").strip()
    return {"argv": argv[3:], "wall_s": wall_s, "max_rss_mib": usage.ru_maxrss / 1024,
            "exit_code": proc.returncode, "stdout_bytes": stdout_bytes,
            "stderr_tail": err_text.splitlines()[-1:] if err_text else []}


def reader_rates(path: Path, small: Path) -> dict:
    from mcap.reader import make_reader

    from daemon.log.reader import read_log

    t0 = time.perf_counter()
    contents = read_log(path)
    bulk_s = time.perf_counter() - t0
    n = len(contents.ticks)
    del contents
    t0 = time.perf_counter()
    count = 0
    with open(small, "rb") as f:
        for _ in make_reader(f).iter_messages(topics=["/sliderctl/tick"]):
            count += 1
    per_message_s = time.perf_counter() - t0
    return {"bulk_reader_s": bulk_s, "bulk_ticks_per_s": n / bulk_s,
            "mcap_iter_messages_ticks": count, "mcap_iter_messages_s": per_message_s,
            "mcap_ticks_per_s": count / per_message_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--keep", metavar="DIR", help="keep the log and outputs here")
    ap.add_argument("--reuse", action="store_true",
                    help="with --keep: use the log already there (if its size matches)")
    args = ap.parse_args()
    n = round(args.hours * 3600 * 1e9 / PERIOD_NS)
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="replay-bench-"))
    workdir.mkdir(parents=True, exist_ok=True)
    log = workdir / "hour.mcap"
    small = workdir / "small.mcap"
    if args.reuse and log.exists() and small.exists():
        from daemon.log.reader import read_log

        built = {"ticks": len(read_log(log, topics_only_ticks=True).ticks), "build_s": 0.0,
                 "file_mib": log.stat().st_size / 2**20}
    else:
        print(f"building {n} ticks in {log} ...", flush=True)
        built = build_log(log, n)
        build_log(small, 200_000)
    print(f"  {built['build_s']:.1f} s, {built['file_mib']:.1f} MiB", flush=True)

    py = [sys.executable, "-m", "daemon", "replay", str(log)]
    cases = {
        "summary": py + ["--json"],
        "plot": py + ["--plot", str(workdir / "hour.png")],
        "csv": py + ["--csv", str(workdir / "hour.csv")],
        "verify": py + ["--verify", "--json"],
    }
    runs = {}
    for name, argv in cases.items():
        if name == "verify" and not GOLDEN_YAML.is_file():
            runs[name] = {"skipped": f"{GOLDEN_YAML.relative_to(REPO)} does not exist yet"}
            continue
        print(f"{name}: {' '.join(argv[3:])}", flush=True)
        # the budgeted commands run 3 times (a shared machine: the median is the figure)
        tries = [timed_process(argv) for _ in range(REPEATS.get(name, 1))]
        walls = sorted(t["wall_s"] for t in tries)
        r = dict(tries[0])
        r.update(wall_s=walls[len(walls) // 2], wall_all_s=walls,
                 max_rss_mib=max(t["max_rss_mib"] for t in tries),
                 exit_code=max(t["exit_code"] for t in tries))
        runs[name] = r
        print(f"  median {r['wall_s']:.2f} s of {len(walls)}, {r['max_rss_mib']:.0f} MiB, "
              f"exit {r['exit_code']}", flush=True)
    rates = reader_rates(log, small)
    csv_path = workdir / "hour.csv"
    if csv_path.exists():
        runs["csv"]["csv_mib"] = csv_path.stat().st_size / 2**20
    result = {
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "python": platform.python_version(), "load_avg": os.getloadavg()},
        "log": built,
        "runs": runs,
        "reader": rates,
        "budgets": {"wall_s": BUDGETS_S, "max_rss_mib": BUDGET_RSS_MIB},
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "replay.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / "replay.md").write_text(markdown(result))
    print((RESULTS / "replay.md").read_text())
    if not args.keep:
        for p in workdir.iterdir():
            p.unlink()
        workdir.rmdir()
    return 0


def markdown(r: dict) -> str:
    log, rd = r["log"], r["reader"]
    lines = [
        "# Replay",
        "",
        f"`bench/replay.py`, {r['when']}: {r['machine']['platform']}, "
        f"{r['machine']['cpus']} CPUs, Python {r['machine']['python']}, load average at "
        f"start {', '.join(f'{v:.2f}' for v in r['machine']['load_avg'])}. A shared "
        "machine: figures vary by ±30 % run to run.",
        "",
        f"Synthetic log: {log['ticks']:,} ticks (1 kHz), {log['file_mib']:.1f} MiB "
        f"(zstd chunks of 1000 ticks), built in {log['build_s']:.1f} s.",
        "",
        "| command (whole process) | wall s (median) | all runs s | budget s | peak RSS MiB "
        "| exit |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for name, run in r["runs"].items():
        if "skipped" in run:
            lines.append(f"| `replay LOG` {name} | n/a: {run['skipped']} | | | | |")
            continue
        budget = r["budgets"]["wall_s"].get(name)
        lines.append(
            f"| `replay LOG {' '.join(a for a in run['argv'][2:] if not a.startswith('/'))}`"
            f" | {run['wall_s']:.2f} | {', '.join(f'{w:.2f}' for w in run['wall_all_s'])} | "
            f"{budget if budget else '–'} | "
            f"{run['max_rss_mib']:.0f} | {run['exit_code']} |")
    lines += [
        "",
        f"Memory budget {r['budgets']['max_rss_mib']:.0f} MiB. `--verify` exits 1 here by "
        "design: the synthetic commands are not the chain's (it still re-runs every tick).",
        "",
        f"Readers, in-process: the bulk reader (`daemon.log.reader.read_log`) "
        f"{rd['bulk_reader_s']:.2f} s for the log = {rd['bulk_ticks_per_s'] / 1e6:.2f} M "
        f"ticks/s; `mcap`'s `iter_messages` {rd['mcap_ticks_per_s'] / 1e3:.0f} k ticks/s "
        f"({rd['mcap_iter_messages_ticks']:,} ticks in {rd['mcap_iter_messages_s']:.2f} s), "
        f"i.e. {log['ticks'] / rd['mcap_ticks_per_s']:.0f} s for this log before any "
        "decoding.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
