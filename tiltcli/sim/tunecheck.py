"""``tune-check`` entries: Routh-Hurwitz stability of every gain set at every design point.

Two kinds of entry (paper section 5.10):

* ideal loops: the error dynamics of Eq. 10 for the altitude, speed and pitch loops of
  each gain set (helicopter, each scheduled design point, aeroplane), with the closed-form
  condition and how far each gain can be scaled before it is lost;
* closed loop: the sampled closed loop of the nonlinear model linearised about trim at each
  design point (:mod:`tiltcli.sim.linearise`), ``x[k+1] = Phi x[k]``, judged twice,
  independently: by the spectral radius of ``Phi`` (LAPACK eigenvalues, ``|z| < 1``) and
  by the Jury test (Ogata, *Discrete-Time Control Systems*, 2nd ed., section 4-3) of
  ``det(zI - Phi)`` computed exactly from the entries of ``Phi``
  (:mod:`tiltcli.controllers.jury`). The two can disagree; an entry is stable only when
  both say so. The continuous equivalents ``s = ln(z) / dt`` are kept for display
  (damping, time constants), not for the verdict;
* loop margins, in each closed-loop entry: every loop (altitude, speed, pitch, tilt)
  broken at its controller output at the same trim, with its gain, phase and delay
  margins (:mod:`tiltcli.sim.linear_model`). They are reported beside the
  verdict and do not change it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tiltcli.config.schema import Config, Gains
from tiltcli.controllers import jury, routh
from tiltcli.controllers.exact import to_float
from tiltcli.sim import linearise as L

LOOP_GAINS = {
    "altitude": ("kp_z", "ki_z", "kd_z"),
    "speed": ("kp_xdot", "ki_xdot", "kd_xdot"),  # the paper's x-dot loop (Table 2)
    "pitch": ("kp_theta", "ki_theta", "kd_theta"),
}


def _routh_fields(poly: Any, res: Any) -> dict[str, Any]:
    """A Routh-Hurwitz entry's polynomial, first column, sign changes and verdicts."""
    return {
        "polynomial": [float(v) for v in poly],
        "routh_first_column": [float(v) for v in res.first_column],
        "sign_changes": int(res.sign_changes),
        "stable": bool(res.stable),
        "marginal": bool(res.marginal),
    }


def _poles_entry(poles: np.ndarray) -> dict[str, Any]:
    summary = routh.poles_summary(poles)
    return {
        "poles": [[float(np.real(p)), float(np.imag(p))] for p in poles],
        "min_damping": summary["min_damping"],
        "slowest_time_constant_s": summary["slowest_time_constant_s"],
    }


def _gain_sets(config: Config) -> list[tuple[dict[str, Any], Gains]]:
    c = config.control
    sets: list[tuple[dict[str, Any], Gains]] = [
        (
            {
                "name": "helicopter",
                "mode": "helicopter",
                "tilt_deg": c.helicopter_tilt_deg,
                "speed_m_s": 0.0,
            },
            c.gains["helicopter"],
        )
    ]
    for dp in sorted(c.design_points, key=lambda d: -d.tilt_deg):
        sets.append(
            (
                {
                    "name": f"design point {dp.tilt_deg:g} deg",
                    "mode": "transition",
                    "tilt_deg": dp.tilt_deg,
                    "speed_m_s": dp.speed_m_s,
                },
                dp,
            )
        )
    sets.append(
        (
            {
                "name": "aeroplane",
                "mode": "aeroplane",
                "tilt_deg": c.aeroplane_tilt_deg,
                "speed_m_s": config.aircraft.envelope.cruise_speed_m_s,
            },
            c.gains["aeroplane"],
        )
    )
    return sets


def ideal_entries(config: Config) -> list[dict[str, Any]]:
    """Eq. 10 per loop and gain set. A loop whose gains are all zero is not flown there
    (the paper's N/A, Table 2) and is reported as such, not as unstable."""
    out = []
    for point, gains in _gain_sets(config):
        for loop, names in LOOP_GAINS.items():
            kp, ki, kd = (float(getattr(gains, n)) for n in names)
            entry: dict[str, Any] = {
                "kind": "ideal",
                "loop": loop,
                "design_point": point,
                "gains": {"kp": kp, "ki": ki, "kd": kd},
            }
            if kp == ki == kd == 0.0:
                entry.update(
                    {
                        "active": False,
                        "stable": None,
                        "marginal": None,
                        "note": "loop not flown with this gain set (paper Table 2: N/A)",
                    }
                )
                out.append(entry)
                continue
            poly = routh.ideal_loop_polynomial(loop, kp, ki, kd)
            res = routh.routh_array(poly)
            ok, condition = routh.closed_form_condition(loop, kp, ki, kd)
            entry.update(
                {
                    "active": True,
                    **_routh_fields(poly, res),
                    "closed_form": condition,
                    "closed_form_stable": bool(ok),
                    "gain_margins": routh.gain_margins(loop, kp, ki, kd),
                    **_poles_entry(np.roots(poly)),
                }
            )
            out.append(entry)
    return out


def _jury_entry(result: jury.JuryResult) -> dict[str, Any]:
    return {
        "verdict": result.verdict,
        "roots_outside_unit_circle": result.roots_outside,
        "roots_inside_unit_circle": result.roots_inside,
        "conditions": [{"condition": label, "holds": bool(ok)} for label, ok in result.conditions],
        "singular_row": result.singular_row,
        "notes": list(result.notes),
    }


def _agreement(
    result: jury.JuryResult, spectral_radius: float, eigenvalues_outside: int
) -> tuple[bool, str]:
    """Whether the spectral radius and the Jury test say the same, and a line saying so."""
    if spectral_radius == 1.0:
        radius_verdict = "on the unit circle"  # never agrees: Jury has no such verdict
    else:
        radius_verdict = "stable" if spectral_radius < 1.0 else "unstable"
    counts_agree = result.roots_outside is None or result.roots_outside == eigenvalues_outside
    if result.verdict == radius_verdict and counts_agree:
        return True, f"spectral radius and Jury test agree: {radius_verdict}"
    jury_count = "?" if result.roots_outside is None else str(result.roots_outside)
    return False, (
        f"SPECTRAL RADIUS AND JURY TEST DISAGREE: spectral radius {spectral_radius:.10g} "
        f"({radius_verdict}, {eigenvalues_outside} eigenvalue(s) with |z| > 1), Jury test "
        f"{result.verdict} ({jury_count} root(s) outside); not reported stable"
    )


def mode_states(phi: np.ndarray, names: list[str], top: int = 3) -> list[dict[str, Any]]:
    """Every mode of ``phi`` outside the unit circle, with the states it lives in: the
    ``top`` largest participation factors |v_i w_i| (right and left eigenvectors,
    normalised to sum 1), so an unstable closed loop says which loop it is."""
    if phi.size == 0:
        return []
    z, right = np.linalg.eig(phi)
    left = np.linalg.inv(right).T
    out = []
    for k in np.flatnonzero(np.abs(z) > 1.0):
        if z[k].imag < 0.0:
            continue  # a complex pair once
        part = np.abs(right[:, k] * left[:, k])
        part = part / part.sum()
        order = np.argsort(part)[::-1][:top]
        out.append(
            {
                "abs_z": float(abs(z[k])),
                "states": [names[i] for i in order],
                "participation": [float(part[i]) for i in order],
            }
        )
    return out


def closed_loop_entry(cl: L.ClosedLoop) -> dict[str, Any]:
    """One linearised closed loop: spectral radius and Jury verdicts of its ``Phi``."""
    coefficients = jury.characteristic_polynomial(cl.phi)
    result = jury.jury_test(coefficients)
    eigenvalues = np.linalg.eigvals(cl.phi)
    spectral_radius = float(np.max(np.abs(eigenvalues))) if eigenvalues.size else 0.0
    outside = int(np.sum(np.abs(eigenvalues) > 1.0))
    agree, agreement = _agreement(result, spectral_radius, outside)
    pt = cl.point
    return {
        "kind": "closed-loop",
        "loop": "closed-loop",
        "design_point": {
            "name": pt.name,
            "mode": pt.mode,
            "tilt_deg": pt.tilt_deg,
            "speed_m_s": pt.speed_m_s,
            "nominal_speed_m_s": pt.nominal_speed_m_s,
            "altitude_m": pt.altitude_m,
            "trim_pitch_deg": cl.trim.theta_deg,
        },
        "states": cl.state_names,
        "excluded_states": cl.excluded,
        "order": int(cl.phi.shape[0]),
        "stable": bool(agree and result.stable),
        "spectral_radius": spectral_radius,
        "eigenvalues_outside_unit_circle": outside,
        "jury": _jury_entry(result),
        "characteristic_polynomial_z": [to_float(c) for c in coefficients],
        "verdicts_agree": agree,
        "agreement": agreement,
        "unstable_modes": mode_states(cl.phi, cl.state_names),
        "fast_sampled_modes_abs_z": [abs(z) for z in cl.fast_modes],
        "sample_time_s": cl.dt_s,
        "notes": cl.notes,
        **_poles_entry(cl.s_poles),
    }


def margins_entry(config: Config, pt: L.DesignPoint) -> dict[str, Any]:
    """Each loop broken at its controller output at the design point's trim: the margins
    of :func:`tiltcli.sim.linear_model.loop_margins` (JSON-able, None for non-finite)."""
    from tiltcli.sim import linear_model as LM

    lm = LM.linearise(config, pt.speed_m_s, pt.tilt_deg, pt.altitude_m)
    return {
        name: {"broken_at": LM.LOOP_SIGNALS[name], **loop.margins.to_dict()}
        for name, loop in lm.loops.items()
    }


def back_design_points(config: Config, altitude_m: float) -> list[L.DesignPoint]:
    """The back-conversion's design points: every knot of the back schedule
    (``schedule.back_speed_m_s`` / ``back_tilt_deg``) above 0 m/s where steady level
    flight trims at that speed and tilt, flown with the back law (direction -1: its
    airspeed handover, its pitch attitude and least-squares thrust, the back speed gains)
    with the planned deceleration held at zero, so the trim is an equilibrium."""
    from tiltcli.physics import trim as trim_mod

    sc = config.schedule
    pts = []
    for v, tilt in zip(sc.back_speed_m_s, sc.back_tilt_deg, strict=True):
        if v <= 0.0:
            continue
        try:
            trim_mod.trim_level(config, float(v), altitude_m, float(tilt))
        except trim_mod.TrimError:
            continue
        name = f"back {v:g} m/s, tilt {tilt:g} deg"
        mode = "helicopter" if tilt >= config.control.helicopter_tilt_deg else "transition"
        if tilt <= config.control.aeroplane_tilt_deg:
            mode = "aeroplane"
        pts.append(L.DesignPoint(name, mode, float(tilt), float(v), altitude_m, None, -1.0))
    return pts


def flown_speeds(config: Config, altitude_m: float, tilts_deg: list[float]) -> list[float | None]:
    """The airspeed [m/s] of the shipped forward conversion (scenario ``transition`` at
    ``altitude_m``) where its tilt first comes down to each of ``tilts_deg`` (None where
    it never does): where the aircraft really passes each design point's tilt."""
    from tiltcli.config import load
    from tiltcli.sim.flight import fly

    _, scenario = load(None, "transition")
    assert scenario is not None
    flight = fly(config, scenario.model_copy(update={"altitude_m": altitude_m}))
    table = flight.tables[0]
    tilt, speed = table["tilt_deg"], table["airspeed_m_s"]
    out: list[float | None] = []
    for target in tilts_deg:
        below = np.flatnonzero(tilt <= target + 1e-9)
        out.append(float(speed[below[0]]) if below.size else None)
    return out


def closed_loop_entries(
    config: Config, altitude_m: float, margins: bool = True
) -> list[dict[str, Any]]:
    """The linearised sampled closed loop at every design point (with its loop margins,
    and the speed at which the flown conversion passes its tilt), then at the
    back-conversion's design points (:func:`back_design_points`; loop margins are
    computed for the forward law only, so none there)."""
    out = []
    points = L.design_points(config, altitude_m)
    flown = flown_speeds(config, altitude_m, [pt.tilt_deg for pt in points])
    for pt, flown_speed in zip(points, flown, strict=True):
        entry = closed_loop_entry(L.linearise(config, pt))
        entry["design_point"]["flown_speed_m_s"] = flown_speed
        if margins:
            entry["margins"] = margins_entry(config, pt)
        out.append(entry)
    for pt in back_design_points(config, altitude_m):
        entry = closed_loop_entry(L.linearise(config, pt))
        entry["design_point"]["direction"] = "back"
        out.append(entry)
    return out


MARGIN_KEYS = (
    "gain_margin_db",
    "gain_reduction_margin",
    "phase_margin_deg",
    "delay_margin_s",
    "gain_crossover_rad_s",
    "closed_loop_stable",
)


def margin_rows(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The margins of every closed-loop entry as flat rows: design point, tilt, speed,
    loop, then :data:`MARGIN_KEYS` (None where the loop is not flown)."""
    rows = []
    for e in entries:
        if e["kind"] != "closed-loop" or "margins" not in e:
            continue
        dp = e["design_point"]
        for loop, m in e["margins"].items():
            rows.append(
                {
                    "design_point": dp["name"],
                    "tilt_deg": dp["tilt_deg"],
                    "speed_m_s": dp["speed_m_s"],
                    "loop": loop,
                    "active": m["active"],
                    **{k: m[k] for k in MARGIN_KEYS},
                }
            )
    return rows


def summary(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """metrics.json of a tune-check run: the verdicts at a glance (tune-check.json has
    every polynomial, Routh array, Jury verdict, pole and margin)."""
    ideal = [e for e in entries if e["kind"] == "ideal" and e["active"]]
    closed = [e for e in entries if e["kind"] == "closed-loop"]
    out: dict[str, Any] = {"all_stable": bool(all_stable(entries))}
    if ideal:
        worst = min(ideal, key=lambda e: e["min_damping"])
        slowest = max(ideal, key=lambda e: e["slowest_time_constant_s"])
        out["ideal_loops_stable"] = f"{sum(e['stable'] for e in ideal)} of {len(ideal)}"
        out["least_damped_ideal_loop"] = (
            f"{worst['design_point']['name']} {worst['loop']} (zeta {worst['min_damping']:.3g})"
        )
        out["slowest_ideal_loop"] = (
            f"{slowest['design_point']['name']} {slowest['loop']} "
            f"(tau {slowest['slowest_time_constant_s']:.3g} s)"
        )
    out["closed_loop"] = {e["design_point"]["name"]: _closed_summary(e) for e in closed}
    if closed:
        worst_cl = min(closed, key=lambda e: e["min_damping"])
        out["least_damped_design_point"] = worst_cl["design_point"]["name"]
    rows = [r for r in margin_rows(entries) if r["active"] and r["phase_margin_deg"] is not None]
    if rows:
        low = min(rows, key=lambda r: r["phase_margin_deg"])
        out["smallest_phase_margin"] = (
            f"{low['design_point']} {low['loop']} ({low['phase_margin_deg']:.3g} deg)"
        )
    return out


def _closed_summary(e: dict[str, Any]) -> dict[str, Any]:
    out = {
        "spectral_radius": e["spectral_radius"],
        "margin_1_minus_spectral_radius": 1.0 - e["spectral_radius"],
        "jury": e["jury"]["verdict"],
        "roots_outside_unit_circle": e["jury"]["roots_outside_unit_circle"],
        "verdicts_agree": e["verdicts_agree"],
        "min_damping": e["min_damping"],
        "slowest_time_constant_s": e["slowest_time_constant_s"],
    }
    if "margins" in e:
        out["margins"] = {
            loop: {k: m[k] for k in ("gain_margin_db", "phase_margin_deg", "delay_margin_s")}
            for loop, m in e["margins"].items()
            if m["active"]
        }
    return out


def poly_entry(coeffs: list[float]) -> tuple[dict[str, Any], str]:
    """One polynomial given by its coefficients (highest power first)."""
    res = routh.routh_array(coeffs)
    roots = np.roots(np.asarray(coeffs, float)) if len(coeffs) > 1 else np.array([])
    entry = {
        "kind": "polynomial",
        "loop": "polynomial",
        "design_point": None,
        **_routh_fields(coeffs, res),
        "imaginary_axis_roots": int(res.imaginary_axis_roots),
        "special_cases": list(res.special_cases),
        **_poles_entry(roots),
    }
    return entry, routh.format_routh(res)


def all_stable(entries: list[dict[str, Any]]) -> bool:
    return all(e["stable"] for e in entries if e.get("stable") is not None)
