"""Engine and start-up benchmark: prints its figures (not a test).

    python benchmarks/bench_engine.py

Compile time is excluded (one warm-up call); figures are medians of repeated calls.

The anchor (issue #16): :func:`minimal_flight`, a minimal numba model written for the
comparison: a 3-DOF longitudinal rigid body (x, z, u, w, theta, q) with linear lift,
quadratic drag and a pitch-damping moment, ISA density at every stage, RK4, and two PID
loops (altitude on thrust, pitch on the thrust moment) at 100 Hz, 60 s, every sample
recorded (time, state, commands). It is timed in the same run as one 60 s conversion of
the engine on one thread (``NUMBA_NUM_THREADS=1`` to compare like with like).

For information (not the target): :func:`minimal_aero_flight`, the same minimal model
with the paper model's aerodynamics (tiltcli's Eq. 1, two stall-blended surfaces) in
place of its linear lift and quadratic drag, called plainly at every RK4 stage.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time

import numpy as np
from _timing import median_s
from numba import njit

import tiltcli.physics.fused as FUSED
from tiltcli._runtime import jit
from tiltcli.config import load
from tiltcli.physics.params import pack
from tiltcli.sim import scenarios as S


@njit(cache=True)
def _minimal_derivatives(s: np.ndarray, thrust: float, moment: float, out: np.ndarray) -> None:
    mass, iyy, area, cla, cd0, k_ind = 12000.0, 156000.0, 56.3, 5.3, 0.02, 0.03
    rho = 1.225 * math.exp(s[1] / 8500.0)  # density at the stage altitude -z
    v2 = s[2] * s[2] + s[3] * s[3]
    gamma = math.atan2(-s[3], s[2]) if v2 > 1e-9 else 0.0
    alpha = s[4] - gamma
    qbar = 0.5 * rho * v2
    cl = 0.3 + cla * alpha
    lift, drag = qbar * area * cl, qbar * area * (cd0 + k_ind * cl * cl)
    sg, cg = math.sin(gamma), math.cos(gamma)
    out[0], out[1] = s[2], s[3]
    out[2] = (-drag * cg - lift * sg + thrust * math.cos(s[4])) / mass
    out[3] = (-lift * cg + drag * sg - thrust * math.sin(s[4])) / mass + 9.80665
    out[4] = s[5]
    out[5] = (moment - 2.0e5 * s[5] - 1.0e5 * alpha) / iyy


@njit(cache=True)
def minimal_flight(n_steps: int, dt: float, out: np.ndarray) -> float:
    """The anchor model (see the module doc): ``n_steps`` samples of ``dt`` into ``out``
    [n_steps + 1, 10]; returns the final altitude [m]. Loops: speed on thrust (PI),
    altitude on the pitch reference (PD), pitch on the moment (PID); a 10 m altitude step
    at 5 s."""
    s = np.zeros(6)
    s[1], s[2], s[4] = -300.0, 80.0, 0.047
    k = np.zeros((5, 6))
    i_speed = i_pitch = 0.0
    e_alt_prev = e_pitch_prev = 0.0
    for n in range(n_steps + 1):
        t = n * dt
        alt_ref = 300.0 + (10.0 if t > 5.0 else 0.0)
        e_speed = 80.0 - s[2]
        i_speed += e_speed * dt
        thrust = min(max(6000.0 + 3000.0 * e_speed + 300.0 * i_speed, 0.0), 1.5e5)
        e_alt = alt_ref - (-s[1])
        pitch_ref = 0.047 + min(max(0.004 * e_alt + 0.01 * (e_alt - e_alt_prev) / dt, -0.1), 0.1)
        e_pitch = pitch_ref - s[4]
        i_pitch += e_pitch * dt
        moment = 4.0e6 * e_pitch + 1.0e5 * i_pitch + 1.5e6 * (e_pitch - e_pitch_prev) / dt
        e_alt_prev, e_pitch_prev = e_alt, e_pitch
        out[n, 0] = t
        out[n, 1:7] = s
        out[n, 7], out[n, 8], out[n, 9] = thrust, moment, alt_ref
        if n == n_steps:
            break
        k1, k2, k3, k4, tmp = k[0], k[1], k[2], k[3], k[4]
        _minimal_derivatives(s, thrust, moment, k1)
        for i in range(6):
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        _minimal_derivatives(tmp, thrust, moment, k2)
        for i in range(6):
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        _minimal_derivatives(tmp, thrust, moment, k3)
        for i in range(6):
            tmp[i] = s[i] + dt * k3[i]
        _minimal_derivatives(tmp, thrust, moment, k4)
        for i in range(6):
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return -s[1]


@njit(cache=True)
def _minimal_aero_derivatives(
    s: np.ndarray, thrust: float, moment: float, p: np.ndarray, out: np.ndarray
) -> None:
    """:func:`_minimal_derivatives` with the paper model's aerodynamics in place of its
    linear lift and quadratic drag: tiltcli's Eq. 1 (two stall-blended surfaces, the tail's
    downwash and pitch damping, :func:`tiltcli.physics.fused.aero_forces_rho`)."""
    mass, iyy = 12000.0, 156000.0
    rho = 1.225 * math.exp(s[1] / 8500.0)
    fx, fz, m_aero, _, _ = FUSED.aero_forces_rho(s[4], s[5], s[2], s[3], rho, p)
    out[0], out[1] = s[2], s[3]
    out[2] = (fx + thrust * math.cos(s[4])) / mass
    out[3] = (fz - thrust * math.sin(s[4])) / mass + 9.80665
    out[4] = s[5]
    out[5] = (moment + m_aero - 2.0e5 * s[5]) / iyy


@njit(cache=True)
def minimal_aero_flight(n_steps: int, dt: float, p: np.ndarray, out: np.ndarray) -> float:
    """:func:`minimal_flight` on :func:`_minimal_aero_derivatives` (same loops, same
    recording): the second anchor, the minimal model with the same aerodynamics. Written
    out, not shared with :func:`minimal_flight` through a function argument: numba then
    cannot cache either, and the anchor must stay the plain model it was measured as."""
    s = np.zeros(6)
    s[1], s[2], s[4] = -300.0, 80.0, 0.047
    k = np.zeros((5, 6))
    i_speed = i_pitch = 0.0
    e_alt_prev = e_pitch_prev = 0.0
    for n in range(n_steps + 1):
        t = n * dt
        alt_ref = 300.0 + (10.0 if t > 5.0 else 0.0)
        e_speed = 80.0 - s[2]
        i_speed += e_speed * dt
        thrust = min(max(6000.0 + 3000.0 * e_speed + 300.0 * i_speed, 0.0), 1.5e5)
        e_alt = alt_ref - (-s[1])
        pitch_ref = 0.047 + min(max(0.004 * e_alt + 0.01 * (e_alt - e_alt_prev) / dt, -0.1), 0.1)
        e_pitch = pitch_ref - s[4]
        i_pitch += e_pitch * dt
        moment = 4.0e6 * e_pitch + 1.0e5 * i_pitch + 1.5e6 * (e_pitch - e_pitch_prev) / dt
        e_alt_prev, e_pitch_prev = e_alt, e_pitch
        out[n, 0] = t
        out[n, 1:7] = s
        out[n, 7], out[n, 8], out[n, 9] = thrust, moment, alt_ref
        if n == n_steps:
            break
        k1, k2, k3, k4, tmp = k[0], k[1], k[2], k[3], k[4]
        _minimal_aero_derivatives(s, thrust, moment, p, k1)
        for i in range(6):
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        _minimal_aero_derivatives(tmp, thrust, moment, p, k2)
        for i in range(6):
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        _minimal_aero_derivatives(tmp, thrust, moment, p, k3)
        for i in range(6):
            tmp[i] = s[i] + dt * k3[i]
        _minimal_aero_derivatives(tmp, thrust, moment, p, k4)
        for i in range(6):
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return -s[1]


def engine_against_minimal(config, batch, repeat: int = 41) -> None:
    """One 60 s conversion through the engine (the compiled call only) against the
    minimal model, interleaved, in the same run. Wall time and the process's CPU time
    (``time.process_time``: on a shared machine the time the process was not scheduled
    is left out, so its minimum is the steadier figure) are both printed."""
    from tiltcli.sim import engine as E
    from tiltcli.sim import summary as SM

    rate = config.control.rate_hz
    out = np.empty((batch.n_steps + 1, 10))
    inputs, sched = batch.inputs(), S.law_schedule(config, batch)
    corr = SM.corridor_arrays(None)

    buffer = S.new_recording(batch).out  # the table's memory reused, as the minimal's

    def engine() -> None:
        E.run_batch(inputs, sched, corr, S.new_recording(batch, 1, buffer))

    def minimal() -> None:
        minimal_flight(batch.n_steps, 1.0 / rate, out)

    p_aero = pack(config)

    def minimal_aero() -> None:
        minimal_aero_flight(batch.n_steps, 1.0 / rate, p_aero, out)

    jit.activate()  # the aero anchor calls tiltcli's compiled Eq. 1 from numba
    engine(), minimal(), minimal_aero()  # compile or load
    wall: dict[str, list[float]] = {"engine": [], "minimal": [], "aero": []}
    cpu: dict[str, list[float]] = {"engine": [], "minimal": [], "aero": []}
    for _ in range(repeat):
        for name, fn in (("engine", engine), ("minimal", minimal), ("aero", minimal_aero)):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    e, m = statistics.median(wall["engine"]), statistics.median(wall["minimal"])
    ce, cm = min(cpu["engine"]), min(cpu["minimal"])
    alt = minimal_flight(batch.n_steps, 1.0 / rate, out)
    print(
        f"one 60 s conversion, engine call only: {e * 1e3:.2f} ms "
        f"(min {min(wall['engine']) * 1e3:.2f}); "
        f"minimal numba 3-DOF + RK4 + PID at {rate:.0f} Hz: {m * 1e3:.2f} ms "
        f"(min {min(wall['minimal']) * 1e3:.2f}); ratio {e / m:.2f} "
        f"(of the minima {min(wall['engine']) / min(wall['minimal']):.2f}; target <= 2); "
        f"minimal model's final altitude {alt:.1f} m"
    )
    print(
        f"  process CPU time, min of {repeat}: engine {ce * 1e3:.2f} ms, "
        f"minimal {cm * 1e3:.2f} ms, ratio {ce / cm:.2f} (target <= 2)"
    )
    ca = min(cpu["aero"])
    alt_aero = minimal_aero_flight(batch.n_steps, 1.0 / rate, p_aero, out)
    print(
        f"  information, not the target: the minimal model with the paper model's Eq. 1 "
        f"(two stall-blended surfaces): CPU {ca * 1e3:.2f} ms; engine / it {ce / ca:.2f}; "
        f"its final altitude {alt_aero:.1f} m"
    )


def power_limit_on_against_off(repeat: int = 41) -> None:
    """One 60 s conversion with ``model.power_limit = "on"`` against "off", interleaved in
    the same run (issue 27: the limit should cost at most 10 %). Both record each group's
    shaft power (two inflow solves a sample); "on" adds the power-limited thrust (one
    inverse solve a sample) and its use in the allocation and the plant."""
    from tiltcli.sim import engine as E
    from tiltcli.sim import summary as SM

    corr = SM.corridor_arrays(None)
    runs = {}
    for mode in ("on", "off"):
        cfg, scn = load(
            scenario="transition",
            overrides=["scenario.duration_s=60.0", f'model.power_limit="{mode}"'],
        )
        batch = S.build_batch(cfg, scn)
        inputs, sched = batch.inputs(), S.law_schedule(cfg, batch)
        buffer = S.new_recording(batch).out

        def fly(inputs=inputs, sched=sched, batch=batch, buffer=buffer) -> None:
            E.run_batch(inputs, sched, corr, S.new_recording(batch, 1, buffer))

        runs[mode] = fly
    for fly in runs.values():
        fly()  # compile or load
    wall: dict[str, list[float]] = {"on": [], "off": []}
    cpu: dict[str, list[float]] = {"on": [], "off": []}
    for _ in range(repeat):
        for mode, fly in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fly()
            wall[mode].append(time.perf_counter() - t0)
            cpu[mode].append(time.process_time() - c0)
    on, off = statistics.median(wall["on"]), statistics.median(wall["off"])
    c_on, c_off = min(cpu["on"]), min(cpu["off"])
    print(
        f"power limit, one 60 s conversion, engine call only: on {on * 1e3:.2f} ms, "
        f"off {off * 1e3:.2f} ms (medians of {repeat}), ratio {on / off:.3f}; "
        f"process CPU min: on {c_on * 1e3:.2f} ms, off {c_off * 1e3:.2f} ms, "
        f"ratio {c_on / c_off:.3f} (target <= 1.10)"
    )


def main() -> None:
    config, scenario = load(scenario="transition", overrides=["scenario.duration_s=60.0"])
    batch = S.build_batch(config, scenario)
    engine_against_minimal(config, batch)
    power_limit_on_against_off()
    t_one = median_s(lambda: S.run(config, batch))
    print(
        f"one 60 s transition at {config.control.rate_hz:.0f} Hz control (RK4), S.run: "
        f"{t_one * 1e3:.2f} ms "
        f"(target <= 10 ms)"
    )
    n = 100
    big = S.transition_batch(config, scenario, n_runs=n)
    t_many = median_s(lambda: S.run(config, big, record_every=10), repeat=3)
    print(
        f"{n} transitions in one batch (recording every 10th sample): {t_many * 1e3:.1f} ms "
        f"= {t_many / n * 1e3:.2f} ms per run"
    )
    from tiltcli.sim.sweep import tilt_rate_sweep

    rates = np.linspace(2.0, 20.0, 25)
    t_sweep = median_s(lambda: tilt_rate_sweep(config, scenario, rates), repeat=3)
    print(
        f"tilt-rate sweep, 25 rates x 60 s in one engine call: "
        f"{t_sweep * 1e3:.0f} ms (target < 1 s)"
    )
    cfg_h, scn_h = load(scenario="helicopter")
    b_h = S.build_batch(cfg_h, scn_h)
    t_step = median_s(lambda: S.run(cfg_h, b_h))
    print(f"helicopter step batch (2 runs x 120 s): {t_step * 1e3:.2f} ms")
    helps = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "tiltcli", "--help"], check=True, capture_output=True)
        helps.append(time.perf_counter() - t0)
    print(
        f"tiltcli --help: median {statistics.median(helps) * 1e3:.0f} ms over 5 (target < 300 ms)"
    )
    assert np.isfinite(t_one)


if __name__ == "__main__":
    main()
