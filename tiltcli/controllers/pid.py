"""PID with derivative on measurement, derivative filtering, anti-windup, output limits.

The paper's autonomously stable error dynamics (Eq. 10) are realised digitally as

    a_d = K_P e + I - K_D r_f,     I <- I + K_I e dt   (e = reference - measurement)

with r_f the first-order filtered measured rate (derivative on measurement: a step in
the reference never kicks the derivative). The integral is accumulated as K_I e dt, so
changing gains in flight (gain scheduling) leaves the output continuous (bumpless).
Anti-windup is conditional integration: the integrator freezes while the output is
clipped and the error would drive it further into the limit; it is also clamped.
"""

from __future__ import annotations

from tiltcli._runtime.jit import hot


@hot
def filter_rate(rate_filtered: float, rate: float, dt: float, time_constant: float) -> float:
    """One step of the first-order low-pass rate filter (backward Euler)."""
    return rate_filtered + (rate - rate_filtered) * dt / (time_constant + dt)


@hot
def pid_update(
    integral: float,
    kp: float,
    ki: float,
    kd: float,
    error: float,
    rate_filtered: float,
    dt: float,
    output_limit: float,
    integral_limit: float,
    integrate: float,
) -> tuple[float, float]:
    """One PID sample. Returns (output, new integral).

    ``integrate`` scales the integration (0 freezes it, 1 is normal): the supervisor
    uses it to keep an inactive loop's integrator from winding up.
    """
    raw = kp * error + integral - kd * rate_filtered
    new_integral = integral + integrate * ki * error * dt
    saturating = abs(raw) >= output_limit and raw * error > 0.0
    if saturating:
        new_integral = integral
    new_integral = min(max(new_integral, -integral_limit), integral_limit)
    out = kp * error + new_integral - kd * rate_filtered
    return min(max(out, -output_limit), output_limit), new_integral


class PID:
    """Stateful wrapper around :func:`pid_update` for use outside the engine.

    >>> pid = PID(kp=0.07, ki=0.003, kd=0.7, dt=0.01)
    >>> round(pid.step(error=1.0, rate=0.0), 6)
    0.07003
    """

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        dt: float,
        output_limit: float = float("inf"),
        integral_limit: float = float("inf"),
        rate_filter_s: float = 0.0,
    ):
        self.kp, self.ki, self.kd, self.dt = kp, ki, kd, dt
        self.output_limit, self.integral_limit, self.rate_filter_s = (
            output_limit,
            integral_limit,
            rate_filter_s,
        )
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.rate_filtered = 0.0

    def step(self, error: float, rate: float) -> float:
        """Advance one sample with tracking error ``error`` and measured rate ``rate``."""
        self.rate_filtered = filter_rate(self.rate_filtered, rate, self.dt, self.rate_filter_s)
        out, self.integral = pid_update(
            self.integral,
            self.kp,
            self.ki,
            self.kd,
            error,
            self.rate_filtered,
            self.dt,
            self.output_limit,
            self.integral_limit,
            1.0,
        )
        return out
