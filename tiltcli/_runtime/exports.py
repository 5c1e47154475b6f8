"""What the ahead-of-time compiled extension (:mod:`tiltcli.sim.aot`) exports, as data.

Besides the engine itself (``fly_batch``), the extension carries the compiled functions
that commands call from Python one sample or one value at a time (the corridor's
bisections, ``tune-check`` and ``linearise`` stepping the sample step about a trim), so
that those commands never import numba either: until numba is imported,
:class:`tiltcli._runtime.jit.Deferred` calls the export instead of compiling the function.

Kinds of argument: ``"f8"``, ``"i8"``, ``"b1"`` a number, integer, boolean;
``"f8[::1]"``, ``"f8[:, ::1]"``, ... a C-contiguous array of that type and dimension; a
tuple ``("module:NamedTuple", kind, kind, ...)`` a named tuple of those fields, passed
flattened (an exported function takes numbers and arrays only). This module imports
nothing of tiltcli's: :mod:`tiltcli._runtime.jit` reads it before anything is compiled;
``tests/test_aot.py`` checks every layout against the named tuples themselves.
"""

from __future__ import annotations

from typing import Any

F1, F2, F3 = "f8[::1]", "f8[:, ::1]", "f8[:, :, ::1]"
I1 = "i8[::1]"
C1, C2 = "c16[::1]", "c16[:, ::1]"

BATCH_INPUTS: tuple[Any, ...] = (
    "tiltcli.sim.step:BatchInputs",
    *(F2, F2, F2, F2, F2, F1, F1, F1, F3, F3, F2, F2, F2, F3),
)
SCHEDULE: tuple[Any, ...] = ("tiltcli.controllers.law:ScheduleArrays", F1, F2, F1, F1)
CORRIDOR: tuple[Any, ...] = ("tiltcli.sim.summary:CorridorArrays", F1, F1, F1)
RECORDING: tuple[Any, ...] = ("tiltcli.sim.step:Recording", F3, I1, F1, F2, "i8", "i8")
RUN_STATE: tuple[Any, ...] = ("tiltcli.sim.step:RunState", F1, F1, F2, *(F1,) * 7)
COMMAND: tuple[Any, ...] = (
    "tiltcli.controllers.law:Command",
    *("f8",) * 7,
    "i8",
    "f8",
    "f8",
    "f8",
)

#: the engine: (module, function), its argument kinds (it returns nothing): the batch, the
#: law's schedule, the corridor, the recording
ENGINE: tuple[tuple[str, str], tuple[Any, ...]] = (
    ("tiltcli.sim.aot", "fly_batch"),
    (BATCH_INPUTS, SCHEDULE, CORRIDOR, RECORDING),
)

#: (module, function): (argument kinds, result type)
EXPORTS: dict[tuple[str, str], tuple[tuple[Any, ...], str]] = {
    ("tiltcli.physics.atmosphere", "density_scalar"): (("f8",), "f8"),
    ("tiltcli.physics.aero", "lift_drag_coefficients"): (("f8",) * 8, "UniTuple(f8, 2)"),
    ("tiltcli.physics.aero", "aero_forces"): ((*("f8",) * 5, F1), "UniTuple(f8, 5)"),
    ("tiltcli.controllers.law", "control_step"): (
        (F1, "f8", "f8", COMMAND, SCHEDULE, F1, F1, F1, F1, F1),
        "UniTuple(f8, 3)",
    ),
    ("tiltcli.sim.step", "start_run"): (("i8", BATCH_INPUTS, RUN_STATE), "void"),
    ("tiltcli.sim.step", "sample_step"): (
        ("i8", "i8", BATCH_INPUTS, SCHEDULE, CORRIDOR, RUN_STATE, RECORDING, "b1", F1, "f8", "f8"),
        "i8",
    ),
    # a long single run flown in parts (:func:`tiltcli.sim.aot.fly_in_parts`)
    ("tiltcli.sim.step", "fly_steps"): (
        ("i8", "i8", "i8", BATCH_INPUTS, SCHEDULE, CORRIDOR, RUN_STATE, RECORDING),
        "UniTuple(i8, 2)",
    ),
    ("tiltcli.sim.step", "finish_run"): (
        ("i8", "i8", "i8", BATCH_INPUTS, RUN_STATE, RECORDING),
        "void",
    ),
    ("tiltcli.sim.linear_model", "_response_kernel"): ((F2, F1, F1, C1, C2, C1), "void"),
    ("tiltcli.physics.dynamics", "_derivatives_batch"): ((F2, F2, F2, F2), "void"),
    ("tiltcli.physics.fused", "rk4_step"): ((F1, F1, F1, "f8", F2), "void"),
    ("tiltcli.controllers.law", "init_controller"): ((F1, F1, F1), "void"),
    ("tiltcli.sim.summary", "_fold"): ((F2, CORRIDOR, "f8", "f8"), F1),
    # the corridor's rotor power (issue 27: the plant's model, called from Python)
    ("tiltcli.physics.propulsion", "rotor_power_batch"): ((F1, F1, F1, F1, F1, F1), "void"),
}

#: compiled functions that only allocate: their Python body gives the same arrays, and is
#: called until numba is imported
PYTHON_UNTIL_NUMBA: frozenset[tuple[str, str]] = frozenset({("tiltcli.sim.step", "new_run_state")})


def flat_kinds(kinds: tuple[Any, ...]) -> list[str]:
    """The argument kinds with every named tuple replaced by its fields' kinds."""
    out: list[str] = []
    for kind in kinds:
        out.extend(flat_kinds(kind[1:]) if isinstance(kind, tuple) else [kind])
    return out


def signature(kinds: tuple[Any, ...], result: str) -> str:
    """The numba signature of the flattened export, e.g. ``"f8(f8, f8[::1])"``."""
    return f"{result}({', '.join(flat_kinds(kinds))})"
