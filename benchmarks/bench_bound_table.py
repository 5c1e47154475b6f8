"""The forward closed loop against ``tiltcli optimize``'s bound at each tilt-rate limit
(issue 29; not a test).

    PYTHONPATH=. python benchmarks/bench_bound_table.py [--rates 4,6,8,10,12]
        [--save bounds.json] [--cached bounds.json]

For each tilt-rate limit (``aircraft.tilt.rate_max_deg_s``) it flies the shipped forward
conversion (``transition_time_s``) and solves the minimum-time conversion of the same
config at its default limits and mesh (:func:`tiltcli.optimal.problem.solve`,
warm-started from that closed-loop run, as ``tiltcli optimize`` does; no refinement, no
re-flight), and prints closed-loop time, bound, ratio (target: at most 1.03) and the
claims the closed loop failed (at 4-6 deg/s the paper's 14 s cannot be met at all).
``--save`` writes the bounds solved (with the config hash and the time) to a JSON file;
``--cached`` reads them from one instead of solving, and the table then says "cached"
with the time they were solved, and refuses a file whose plant hash differs from the
config flown. The plant hash (:func:`plant_hash`) covers what the bound is solved from
(aircraft, model, corridor, divergence), not the law's ``control`` and ``schedule``
tables, so a change of the law does not discard the bounds.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import time
from pathlib import Path

from tiltcli.app.config import load_config
from tiltcli.app.simulate import simulate


def plant_hash(config) -> str:
    """SHA-256 (12 hex digits) of the parts of ``config`` the bound is solved from: the
    resolved config without its ``control``, ``schedule`` and ``estimation`` tables (the
    law's, which :func:`tiltcli.optimal.problem.Limits.defaults` does not read; the law
    enters only through the warm start)."""
    import hashlib

    data = config.model_dump(mode="json")
    for law_table in ("control", "schedule", "estimation"):
        data.pop(law_table, None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:12]


def _bound(cfg) -> tuple[float, bool, float]:
    """(bound [s], converged, solve wall time [s]) of the forward problem of ``cfg``."""
    from tiltcli.optimal import guess as OG
    from tiltcli.optimal import problem as OP

    t0 = time.perf_counter()
    guess = OG.closed_loop_guess(cfg, "forward", 3.0)
    lim = OP.Limits.defaults(cfg, "forward")
    sol = OP.solve(OP.Problem(cfg, "forward", lim, OP.Mesh.default("forward")), guess)
    return float(sol.bound_s), bool(sol.converged), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="4,6,8,10,12", help="tilt-rate limits [deg/s]")
    ap.add_argument("--save", type=Path, help="write the bounds solved to this JSON file")
    ap.add_argument("--cached", type=Path, help="read the bounds from this JSON file")
    args = ap.parse_args()
    cached = json.loads(args.cached.read_text()) if args.cached else None
    rows, saved = [], {}
    for rate in (float(r) for r in args.rates.split(",")):
        setup = load_config(None, [f"aircraft.tilt.rate_max_deg_s={rate}"], scenario="transition")
        run = simulate("transition", setup)
        flown = run.metrics["transition_time_s"]
        failed = ",".join(sorted({c["metric"] for c in run.claims if not c["pass"]})) or "ok"
        key, chash = f"{rate:g}", plant_hash(setup.config)
        if cached is not None:
            entry = cached["bounds"][key]
            if entry.get("plant_hash") != chash:
                raise SystemExit(f"--cached: the bound at {key} deg/s is of another plant")
            bound, converged = entry["bound_s"], entry["converged"]
            source = f"cached, solved {cached['solved_utc']}"
        else:
            bound, converged, wall = _bound(setup.config)
            saved[key] = {"bound_s": bound, "converged": converged, "plant_hash": chash}
            source = f"solved live, {wall:.0f} s"
        rows.append((rate, flown, bound, converged, failed, source))
        print(f"  {rate:g} deg/s done ({source})", flush=True)
    print()
    print("tilt rate  closed loop  bound      ratio   bound source; claims failed")
    print("[deg/s]    [s]          [s]")
    for rate, flown, bound, converged, failed, source in rows:
        ratio = flown / bound if flown is not None else float("nan")
        mark = "" if converged else " (NOT CONVERGED)"
        within = "<= 1.03" if ratio <= 1.03 else "> 1.03"
        print(
            f"{rate:<10g} {flown:<12.2f} {bound:<10.4g} {ratio:<7.4f} {within}; "
            f"{source}{mark}; claims: {failed}"
        )
    if args.save and saved:
        now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        args.save.write_text(json.dumps({"solved_utc": now, "bounds": saved}, indent=1))


if __name__ == "__main__":
    main()
