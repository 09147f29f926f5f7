"""Regenerate the golden logs: ``sliderctl run`` on each ``tests/golden/*.yaml``.

    .venv/bin/python tests/golden/make_golden.py            # all
    .venv/bin/python tests/golden/make_golden.py pp pid     # some

Each config is a 0.5 s, 1 kHz, simulated-time experiment on the loopback rig's linear
slider (its plant is ``ÿ = a·y + b·w + d``: the least configuration a simulated rig
needs, so a change to the crank models never invalidates a golden log). The run writes
``tests/golden/<name>.mcap`` (≈ 60 kB each), which ``tests/test_replay_verify.py``
replays with ``--verify``: the logged chain outputs must be reproduced bit for bit.

Regenerate only when a change is *meant* to alter the controller's numbers, and say so
in the commit: a golden log that stops verifying is the regression test doing its job.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def make(name: str) -> dict:
    config = HERE / f"{name}.yaml"
    log = HERE / f"{name}.mcap"
    log.unlink(missing_ok=True)  # the logger refuses to overwrite a log
    proc = subprocess.run(
        [sys.executable, "-m", "daemon", "run", str(config), "--json", "--no-status",
         "--log", str(log)],
        cwd=REPO, capture_output=True, text=True, check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"{config.name}: run exited {proc.returncode}:\n{proc.stderr}")
    summary = json.loads(proc.stdout)
    check = subprocess.run(
        [sys.executable, "-m", "daemon", "replay", str(log), "--verify"],
        cwd=REPO, capture_output=True, text=True, check=False,
    )
    if check.returncode != 0:
        raise SystemExit(f"{log.name}: does not verify right after its run:\n"
                         f"{check.stdout}{check.stderr}")
    return {"log": log.name, "bytes": log.stat().st_size, "ticks": summary["ticks"],
            "rms_error_m": summary["rms_error_m"],
            "saturated_ticks": summary["saturated_ticks"]}


def main(argv: list[str]) -> int:
    names = argv or sorted(p.stem for p in HERE.glob("*.yaml"))
    for name in names:
        print(json.dumps(make(name)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
