"""The calibration report in words and a table, and the figure of the ground before and after."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .run import Calibration


def _fmt(value: float, unit: str) -> str:
    if unit == "m":
        return f"{value * 100:+.2f} cm" if abs(value) < 1 else f"{value:.3f} m"
    if unit == "s":
        return f"{value * 1000:+.1f} ms"
    if unit == "deg":
        return f"{value:+.3f} deg"
    return f"{value:.4f}"


def _abs(value: float, unit: str) -> str:
    return {"m": f"{value:.4f} m", "s": f"{value * 1000:.1f} ms", "deg": f"{value:.3f} deg"}.get(unit, f"{value:.5f}")


def format_calibration(cal: Calibration) -> str:
    """A table: each parameter, its prior and new value, the change, its 1-sigma and what became of it."""
    head = f"{'parameter':24s} {'recorded':>13s} {'calibrated':>13s} {'change':>13s} {'1-sigma':>11s}  verdict"
    lines = [head, "-" * len(head)]
    for p in cal.parameters:
        if p.observable:
            verdict = "observable"
        elif p.value == p.prior:
            verdict = "not observable: recorded value kept"
        else:
            verdict = "weakly observable: moved only along what the survey sees"
        sig = _fmt(p.sigma, p.unit).lstrip("+") if p.unit else f"{p.sigma:.4f}"
        lines.append(f"{p.name:24s} {_abs(p.prior, p.unit):>13s} {_abs(p.value, p.unit):>13s} "
                     f"{_fmt(p.change, p.unit) if p.unit else f'{p.change:+.4f}':>13s} {sig:>11s}  {verdict}")
    seen = len(cal.observable)
    lines.append("")
    lines.append(f"{seen} of {len(cal.parameters)} parameters observable in this survey "
                 f"(3 sigma within their tolerance: 1 cm, 0.2 deg, 5 ms; 5 cm for the antenna).")
    lines += [f"- {n}" for n in cal.notes]
    if seen == 0:
        moved = [p.name for p in cal.parameters if p.value != p.prior]
        lines.append("- The survey has too little excitation to pin any parameter (drive turns, stop and go, past walls "
                     "and posts): " + ("nothing was changed." if not moved else
                                       f"only {', '.join(moved)} moved, along what the survey sees."))
    return "\n".join(lines)


def write_figure(path: Path, before: np.ndarray, after: np.ndarray, title: str) -> Path:
    """The inclined laser's returns in base_link (height against the position across the car),
    through the recorded and the calibrated mount: a wrong height lifts the ground off 0, a wrong
    roll tilts it; the calibrated rig lays it flat at 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...export.atomic import atomic_path

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, q, label in ((axes[0], before, "recorded rig"), (axes[1], after, "calibrated rig")):
        near = np.abs(q[:, 2]) < 0.2
        ax.hexbin(q[near, 1], q[near, 2], gridsize=(80, 40), extent=(-5, 5, -0.2, 0.2), bins="log", cmap="viridis",
                  mincnt=1)
        ax.axhline(0.0, color="w", lw=0.8)
        med = float(np.median(q[near, 2])) if near.any() else float("nan")
        ax.set_title(f"{label}: ground at {med * 100:+.1f} cm")
        ax.set_xlabel("across the car, y in base_link (m)")
    axes[0].set_ylabel("height in base_link (m): level ground is 0")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)
