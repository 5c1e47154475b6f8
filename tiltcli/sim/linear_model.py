"""Linear models at a flight condition: the open-loop plant and each loop broken at the
controller output, with gain, phase and delay margins (paper sections 2 and 5.10).

**Plant.** The 3-DOF equations of motion (Eq. 1-4, :mod:`tiltcli.physics.dynamics`) are
trimmed at (speed, tilt, altitude) (:mod:`tiltcli.physics.trim`) and linearised there by
central differences to the continuous model ``xdot = A x + B u``, ``y = C x + D u`` with
states ``z, u, w, theta, q, tau, tau_dot`` (SI, radians, earth axes, z down; the distance
flown ``x`` is left out: nothing depends on it), inputs ``F1, F2`` [N] and the tilt-servo
command [rad], and every state measured (``C = I``, ``D = 0``).

**Loops.** Each loop (altitude, speed, pitch, tilt) is broken at its controller output:
the desired vertical acceleration a_h, the desired forward acceleration a_x (Eq. 10, z and
x rows), the desired pitch acceleration (Eq. 10, theta row) and the tilt command (5.1).
The loop is the *sampled* one that flies: one control sample of the gain-scheduled law
(:mod:`tiltcli.controllers.law`: the PIDs of :mod:`tiltcli.controllers.pid` with their
rate filters, the feedback linearisation of Eq. 9, the allocation of Eq. 11-12) with the
gains of the design point, and ``plant_substeps`` RK4 steps of the plant with the
controls held, exactly as :func:`tiltcli.sim.step.sample_step` flies it; only the broken
signal is replaced by an injected input ``v``. Central differences about the trim give the
discrete loop ``x[k+1] = Phi x[k] + Gamma v[k]``, ``y[k] = C x[k] + D v[k]`` (plant and
controller states) and the loop transfer function ``L(z) = -(C (zI - Phi)^-1 Gamma + D)``
(negative-feedback convention: the loop closes with ``v = y``). Because the loop is
discrete, the sample-and-hold delay is in ``L`` itself: no continuous-time approximation
(and no added dt/2 of phase) is needed. As in ``tune-check``, the tilt loop holds the
design tilt (the tilt schedule is flat at the trim tilt) and the forward conversion is
active (the handover weight follows the tilt).

**Margins** are found on the frequency response of ``L`` on a dense log grid up to the
Nyquist frequency (the transfer-function route is ill-conditioned for 17 states with
poles near z = 1): ``L`` is evaluated by a compiled LU solve of ``zI - Phi`` itself at
each frequency (:class:`LoopResponse`), the crossovers are bracketed on the grid with
python-control's rule for frequency data and refined on the exact response
(:func:`crossings`). python-control's :func:`control.stability_margins` of the same
response is the tests' reference (agreement 1e-7 relative; before, it was computed with
it at run time, which cost 3.5 s of ``tune-check``'s 4.9 s in imports and spline
evaluations). The delay margin is ``PM / omega_gc`` [s]. A loop whose controller output
has no effect at this condition (the speed loop before the handover, section 7.2) is
reported as not flown. python-control is imported only by the ``to_control`` exports.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tiltcli._runtime.jit import hot
from tiltcli.config.schema import Config
from tiltcli.physics import params as P
from tiltcli.physics import trim as trim_mod

STATES = (P.Z, P.U, P.W, P.THETA, P.Q, P.TAU, P.TAU_DOT)
STATE_NAMES = ("z_m", "u_m_s", "w_m_s", "theta_rad", "q_rad_s", "tau_rad", "tau_dot_rad_s")
INPUTS = (P.F1, P.F2, P.TAU_CMD)
INPUT_NAMES = ("f1_n", "f2_n", "tilt_cmd_rad")
LOOPS = ("altitude", "speed", "pitch", "tilt")
LOOP_SIGNALS = {
    "altitude": "desired vertical acceleration a_h [m/s^2] (Eq. 10, z row)",
    "speed": "desired forward acceleration a_x [m/s^2] (Eq. 10, x row)",
    "pitch": "desired pitch acceleration [rad/s^2] (Eq. 10, theta row)",
    "tilt": "tilt command [rad] (section 5.1)",
}
MAX_ALTITUDE_M = 20000.0


@dataclass
class Margins:
    """Stability margins of one broken loop.

    Attributes
    ----------
    loop : altitude, speed, pitch or tilt
    active : False when the loop is not flown at this condition (all margins None)
    gain_margin : factor by which the loop gain can grow before the loop is lost (inf:
        never); for an unstable closed loop, python-control's margin at the phase crossover
        nearest 0 dB (below 1 when too much gain is the cause)
    gain_margin_db : the same in dB
    gain_reduction_margin : a conditionally stable loop (an integrator on a double
        integrator: altitude and pitch) is also lost when its gain falls by this factor
        (< 1; None when it has none)
    phase_margin_deg : phase margin [deg] at the gain crossover python-control picks
        (negative: the closed loop is unstable)
    delay_margin_s : the extra pure delay the loop tolerates, min over the gain
        crossovers of PM / omega_gc [s] (negative: unstable)
    gain_crossover_rad_s, phase_crossover_rad_s : the crossover frequencies [rad/s]
    closed_loop_stable : spectral radius of Phi + Gamma C / (1 - D) below 1
    """

    loop: str
    active: bool
    gain_margin: float | None = None
    gain_margin_db: float | None = None
    gain_reduction_margin: float | None = None
    phase_margin_deg: float | None = None
    delay_margin_s: float | None = None
    gain_crossover_rad_s: float | None = None
    phase_crossover_rad_s: float | None = None
    closed_loop_stable: bool | None = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {k: _jsonable(v) for k, v in self.__dict__.items()}


@dataclass
class LoopModel:
    """One loop broken at its controller output: ``x[k+1] = Phi x + Gamma v``,
    ``y = C x + D v``, sample time ``dt_s``; ``L(z) = -(C (zI - Phi)^-1 Gamma + D)``."""

    loop: str
    phi: np.ndarray
    gamma: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt_s: float
    state_names: list[str]
    margins: Margins

    def to_control(self) -> Any:
        """The loop transfer function L as a discrete ``control.StateSpace``."""
        import control

        return control.ss(self.phi, self.gamma, -self.c, -self.d, self.dt_s)


@dataclass
class LinearModel:
    """The plant linearised at a trim, and its loops.

    Examples
    --------
    >>> from tiltcli.config import load
    >>> from tiltcli.sim.linear_model import linearise
    >>> lm = linearise(load()[0], speed_m_s=0.0, tilt_deg=90.0, altitude_m=300.0)
    >>> lm.a.shape, lm.b.shape, lm.input_names
    ((7, 7), (7, 3), ('f1_n', 'f2_n', 'tilt_cmd_rad'))
    >>> lm.loops["speed"].margins.active   # no speed loop in hover (paper 7.2)
    False
    """

    speed_m_s: float
    tilt_deg: float
    altitude_m: float
    trim: trim_mod.Trim
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt_s: float
    gains: dict[str, float]
    loops: dict[str, LoopModel] = field(default_factory=dict)
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    output_names: tuple[str, ...] = STATE_NAMES
    notes: list[str] = field(default_factory=list)

    @property
    def poles(self) -> np.ndarray:
        """Open-loop poles of the plant [1/s] (eigenvalues of A)."""
        return np.linalg.eigvals(self.a)

    def to_control(self) -> Any:
        """The continuous plant as a ``control.StateSpace`` with named signals."""
        import control

        return control.ss(
            self.a,
            self.b,
            self.c,
            self.d,
            states=list(self.state_names),
            inputs=list(self.input_names),
            outputs=list(self.output_names),
        )

    def margins(self) -> dict[str, Margins]:
        return {name: lm.margins for name, lm in self.loops.items()}

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-able dict: condition, trim, matrices, poles, loops with margins."""
        tr = self.trim
        return {
            "condition": {
                "speed_m_s": self.speed_m_s,
                "tilt_deg": self.tilt_deg,
                "altitude_m": self.altitude_m,
            },
            "trim": {
                "pitch_deg": tr.theta_deg,
                "f1_n": tr.f1_n,
                "f2_n": tr.f2_n,
                "residual": tr.residual,
            },
            "gains": self.gains,
            "notes": list(self.notes),
            "plant": {
                "states": list(self.state_names),
                "inputs": list(self.input_names),
                "outputs": list(self.output_names),
                "A": self.a.tolist(),
                "B": self.b.tolist(),
                "C": self.c.tolist(),
                "D": self.d.tolist(),
                "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            },
            "loops": {
                name: {
                    "broken_at": LOOP_SIGNALS[name],
                    "sample_time_s": lm.dt_s,
                    "states": lm.state_names,
                    "Phi": lm.phi.tolist(),
                    "Gamma": lm.gamma.tolist(),
                    "C": lm.c.tolist(),
                    "D": lm.d.tolist(),
                    "margins": lm.margins.to_dict(),
                }
                for name, lm in self.loops.items()
            },
        }

    def save_json(self, path: Path) -> None:
        """Write :meth:`to_dict` as strict JSON (non-finite numbers as null)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")

    def save_mat(self, path: Path) -> None:
        """Write a MATLAB file (``scipy.io.savemat``): A, B, C, D, the trim and one struct
        per loop (Phi, Gamma, C, D, Ts and the margins; NaN for none)."""
        from scipy.io import savemat

        loops = {
            name: {
                "Phi": lm.phi,
                "Gamma": lm.gamma,
                "C": lm.c,
                "D": lm.d,
                "Ts": lm.dt_s,
                **{
                    k: (np.nan if v is None else float(v))
                    for k, v in lm.margins.to_dict().items()
                    if k not in ("loop", "note")
                },
            }
            for name, lm in self.loops.items()
        }
        savemat(
            str(path),
            {
                "A": self.a,
                "B": self.b,
                "C": self.c,
                "D": self.d,
                "states": np.array(self.state_names, dtype=object),
                "inputs": np.array(self.input_names, dtype=object),
                "speed_m_s": self.speed_m_s,
                "tilt_deg": self.tilt_deg,
                "altitude_m": self.altitude_m,
                "trim_pitch_deg": self.trim.theta_deg,
                "trim_f1_n": self.trim.f1_n,
                "trim_f2_n": self.trim.f2_n,
                "loops": loops,
            },
        )


def _jsonable(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def check_condition(
    speed_m_s: float, tilt_deg: float, altitude_m: float, tilt_max_deg: float = 90.0
) -> None:
    """Raise ``ValueError`` for a bad condition, with the line ``tiltcli linearise``
    prints (the option names are the command's); ``tilt_max_deg``: the aircraft's
    ``aircraft.tilt.max_deg`` (the back-conversion flies past vertical, to 97.5 deg)."""
    if not (math.isfinite(speed_m_s) and speed_m_s >= 0.0):
        raise ValueError(f"--speed-m-s must be finite and >= 0 (got {speed_m_s})")
    if not (math.isfinite(tilt_deg) and 0.0 <= tilt_deg <= tilt_max_deg):
        raise ValueError(
            f"--tilt-deg must be within 0-{tilt_max_deg:g} deg, the aircraft's tilt range "
            f"(got {tilt_deg})"
        )
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= MAX_ALTITUDE_M):
        raise ValueError(f"--altitude-m must be within 0-20000 m (got {altitude_m})")
    if speed_m_s == 0.0 and tilt_deg != 90.0:
        raise ValueError(f"a hover (--speed-m-s 0) trims at --tilt-deg 90 (got {tilt_deg})")


def trim_at(config: Config, speed_m_s: float, tilt_deg: float, altitude_m: float) -> Any:
    """Trim at the condition: hover (speed 0, tilt 90 deg, paper 2.5) or level flight at
    that speed and tilt (pitch and thrusts solved, Eq. 4 accelerations zero). Raises
    :class:`tiltcli.physics.trim.TrimError` when there is none, naming the speeds at
    which level flight trims at that tilt."""
    check_condition(speed_m_s, tilt_deg, altitude_m, config.aircraft.tilt.max_deg)
    if speed_m_s == 0.0:
        return trim_mod.trim_hover(config, altitude_m)
    try:
        return trim_mod.trim_level(config, speed_m_s, altitude_m, tilt_deg)
    except trim_mod.TrimError as exc:
        from tiltcli.sim.linearise import trimmable_speeds

        ranges = trimmable_speeds(config, tilt_deg, altitude_m)
        where = (
            ", ".join(f"{lo:g}-{hi:g} m/s" if hi > lo else f"{lo:g} m/s" for lo, hi in ranges)
            if ranges
            else "at no speed up to the envelope's"
        )
        raise trim_mod.TrimError(
            f"{exc}; at tilt {tilt_deg:g} deg level flight trims {where}"
        ) from None


def condition_notes(config: Config, trim: Any) -> list[str]:
    """Warnings about the trim: outside what the law flies, or on the tilt clip."""
    notes = []
    limit = config.divergence.pitch_limit_deg
    if abs(trim.theta_deg) > limit:
        notes.append(
            f"trim pitch {trim.theta_deg:.3g} deg is beyond divergence.pitch_limit_deg "
            f"({limit:g}): no run flies here, the loops are not meaningful"
        )
    tl = config.aircraft.tilt
    if trim.tilt_deg <= tl.min_deg or trim.tilt_deg >= tl.max_deg:
        notes.append(
            "the tilt command sits on its clip (aircraft.tilt.min_deg / max_deg) here: "
            "the loops are linearised with the clip inactive (small signals one way)"
        )
    return notes


def plant_matrices(config: Config, trim: Any, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Continuous A [7, 7] and B [7, 3] of Eq. 4 at ``trim`` by central differences (the
    step in each variable is ``eps * max(|value|, 1)``)."""
    from tiltcli.physics.dynamics import derivatives

    p = P.pack(config)
    x0 = trim.state.copy()
    u0 = np.zeros(P.N_INPUT)
    u0[P.F1], u0[P.F2], u0[P.TAU_CMD] = trim.f1_n, trim.f2_n, x0[P.TAU]
    a = np.empty((len(STATES), len(STATES)))
    b = np.empty((len(STATES), len(INPUTS)))
    rows = list(STATES)
    for j, s in enumerate(STATES):
        h = eps * max(abs(x0[s]), 1.0)
        fp, fm = _plus_minus(lambda x: derivatives(x, u0, p)[0, rows], x0, s, h)
        a[:, j] = (fp - fm) / (2 * h)
    for j, i in enumerate(INPUTS):
        h = eps * max(abs(u0[i]), 1.0)
        fp, fm = _plus_minus(lambda u: derivatives(x0, u, p)[0, rows], u0, i, h)
        b[:, j] = (fp - fm) / (2 * h)
    return a, b


def _plus_minus(f: Any, x0: np.ndarray, j: int, h: float) -> tuple[Any, Any]:
    """``f(x0 + h e_j), f(x0 - h e_j)``: the two sides of a central difference."""
    xp, xm = x0.copy(), x0.copy()
    xp[j] += h
    xm[j] -= h
    return f(xp), f(xm)


def scheduled_gains(config: Config, tilt_deg: float) -> dict[str, float]:
    """The gains the law flies at ``tilt_deg`` (linear between the knots of
    :func:`tiltcli.physics.params.gain_table`, held outside: paper 5.2, 7.3)."""
    knot_tilt, knot_gains = P.gain_table(config)
    tau = math.radians(tilt_deg)
    return {
        name: float(np.interp(tau, knot_tilt, knot_gains[:, g]))
        for g, name in enumerate(P.GAIN_NAMES)
    }


def linearise(
    config: Config,
    speed_m_s: float,
    tilt_deg: float,
    altitude_m: float,
    *,
    loops: tuple[str, ...] = LOOPS,
) -> LinearModel:
    """Trim at (speed, tilt, altitude), linearise the plant and each loop broken at its
    controller output, with margins (see the module docstring).

    Raises ``ValueError`` for a bad condition and ``TrimError`` when there is no trim."""
    tr = trim_at(config, speed_m_s, tilt_deg, altitude_m)
    a, b = plant_matrices(config, tr)
    n = len(STATES)
    c, d = np.eye(n), np.zeros((n, len(INPUTS)))
    gains = scheduled_gains(config, tr.tilt_deg)
    model = LinearModel(
        speed_m_s, tilt_deg, altitude_m, tr, a, b, c, d, 1.0 / config.control.rate_hz, gains
    )
    model.notes.extend(condition_notes(config, tr))
    for name in loops:
        if name not in LOOPS:
            raise ValueError(f"unknown loop {name!r} (expected one of {', '.join(LOOPS)})")
        phi, gamma, c, d, names = broken_loop(config, tr, name)
        margins = loop_margins(name, phi, gamma, c, d, model.dt_s)
        model.loops[name] = LoopModel(name, phi, gamma, c, d, model.dt_s, names, margins)
    return model


def frequency_grid(dt_s: float, n: int = 1000) -> np.ndarray:
    """Log-spaced frequencies [rad/s] from 1e-4 rad/s to just below Nyquist (pi / dt):
    they bracket the crossovers, which are then refined on the exact response (150 a
    decade found the same crossovers as 30000 points at every tune-check design point)."""
    return np.logspace(-4.0, math.log10(0.999 * math.pi / dt_s), n)


def retained_states(phi: np.ndarray, c: np.ndarray, tol: float = 1e-10) -> list[int]:
    """Indices of the states the loop output depends on: a state on which no other retained
    state and not the output depend (forward speed in hover, an inactive loop's
    integrator and filters) is set aside, iteratively. Its mode is unobservable in L and
    cannot make the loop unstable; a neutral one (z = 1) would mark every hover unstable
    (the same rule as :func:`tiltcli.sim.linearise.linearise`)."""
    return _prune(
        phi.shape[0],
        lambda j, others: abs(c[0, j]) <= tol and bool(np.all(np.abs(phi[others, j]) <= tol)),
    )


def _prune(n: int, drop: Callable[[int, list[int]], bool]) -> list[int]:
    """``range(n)`` less every ``j`` for which ``drop(j, the other kept indices)``, asked
    again after each removal until none goes."""
    keep = list(range(n))
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            if drop(j, [i for i in keep if i != j]):
                keep.remove(j)
                changed = True
    return keep


@hot
def _response_kernel(
    phi: np.ndarray, b: np.ndarray, c: np.ndarray, z: np.ndarray, work: np.ndarray, out: np.ndarray
) -> None:
    """``out[f] = c (z_f I - Phi)^-1 b`` at every ``z_f``: Gaussian elimination with
    partial pivoting (LAPACK's ``zgesv``, in loops) of ``[z_f I - Phi | b]``, then back
    substitution. ``Phi`` itself, not an orthogonally similar matrix, is solved with:
    its exact zeros and ones (the integrators) keep the slow modes near ``z = 1``
    accurate where ``z I - Phi`` is nearly singular. ``work``: complex ``(n, n + 1)``."""
    n = phi.shape[0]
    for f in range(z.shape[0]):
        for i in range(n):
            for j in range(n):
                work[i, j] = -phi[i, j]
            work[i, i] += z[f]
            work[i, n] = b[i]
        for k in range(n):
            p, big = k, abs(work[k, k])
            for i in range(k + 1, n):
                if abs(work[i, k]) > big:
                    p, big = i, abs(work[i, k])
            if p != k:
                for j in range(k, n + 1):
                    t = work[k, j]
                    work[k, j] = work[p, j]
                    work[p, j] = t
            pivot = work[k, k]
            if pivot == 0.0:
                continue
            for i in range(k + 1, n):
                m = work[i, k] / pivot
                if m != 0.0:
                    for j in range(k + 1, n + 1):
                        work[i, j] -= m * work[k, j]
        acc = 0.0j
        for k in range(n - 1, -1, -1):
            s = work[k, n]
            for j in range(k + 1, n):
                s -= work[k, j] * work[j, n]
            work[k, n] = s / work[k, k]
            acc += c[k] * work[k, n]
        out[f] = acc


def coupled_states(phi: np.ndarray, gamma: np.ndarray, c: np.ndarray) -> list[int]:
    """The states that carry the input to the output: a state the output and every other
    kept state do not read (an exactly zero entry of ``C`` and column of ``Phi``), or that
    neither the input nor any other kept state drives (a zero entry of ``Gamma`` and row of
    ``Phi``), is dropped, iteratively. ``Phi`` is then block triangular about the kept
    set, so ``C (zI - Phi)^-1 Gamma`` is exactly that of the kept block."""

    def drop(j: int, others: list[int]) -> bool:
        unread = c[0, j] == 0.0 and not np.any(phi[others, j])
        undriven = gamma[j, 0] == 0.0 and not np.any(phi[j, others])
        return bool(unread or undriven)

    return _prune(phi.shape[0], drop)


class LoopResponse:
    """``L(e^{j omega dt}) = -(C (zI - Phi)^-1 Gamma + D)`` of one broken loop at any
    frequencies [rad/s]: the states that couple input to output
    (:func:`coupled_states`), a compiled solve per frequency (:func:`_response_kernel`)."""

    def __init__(
        self, phi: np.ndarray, gamma: np.ndarray, c: np.ndarray, d: np.ndarray, dt_s: float
    ) -> None:
        keep = coupled_states(phi, gamma, c)
        self.phi = np.ascontiguousarray(phi[np.ix_(keep, keep)], float)
        self.b = np.ascontiguousarray(gamma[keep, 0], float)
        self.c = np.ascontiguousarray(c[0, keep], float)
        self.d = float(d[0, 0])
        self.dt_s = dt_s
        self.work = np.empty((len(keep), len(keep) + 1), complex)

    def __call__(self, omega: Any) -> np.ndarray:
        w = np.asarray(omega, float)
        z = np.exp(1j * w.reshape(-1) * self.dt_s)
        out = np.empty(z.shape, complex)
        _response_kernel(self.phi, self.b, self.c, z, self.work, out)
        return (-out - self.d).reshape(w.shape)


def loop_response(
    phi: np.ndarray, gamma: np.ndarray, c: np.ndarray, d: np.ndarray, dt_s: float, omega: Any
) -> np.ndarray:
    """``L(e^{j omega dt}) = -(C (zI - Phi)^-1 Gamma + D)`` at every frequency of ``omega``
    [rad/s] (complex, the shape of ``omega``; :class:`LoopResponse`)."""
    return LoopResponse(phi, gamma, c, d, dt_s)(omega)


def _bracketed_roots(f: Any, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Roots of ``f`` (vectorised over the brackets ``[lo, hi]``, each with a sign
    change) by the Illinois variant of regula falsi (superlinear, and the bracket is
    kept), to ``2e-12 + 4 eps |w|`` (scipy's brentq tolerance)."""
    a, b = lo.astype(float), hi.astype(float)
    if a.size == 0:
        return a
    fa, fb = f(a), f(b)
    tol = 2e-12 + 4.0 * np.finfo(float).eps * np.abs(b)
    done = (fa == 0.0) | (fb == 0.0)
    root = np.where(fa == 0.0, a, b)
    for _ in range(100):
        if np.all(done):
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            c = b - fb * (b - a) / (fb - fa)
        c = np.where(
            np.isfinite(c) & (c > np.minimum(a, b)) & (c < np.maximum(a, b)), c, 0.5 * (a + b)
        )
        fc = f(c)
        step = np.abs(c - b)
        flip = np.sign(fc) != np.sign(fb)
        a, fa = np.where(flip, b, a), np.where(flip, fb, 0.5 * fa)
        b, fb = c, fc
        new = ~done & ((step <= tol) | (fc == 0.0) | (np.abs(b - a) <= tol))
        root = np.where(new, c, root)
        done = done | new
    return np.where(done, root, b)


def crossings(
    response: Any, omega: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Phase crossovers (``L`` on the negative real axis) and gain crossovers
    (``|L| = 1``) of ``L`` sampled as ``values`` on ``omega``, each refined on the exact
    response ``response(w)``; the rule of python-control's frequency-data margins
    (``control.stability_margins`` of an FRD): a phase crossover is a sign change of
    ``angle(-L)`` where ``Re L <= 0``. Returns ``(w_180, L(w_180), w_c, L(w_c))``."""

    def arg(w: np.ndarray) -> np.ndarray:
        return np.angle(-response(w))

    def mod(w: np.ndarray) -> np.ndarray:
        return np.abs(response(w)) - 1.0

    i = np.where(np.diff(np.sign(np.angle(-values))))[0]
    i = i[np.real(values[i]) <= 0]
    w_180 = _bracketed_roots(arg, omega[i], omega[i + 1])
    i = np.where(np.diff(np.sign(np.abs(values) - 1.0)))[0]
    w_c = _bracketed_roots(mod, omega[i], omega[i + 1])
    return w_180, response(w_180), w_c, response(w_c)


def loop_margins(
    loop: str, phi: np.ndarray, gamma: np.ndarray, c: np.ndarray, d: np.ndarray, dt_s: float
) -> Margins:
    """Gain, phase and delay margins of ``L(z) = -(C (zI - Phi)^-1 Gamma + D)`` from its
    frequency response (:func:`crossings`; python-control's ``stability_margins`` is the
    test's reference, see the module)."""
    omega = frequency_grid(dt_s)
    response = LoopResponse(phi, gamma, c, d, dt_s)
    values = response(omega)
    mag = np.abs(values)
    if not np.all(np.isfinite(mag)) or float(np.max(mag)) < 1e-9:
        return Margins(loop, False, note="not flown here: the loop's output has no effect")
    keep = retained_states(phi, c)
    closed = (phi + gamma @ c / (1.0 - float(d[0, 0])))[np.ix_(keep, keep)]
    stable = bool(np.max(np.abs(np.linalg.eigvals(closed))) < 1.0)
    wpcs, l_180, wgcs, l_c = crossings(response, omega, values)
    with np.errstate(divide="ignore"):
        gms = 1.0 / np.abs(l_180)
    pms = np.remainder(np.angle(l_c, deg=True), 360.0) - 180.0
    # python-control's own choice (returnall=False): the crossings nearest 0 dB / 0 deg
    gm, wpc = math.inf, math.nan
    if len(gms) and not np.all(np.isinf(gms)):
        i = int(np.argmin(np.abs(np.log(gms))))
        gm, wpc = float(gms[i]), float(wpcs[i])
    pm, wgc = math.inf, math.nan
    if len(pms):
        i = int(np.argmin(np.abs(pms)))
        pm, wgc = float(pms[i]), float(wgcs[i])
    lower = [float(g) for g in gms if g < 1.0]
    upper = [(float(g), float(w)) for g, w in zip(gms, wpcs, strict=True) if g > 1.0]
    if stable:  # the increase margin; a conditionally stable loop also has a reduction one
        gm, wpc = min(upper) if upper else (math.inf, math.nan)
    delays = [math.radians(m) / w for m, w in zip(pms, wgcs, strict=True) if w > 0]
    return Margins(
        loop,
        True,
        float(gm),
        20.0 * math.log10(gm) if 0.0 < gm < math.inf else math.inf,
        max(lower) if (stable and lower) else None,
        float(pm),
        float(min(delays)) if delays else math.inf,
        float(wgc),
        float(wpc),
        stable,
    )


# --- the sampled law with one loop broken -------------------------------------------------
# the controller states: those of the closed loop tune-check linearises
from tiltcli.sim.linearise import CTRL_NAMES, CTRL_STATES  # noqa: E402


def _ctrl_states() -> tuple[int, ...]:
    return CTRL_STATES


@dataclass
class _Setup:
    """What one sample of the law needs at a trim: parameters, tables, the command."""

    p: np.ndarray
    sched: Any
    cmd: Any
    x_trim: np.ndarray
    cs0: np.ndarray


def _setup(config: Config, trim: Any) -> _Setup:
    """The law at ``trim`` as ``tune-check`` flies it (:func:`tiltcli.sim.linearise.
    closed_loop_map`): the forward conversion active, the tilt schedule flat at the trim
    tilt, the references at the trim, the controller initialised as a run starts."""
    from tiltcli.controllers import law

    p = P.pack(config)
    # the tilt-command clip (law.tilt_loop) is a saturation: at hover and in aeroplane
    # mode the trim sits on it, and a linearisation takes saturations as inactive
    p[P.TAU_MIN], p[P.TAU_MAX] = -math.pi, math.pi
    tau0 = float(trim.state[P.TAU])
    knot_tilt, knot_gains = P.gain_table(config)
    sched = law.ScheduleArrays(knot_tilt, knot_gains, np.array([0.0, 1.0]), np.array([tau0, tau0]))
    st = trim.state
    cmd = law.Command(
        float(-st[P.Z]),
        float(st[P.THETA]),
        float(st[P.U]),
        1.0,
        1.0,
        p[P.F1_MAX],
        p[P.F2_MAX],
        0,
        0.0,
    )
    cs0 = np.zeros(law.N_CS)
    law.init_controller(cs0, st.copy(), p)
    cs0[law.CS_VREF] = st[P.U]
    return _Setup(p, sched, cmd, st.copy(), cs0)


def law_sample(
    s: _Setup, meas: np.ndarray, cs: np.ndarray, controls: np.ndarray, broken: str, v: float
) -> float:
    """One sample of :func:`tiltcli.controllers.law.control_step` itself, with the output of
    loop ``broken`` replaced by ``v`` downstream ("" breaks nothing: the law as it flies;
    the break point is the law's own, ``Command.broken_loop``). Writes F1, F2 and the tilt
    command into ``controls``, updates ``cs``; returns that loop's own output (NaN when
    nothing is broken)."""
    from tiltcli.controllers import law, layout

    cmd = s.cmd._replace(broken_loop=layout.LOOP_CODES[broken], broken_value=float(v))
    diag, gains = np.zeros(law.N_DIAG), np.zeros(P.N_GAIN)
    airspeed = math.hypot(meas[P.U], meas[P.W])
    law.control_step(meas, airspeed, math.nan, cmd, s.sched, cs, s.p, gains, controls, diag)
    return float(diag[layout.LOOP_OUTPUT[broken]]) if broken else math.nan


def _sample_map(s: _Setup, broken: str) -> Any:
    """``(vec, v) -> (next vec, y)``: one control sample of plant and controller states
    (law, then ``plant_substeps`` RK4 steps with the controls held: the sample step)."""
    from tiltcli.physics.fused import rk4_step

    ctrl = list(_ctrl_states())
    plant = list(STATES)
    n_plant = len(plant)
    n_sub = int(s.p[P.SUBSTEPS])
    h_sub = s.p[P.DT_CTRL] / n_sub
    work = np.zeros((5, P.N_STATE))

    def step(vec: np.ndarray, v: float) -> tuple[np.ndarray, float]:
        state = s.x_trim.copy()
        state[plant] = vec[:n_plant]
        cs = s.cs0.copy()
        cs[ctrl] = vec[n_plant:]
        controls = np.zeros(P.N_INPUT)
        y = law_sample(s, state, cs, controls, broken, v)
        for _ in range(n_sub):
            rk4_step(state, controls, s.p, h_sub, work)
        return np.concatenate([state[plant], cs[ctrl]]), y

    x0 = np.concatenate([s.x_trim[plant], s.cs0[ctrl]])
    return step, x0


def broken_loop(
    config: Config, trim: Any, loop: str, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Phi, Gamma, C, D of the sampled loop broken at ``loop``'s controller output, about
    ``trim`` (central differences, steps ``eps * max(|value|, 1)``); and the state names."""
    s = _setup(config, trim)
    step, x0 = _sample_map(s, loop)
    v0 = step(x0, 0.0)[1]  # the loop's own output at trim (computed before v is used)
    n = len(x0)
    phi, gamma = np.empty((n, n)), np.empty((n, 1))
    c, d = np.empty((1, n)), np.empty((1, 1))
    for j in range(n):
        h = eps * max(abs(x0[j]), 1.0)
        (fp, yp), (fm, ym) = _plus_minus(lambda x: step(x, v0), x0, j, h)
        phi[:, j], c[0, j] = (fp - fm) / (2 * h), (yp - ym) / (2 * h)
    h = eps * max(abs(v0), 1.0)
    (fp, yp), (fm, ym) = step(x0, v0 + h), step(x0, v0 - h)
    gamma[:, 0], d[0, 0] = (fp - fm) / (2 * h), (yp - ym) / (2 * h)
    return phi, gamma, c, d, [*STATE_NAMES, *CTRL_NAMES]
