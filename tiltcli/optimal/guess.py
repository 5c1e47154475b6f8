"""The initial guess: the closed-loop run of the same config (NOTES-ECOSYSTEM "CasADi
3.7-3.8": warm-started from it the solve takes the fewest iterations)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tiltcli.config.schema import Config
from tiltcli.optimal import problem as OP


def closed_loop_guess(
    config: Config, direction: str, hold_s: float, altitude_m: float = 300.0
) -> dict[str, Any] | None:
    """The simulator's conversion of ``config`` (the shipped scenario of ``direction``)
    cut into the problem's phases at the metric's events; None when that run does not
    reach the end (the solve then starts from the trim held)."""
    from tiltcli.config.loader import load
    from tiltcli.sim.flight import fly

    name = "transition" if direction == "forward" else "back-transition"
    scenario = load(None, scenario=name)[1].model_copy(update={"altitude_m": altitude_m})
    flight = fly(config, scenario)
    tb = flight.tables[0]
    t = np.asarray(tb["time_s"], float)
    tilt = np.radians(np.asarray(tb["tilt_deg"], float))
    origin = scenario.transition_start_s
    band = OP.TILT_BAND_RAD
    if direction == "forward":
        left = np.flatnonzero(np.abs(tilt - math.pi / 2) > band)
        if left.size == 0:
            return None
        t_left = t[left[0]]
        reached = np.flatnonzero((t >= t_left) & (tilt <= band))
        if reached.size == 0:
            return None
        t_end = t[reached[0]]
        pre = min(max(t_left - origin, 0.06), OP.PRE_MAX_S * 0.99)
        main = t_end - t_left
        phases = {
            "pre": (0.0, pre),
            "main": (pre, 0.9 * main),
            "finish": (pre + 0.9 * main, 0.1 * main),
            "hold": (pre + main, hold_s),
        }
        # the closed loop's clock: pre on the problem's clock ends at t_left
        shift = [(0.0, origin), (pre, t_left)]
    else:
        hover = np.flatnonzero(
            (t >= origin)
            & (np.asarray(tb["airspeed_m_s"]) < OP.HOVER_SPEED_M_S)
            & (np.abs(tilt - math.pi / 2) <= band)
        )
        if hover.size == 0:
            return None
        t_end = t[hover[0]]
        main = t_end - origin
        phases = {
            "main": (0.0, 0.9 * main),
            "finish": (0.9 * main, 0.1 * main),
            "hold": (main, hold_s),
        }
        shift = [(0.0, origin)]
    cmd = np.radians(np.asarray(tb["tilt_cmd_deg"], float))
    rate = np.gradient(cmd, t)
    columns = np.column_stack(
        (
            np.asarray(tb["altitude_m"], float) - altitude_m,
            tb["u_m_s"],
            tb["w_m_s"],
            np.radians(tb["pitch_deg"]),
            np.radians(tb["pitch_rate_deg_s"]),
            tilt,
            np.radians(tb["tilt_rate_deg_s"]),
            cmd,
        )
    )
    controls = np.column_stack((tb["f1_n"], tb["f2_n"], rate))

    def to_sim_time(tp: np.ndarray) -> np.ndarray:
        out = tp + origin
        for start, sim_t in shift:
            out = np.where(tp >= start, tp - start + sim_t, out)
        return out

    def sample(tp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ts = to_sim_time(np.asarray(tp, float))
        xs = np.column_stack([np.interp(ts, t, columns[:, i]) for i in range(OP.NX)])
        us = np.column_stack([np.interp(ts, t, controls[:, i]) for i in range(OP.NU)])
        return xs, us

    return {"phases": phases, "sample": sample, "metrics": flight.metrics}
