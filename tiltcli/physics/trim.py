"""Trim solvers: hover, level aeroplane flight, steady level flight with free tilt.

A trim is a state and thrust pair at which the accelerations of Eq. 4 vanish:
udot = wdot = qdot = 0 (level, unaccelerated, no pitch acceleration), tilt steady.

The hover, level and zero-pitch-speed trims are cached on disk (:func:`cached`), next to
the compiled code (:func:`tiltcli._runtime.cache.side_cache_dir`): a command whose trims
were solved before imports neither scipy nor the residual's compiled code. The key is a
SHA-256 of tiltcli's version, the hash of its compiled sources (this module included),
the trim's kind and arguments and the whole resolved config, so any change to what a
trim depends on misses the cache. Files are written atomically (a temporary file
renamed); one that cannot be read or does not hold its own key and a valid value is
ignored and the trim solved (and written) again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from tiltcli._runtime.cache import package_hash, side_cache_dir
from tiltcli._runtime.state import memo
from tiltcli._version import __version__
from tiltcli.config.schema import Config
from tiltcli.physics import params as P
from tiltcli.physics.dynamics import derivatives
from tiltcli.physics.propulsion import lever_arms


class TrimError(RuntimeError):
    """No trim found (the residual stayed above tolerance)."""


@dataclass(frozen=True)
class Trim:
    state: np.ndarray  # [8], earth axes
    f1_n: float
    f2_n: float
    residual: float  # max |udot|, |wdot| [m/s^2], |qdot| [rad/s^2]

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.state[P.THETA])

    @property
    def tilt_deg(self) -> float:
        return math.degrees(self.state[P.TAU])

    @property
    def speed_m_s(self) -> float:
        return float(self.state[P.U])


CACHE_KIND = "trims"
"""Sub-directory name of the trim cache (:func:`tiltcli._runtime.cache.side_cache_dir`)."""

T = TypeVar("T", "Trim", float)
TRIM_MEMO = "trim"
"""The name of the trims' in-memory memo (:func:`tiltcli._runtime.state.memo`, bounded)."""


def cache_key(kind: str, config: Config, args: tuple[float, ...]) -> str:
    """SHA-256 (hex) of everything a trim depends on: tiltcli's version and compiled
    sources, the trim's kind and arguments, and the whole config."""
    h = hashlib.sha256()
    for part in (__version__, package_hash(), kind, repr(tuple(map(float, args)))):
        h.update(part.encode())
        h.update(b"\0")
    h.update(config.model_dump_json().encode())
    return h.hexdigest()


def _encode(value: Trim | float) -> dict[str, Any]:
    if isinstance(value, Trim):
        return {
            "state": [float(v) for v in value.state],
            "f1_n": float(value.f1_n),
            "f2_n": float(value.f2_n),
            "residual": float(value.residual),
        }
    return {"value": float(value)}


def _decode(data: dict[str, Any], like: type) -> Any:
    """The value of a cache entry, or raise (KeyError, TypeError, ValueError); an entry
    that records a failed solve raises its :class:`TrimError` again."""
    if "error" in data:
        raise TrimError(str(data["error"]))
    if like is float:
        out = float(data["value"])
        if not math.isfinite(out):
            raise ValueError("not finite")
        return out
    state = np.array(data["state"], dtype=float)
    scalars = [float(data[k]) for k in ("f1_n", "f2_n", "residual")]
    if state.shape != (P.N_STATE,) or not np.all(np.isfinite(state)):
        raise ValueError("bad state")
    if not all(math.isfinite(v) for v in scalars):
        raise ValueError("not finite")
    return Trim(state, *scalars)


def _read(path: Path, key: str) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    value = data.get("value")
    return value if isinstance(value, dict) else None


def _write(path: Path, key: str, value: dict[str, Any]) -> None:
    """Write atomically (a temporary file in the same directory, renamed); a cache that
    cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump({"key": key, "value": value}, fh)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass


def cached(
    kind: str, config: Config, args: tuple[float, ...], like: type, solve: Callable[[], T]
) -> T:
    """The trim ``solve()`` from the cache (memory, then disk), or solved and stored.

    ``like`` is the result's type (:class:`Trim` or float). A :class:`TrimError` of the
    solve is stored too (the solve is deterministic) and raised again on a hit. An entry
    that does not decode is solved again and overwritten."""
    key = cache_key(kind, config, args)
    directory = side_cache_dir(CACHE_KIND)
    path = None if directory is None else directory / f"{key}.json"
    cache = memo(TRIM_MEMO)
    for data in (cache.get(key), None if path is None else _read(path, key)):
        if data is None:
            continue
        try:
            value = _decode(data, like)
        except (KeyError, TypeError, ValueError):
            continue
        cache.put(key, data)
        return value
    error: TrimError | None = None
    try:
        value = solve()
        data = _encode(value)
    except TrimError as exc:
        error = exc
        data = {"error": str(exc)}
    cache.put(key, data)
    if path is not None:
        _write(path, key, data)
    if error is not None:
        raise error
    return value


def _state(altitude_m: float, speed_m_s: float, theta: float, tau: float) -> np.ndarray:
    s = np.zeros(P.N_STATE)
    s[P.Z], s[P.U], s[P.THETA], s[P.TAU] = -altitude_m, speed_m_s, theta, tau
    return s


def _accel(p: np.ndarray, state: np.ndarray, f1: float, f2: float) -> np.ndarray:
    u = np.zeros(P.N_INPUT)
    u[P.F1], u[P.F2], u[P.TAU_CMD] = f1, f2, state[P.TAU]
    d = derivatives(state, u, p)[0]
    return np.array([d[P.U], d[P.W], d[P.Q]])


def trim_hover(config: Config, altitude_m: float) -> Trim:
    """Hover at tilt 90 deg, pitch 0: F1 + F2 = W and F1 g = F2 h (paper 2.5); cached
    (:func:`cached`)."""
    return cached("hover", config, (altitude_m,), Trim, lambda: _trim_hover(config, altitude_m))


def _trim_hover(config: Config, altitude_m: float) -> Trim:
    p = P.pack(config)
    state = _state(altitude_m, 0.0, 0.0, math.pi / 2)
    g, h = lever_arms(math.pi / 2, p)
    w = config.aircraft.weight_n
    f1, f2 = w * h / (g + h), w * g / (g + h)
    return Trim(state, f1, f2, float(np.max(np.abs(_accel(p, state, f1, f2)))))


def _solve(fun, x0: np.ndarray, what: str, tol: float = 1e-8) -> np.ndarray:
    from scipy.optimize import least_squares

    with np.errstate(all="ignore"):  # a hopeless trim (mass 1e-300) fails by its residual
        sol = least_squares(fun, x0, xtol=1e-14, ftol=1e-14, gtol=1e-14, method="lm")
    if not np.all(np.isfinite(sol.x)) or np.max(np.abs(sol.fun)) > tol:
        raise TrimError(f"no {what} trim (residual {np.max(np.abs(sol.fun)):.3g})")
    return np.asarray(sol.x)


def trim_level(config: Config, speed_m_s: float, altitude_m: float, tilt_deg: float = 0.0) -> Trim:
    """Level unaccelerated flight at ``speed_m_s`` and fixed tilt: solve pitch, F1, F2;
    cached (:func:`cached`)."""
    args = (speed_m_s, altitude_m, tilt_deg)
    return cached("level", config, args, Trim, lambda: _trim_level(config, *args))


def _trim_level(config: Config, speed_m_s: float, altitude_m: float, tilt_deg: float) -> Trim:
    tau = math.radians(tilt_deg)
    return _trim_from(
        config,
        lambda x: _state(altitude_m, speed_m_s, x[0], tau),
        [(0.0, 0.1, 0.05)],
        f"level flight at {speed_m_s} m/s",
    )


def _trim_from(
    config: Config,
    state_of: Callable[[np.ndarray], np.ndarray],
    starts: list[tuple[float, float, float]],
    what: str,
    accept: Callable[[np.ndarray], bool] | None = None,
    failure: str | None = None,
) -> Trim:
    """Level flight: Eq. 4's u, w and q rows (q weighted 10) zero for ``x = (the free
    angle, F1 / W, F2 / W)``, ``state_of(x)`` the state. Solved from each start in turn
    until a solution passes ``accept``; then ``TrimError(failure)``, or the solver's own
    error when ``failure`` is None."""
    p = P.pack(config)
    w = config.aircraft.weight_n
    scale = np.array([1.0, 1.0, 10.0])

    def res(x: np.ndarray) -> np.ndarray:
        return _accel(p, state_of(x), x[1] * w, x[2] * w) * scale

    error = TrimError(f"no {what} trim")
    for start in starts:
        try:
            x = _solve(res, np.array(start), what)
        except TrimError as exc:
            error = exc
            continue
        if accept is None or accept(x):
            state = state_of(x)
            residual = float(np.max(np.abs(_accel(p, state, x[1] * w, x[2] * w))))
            return Trim(state, x[1] * w, x[2] * w, residual)
    raise error if failure is None else TrimError(failure)


def trim_free_tilt(
    config: Config, speed_m_s: float, altitude_m: float, pitch_deg: float = 0.0
) -> Trim:
    """Steady level flight at ``speed_m_s`` with pitch fixed: solve tilt, F1, F2; cached
    (:func:`cached`)."""
    args = (speed_m_s, altitude_m, pitch_deg)
    return cached("free-tilt", config, args, Trim, lambda: _trim_free_tilt(config, *args))


def _trim_free_tilt(config: Config, speed_m_s: float, altitude_m: float, pitch_deg: float) -> Trim:
    theta = math.radians(pitch_deg)
    # start from the tilt that points the thrust along the required force
    starts = [(float(t), 0.6, 0.3) for t in np.radians([85.0, 60.0, 30.0, 10.0, 2.0])]
    return _trim_from(
        config,
        lambda x: _state(altitude_m, speed_m_s, theta, x[0]),
        starts,
        f"free-tilt at {speed_m_s} m/s",
        lambda x: bool(0.0 <= x[0] <= math.pi / 2 + 1e-9 and x[1] >= 0 and x[2] >= 0),
        f"no free-tilt trim at {speed_m_s} m/s with tilt in 0-90 deg and thrust >= 0",
    )


def zero_pitch_trim_speed(config: Config, altitude_m: float) -> float:
    """Aeroplane-mode speed [m/s] at which level flight trims with pitch 0 (the paper's
    single trim point, section 4.5): the end speed of the conversion; cached
    (:func:`cached`)."""
    return cached(
        "zero-pitch-speed", config, (altitude_m,), float, lambda: _zero_pitch(config, altitude_m)
    )


def _zero_pitch(config: Config, altitude_m: float) -> float:
    from scipy.optimize import brentq

    def f(v: float) -> float:
        return _trim_level(config, v, altitude_m, 0.0).theta_deg

    v_lo, v_hi = 20.0, 2.0 * config.aircraft.envelope.cruise_speed_m_s
    grid = np.linspace(v_lo, v_hi, 25)
    vals = []
    for v in grid:
        try:
            vals.append(f(float(v)))
        except TrimError:
            vals.append(np.nan)
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
        if np.isfinite(fa) and np.isfinite(fb) and fa * fb <= 0:
            return float(brentq(f, a, b, xtol=1e-6))
    raise TrimError("no aeroplane trim with zero pitch between 20 m/s and twice the cruise speed")
