"""Re-run the paper's experiments (config/*.yaml) on the simulated rigs and draw the
figures and the table of docs/paper.md.

    .venv/bin/python docs/paper_figures.py

Writes docs/img/paper_*.png and prints the markdown table. Every number in
docs/paper.md comes from this script; runs are in simulated time and deterministic.
"""

from __future__ import annotations

import logging
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from daemon import logsetup  # noqa: E402
from daemon.config import load_experiment  # noqa: E402
from daemon.log.reader import read_log  # noqa: E402
from daemon.loop.runner import run_experiment  # noqa: E402

IMG = ROOT / "docs" / "img"
CONFIGS = (
    "whitworth_pp", "whitworth_smc", "whitworth_pp_b_error", "whitworth_smc_b_error",
    "inverted_whitworth_pp", "inverted_whitworth_smc", "inverted_whitworth_pid",
)


def run_all(tmp: Path) -> dict[str, tuple[dict, np.ndarray]]:
    out = {}
    for name in CONFIGS:
        exp = load_experiment(ROOT / "config" / f"{name}.yaml")
        result = run_experiment(exp, log_path=tmp / f"{name}.mcap", status=False)
        out[name] = (result.summary, read_log(tmp / f"{name}.mcap").ticks)
    return out


def _style(ax, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def tracking_figure(runs: dict, lines: tuple, *, reference: str, position_label: str,
                    blend_s: float | None, title: str, png: str) -> None:
    """Position (with the reference) above, error below, one line per experiment."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t = runs[lines[0][0]][1]
    a.plot(t["t"], t["r"], "k--", lw=1.2, label=reference)
    for name, label, c in lines:
        ticks = runs[name][1]
        a.plot(ticks["t"], ticks["x"], c, lw=1, label=label)
        b.plot(ticks["t"], ticks["e"] * 1e3, c, lw=0.8, label=label)
    _style(a, position_label)
    a.legend(loc="upper right", fontsize=8)
    _style(b, "error e = r − x̂ [mm]")
    if blend_s:
        b.axvspan(0, blend_s, color="0.9", label="start-up blend")
    b.legend(loc="upper right", fontsize=8)
    b.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(IMG / png, dpi=110)
    plt.close(fig)


def whitworth_tracking(runs: dict) -> None:
    tracking_figure(
        runs, (("whitworth_pp", "pole placement", "C0"), ("whitworth_smc", "sliding mode", "C3")),
        reference="reference r (eq. 26)", position_label="slider position [m]", blend_s=1.0,
        title="Whitworth simulation (paper §V.B): PP ωn² = 15, ξ = 1; SMC λ = 10, K = 1",
        png="paper_whitworth_tracking.png")


def ise_bars(runs: dict) -> None:
    fig, ax = plt.subplots(figsize=(9, 4))
    names = (("whitworth_pp", "PP"), ("whitworth_smc", "SMC"),
             ("whitworth_pp_b_error", "PP, 50 % b error"),
             ("whitworth_smc_b_error", "SMC, 50 % b error"))
    width = 0.2
    period = runs["whitworth_pp"][0]["duration_s"] / 5  # 10 s: five 2 s periods
    n = len(runs["whitworth_pp"][0]["ise_per_period"])
    first = 5 - n  # the periods cut by the start-up blend are not listed
    for i, (name, label) in enumerate(names):
        ise = runs[name][0]["ise_per_period"]
        x = np.arange(len(ise)) + (i - 1.5) * width
        ax.bar(x, ise, width, label=label)
    ax.set_xticks(range(n), [f"{(first + j) * period:g}–{(first + j + 1) * period:g} s"
                             for j in range(n)])
    ax.set_yscale("log")
    ax.set_xlabel("reference period (the first, cut by the 1 s start-up blend, is not listed)")
    _style(ax, "ISE = ∫(100·e)² dt per period")
    ax.legend(fontsize=8)
    ax.set_title("Integral of squared error per period (paper Fig. 4 and Fig. 5)")
    fig.tight_layout()
    fig.savefig(IMG / "paper_ise.png", dpi=110)
    plt.close(fig)


def sensitivity(runs: dict) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for ax, (base, label) in zip(axes, (("whitworth_pp", "pole placement"),
                                        ("whitworth_smc", "sliding mode")), strict=True):
        for name, tag, c in ((base, "exact b", "C0"), (base + "_b_error", "b̄ = b + 0.5·b·ζ", "C1")):
            ticks = runs[name][1]
            ax.plot(ticks["t"], ticks["e"] * 1e3, c, lw=0.8, label=f"{label}, {tag}")
        _style(ax, "e [mm]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Sensitivity to the design parameter b (paper §V.B.1, Fig. 5)")
    fig.tight_layout()
    fig.savefig(IMG / "paper_sensitivity.png", dpi=110)
    plt.close(fig)


def inverted(runs: dict) -> None:
    tracking_figure(
        runs, (("inverted_whitworth_pp", "PP k1 = 40, k2 = 5", "C0"),
               ("inverted_whitworth_smc", "SMC λ = 5, K = 0.0045", "C3"),
               ("inverted_whitworth_pid", "PID (eq. 32) on eq. 31", "C2")),
        reference="reference y_d (eq. 30)", position_label="slider position y [m]",
        blend_s=None,
        title="Inverted Whitworth (paper §VI, Figs. 8–9), simulated rig with friction",
        png="paper_inverted.png")


def table(runs: dict) -> str:
    lines = ["| experiment | RMS e | max \\|e\\| | ISE total | saturated ticks | exit |",
             "|---|---:|---:|---:|---:|---|"]
    for name in CONFIGS:
        s = runs[name][0]
        lines.append(f"| `{name}` | {s['rms_error_m'] * 1e3:.3f} mm | "
                     f"{s['max_abs_error_m'] * 1e3:.3f} mm | {s['ise_total']:.4g} | "
                     f"{s['saturated_ticks']} | {s['exit_reason']} |")
    return "\n".join(lines)


def main() -> int:
    logsetup.configure(level=logging.WARNING)
    IMG.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        runs = run_all(Path(tmp))
    whitworth_tracking(runs)
    ise_bars(runs)
    sensitivity(runs)
    inverted(runs)
    print(table(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
