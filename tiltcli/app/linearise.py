"""``linearise`` as a library: the trimmed linear plant and its loop margins."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from tiltcli.app.config import as_config

if TYPE_CHECKING:
    from tiltcli.sim.linear_model import LinearModel


def linearise(
    config: Any = None,
    *,
    speed_m_s: float,
    tilt_deg: float,
    altitude_m: float,
) -> LinearModel:
    """Trim at (speed, tilt, altitude), the linear plant and each loop broken at its
    controller output with gain, phase and delay margins, as ``tiltcli linearise``
    (:mod:`tiltcli.sim.linear_model`). ``.to_control()`` is a python-control
    ``StateSpace``; ``.save_json`` / ``.save_mat`` export it.

    Examples
    --------
    >>> import tiltcli
    >>> lm = tiltcli.linearise(speed_m_s=0.0, tilt_deg=90.0, altitude_m=300.0)
    >>> m = lm.loops["altitude"].margins
    >>> m.closed_loop_stable, round(m.phase_margin_deg)
    (True, 80)
    >>> lm.to_control().nstates
    7
    >>> tiltcli.linearise(speed_m_s=float("nan"), tilt_deg=0.0, altitude_m=300.0)
    Traceback (most recent call last):
    ...
    ValueError: --speed-m-s must be finite and >= 0 (got nan)
    """
    from tiltcli.sim import linear_model as LM

    cfg = as_config(config)
    LM.check_condition(speed_m_s, tilt_deg, altitude_m, cfg.aircraft.tilt.max_deg)
    return LM.linearise(cfg, speed_m_s, tilt_deg, altitude_m)
