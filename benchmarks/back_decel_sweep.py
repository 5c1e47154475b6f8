"""Back-conversion deceleration study (issue 15): a study script, not a test.

    python benchmarks/back_decel_sweep.py OUT_DIR [--ukf]

Flies the shipped back-conversion (aeroplane trim, 70.4 m/s, 300 m, to hover) for a
planned deceleration ``control.back_deceleration_m_s2`` of 0.5 .. 3.0 m/s^2 (the
wing-borne deceleration is min(its default, the planned one)), and writes to OUT_DIR
(created; it must not exist or be empty) ``back_decel_sweep.csv``, ``back_decel_sweep.png``
(time to hover, altitude deviation and peak thrust against the deceleration) and prints
a Markdown table: time to hover, altitude deviation, pitch range, peak thrust of each
group over its limit, saturation time, largest thrust step, which claims of
``sim/claims.py`` BACK_CONVERSION_CLAIMS fail, and the fastest deceleration that keeps
every claim but the 40 s hover time (and every claim). ``--ukf`` also flies the default
configuration with the UKF fed from noisy sensors and prints each metric beside the
truth-fed one with the relative difference (issue 15: within 10 %).

Why a script and not a ``tiltcli sweep`` option: the study is a one-off design check of
one config key; a CLI option would need its own validation, run-directory and exit-code
contract for a question the ``--set control.back_deceleration_m_s2=...`` flag of
``simulate transition --direction back`` already answers run by run.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from tiltcli.config import load
from tiltcli.sim import claims as CL
from tiltcli.sim.flight import fly

DECELS = np.round(np.arange(0.5, 3.01, 0.25), 2)
KEYS = (
    "time_to_hover_s",
    "max_altitude_deviation_m",
    "min_pitch_deg",
    "max_pitch_deg",
    "peak_f1_ratio",
    "peak_f2_ratio",
    "f1_saturated_s",
    "f2_saturated_s",
    "max_thrust_step_ratio",
    "final_airspeed_m_s",
)


def _with_decel(cfg: Any, decel: float) -> Any:
    c = cfg.control
    update = {
        "back_deceleration_m_s2": float(decel),
        "back_wingborne_deceleration_m_s2": min(c.back_wingborne_deceleration_m_s2, decel),
    }
    return cfg.model_copy(update={"control": c.model_copy(update=update)})


def _row(decel: float, metrics: dict[str, Any]) -> dict[str, Any]:
    rows = CL.judge(metrics, "transition", "back")
    failed = [r["metric"] for r in rows if not r["pass"]]
    row = {"decel_m_s2": decel, "status": metrics["status"]}
    row.update({k: metrics.get(k) for k in KEYS})
    row["failed_claims"] = " ".join(failed) or "-"
    row["all_claims"] = not failed and metrics["status"] == "ok"
    row["all_but_hover_time"] = metrics["status"] == "ok" and set(failed) <= {"time_to_hover_s"}
    return row


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if math.isfinite(v) else "-"
    return "-" if v is None else str(v)


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.array([r["decel_m_s2"] for r in rows])

    def col(k: str) -> np.ndarray:
        return np.array([np.nan if r[k] is None else r[k] for r in rows], float)

    fig, ax = plt.subplots(3, 1, figsize=(6.5, 8.0), sharex=True)
    ax[0].plot(d, col("time_to_hover_s"), "o-")
    ax[0].axhline(CL.BACK_HOVER_TIME_S, color="r", ls="--", lw=1, label="claim: 40 s")
    ax[0].set_ylabel("time to hover [s]")
    ax[1].plot(d, col("max_altitude_deviation_m"), "o-")
    ax[1].axhline(CL.BACK_ALTITUDE_LIMIT_M, color="r", ls="--", lw=1, label="claim: 5 m")
    ax[1].set_ylabel("altitude deviation [m]")
    ax[2].plot(d, col("peak_f1_ratio"), "o-", label="F1 / F1 max")
    ax[2].plot(d, col("peak_f2_ratio"), "s-", label="F2 / F2 max")
    ax[2].axhline(1.0, color="r", ls="--", lw=1, label="limit")
    ax[2].set_ylabel("peak thrust / limit")
    ax[2].set_xlabel("planned deceleration control.back_deceleration_m_s2 [m/s^2]")
    for a in ax:
        a.grid(True, lw=0.5)
        a.legend(fontsize=8)
    fig.suptitle("Back-conversion from 70.4 m/s, 300 m: planned deceleration sweep")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ukf(cfg: Any, scenario: Any) -> None:
    truth = fly(cfg, scenario).metrics
    est = fly(cfg, scenario, estimator="ukf", sensor_seed=0).metrics
    print("\n| metric | truth-fed | UKF | relative difference |")
    print("|---|---|---|---|")
    for k in KEYS:
        a, b = truth.get(k), est.get(k)
        rel = abs(b - a) / abs(a) if a and b is not None and a != 0 else float("nan")
        print(f"| {k} | {_fmt(a)} | {_fmt(b)} | {_fmt(rel)} |")
    rows = CL.judge(est, "transition", "back")
    print("UKF run claims failing:", [r["metric"] for r in rows if not r["pass"]] or "none")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--ukf", action="store_true")
    args = ap.parse_args()
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        print(f"error: {args.out} exists and is not an empty directory", file=sys.stderr)
        return 2
    cfg, scenario = load(scenario="back-transition")
    rows = [_row(float(d), fly(_with_decel(cfg, float(d)), scenario).metrics) for d in DECELS]
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "back_decel_sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _plot(rows, args.out / "back_decel_sweep.png")
    cols = ["decel_m_s2", *KEYS[:6], "max_thrust_step_ratio", "failed_claims"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    for key, what in (("all_but_hover_time", "every claim but the 40 s"), ("all_claims", "every")):
        ok = [r["decel_m_s2"] for r in rows if r[key]]
        best = min((r for r in rows if r[key]), key=lambda r: r["time_to_hover_s"], default=None)
        print(
            f"fastest deceleration keeping {what} claim(s): {max(ok) if ok else 'none'} m/s^2"
            + (
                f"; quickest hover {best['time_to_hover_s']:.1f} s at {best['decel_m_s2']} m/s^2"
                if best
                else ""
            )
        )
    if args.ukf:
        _ukf(cfg, scenario)
    return 0


if __name__ == "__main__":
    sys.exit(main())
