"""The parameter vector's layout is declared once, by ``Kernel`` marks in the schema
(issue 26.2): these tests hold the marks, the indices and ``pack`` to each other and to
the config, independently of how ``pack`` walks the schema."""

from __future__ import annotations

import math

import numpy as np

from tiltcli._runtime import cache
from tiltcli.config import load
from tiltcli.config.schema import Kernel
from tiltcli.physics import params as P


def test_every_name_has_one_index_and_pack_fills_the_vector():
    config, _ = load()
    p = P.pack(config)
    assert p.shape == (P.N_PARAM,) and p.dtype == np.float64
    assert len(set(P.PARAM_NAMES)) == P.N_PARAM
    assert sorted(P.INDEX.values()) == list(range(P.N_PARAM))
    for name, index in P.INDEX.items():
        assert getattr(P, name) == index  # the module constant numba reads
    assert np.all(np.isfinite(p))


def test_packed_values_are_the_config_values_in_si():
    config, _ = load()
    a, c = config.aircraft, config.control
    p = P.pack(config)
    assert p[P.MASS] == a.mass_kg
    assert p[P.INC_W] == math.radians(a.wing.incidence_deg)
    assert p[P.TAU_RATE_MAX] == math.radians(a.tilt.rate_max_deg_s)
    assert p[P.S_W] == a.wing.span_m**2 / a.wing.aspect_ratio
    assert p[P.F1_MAX] + p[P.F2_MAX] == np.float64(a.max_thrust_total_n)
    assert p[P.DT_CTRL] == 1.0 / c.rate_hz
    assert p[P.N_WING] == a.propulsion.wing_engines
    assert p[P.ROTOR_AREA] == math.pi * a.propulsion.rotor_diameter_m**2 / 4.0
    assert p[P.EXP_STALL_W] == math.exp(
        a.wing.stall_sharpness_per_rad * math.radians(a.wing.alpha_stall_deg)
    )


def test_choices_pack_as_flags():
    base, _ = load()
    other, _ = load(
        None,
        overrides=[
            'model.lever_arms="linear"',
            'model.angle_of_attack="zero-flight-path"',
            'control.structure="paper"',
            'model.power_limit="off"',
        ],
    )
    p0, p1 = P.pack(base), P.pack(other)
    for name in ("LINEAR_ARMS", "PAPER_AOA", "STRUCTURE"):
        assert (p0[P.INDEX[name]], p1[P.INDEX[name]]) == (0.0, 1.0), name
    assert (p0[P.POWER_ON], p1[P.POWER_ON]) == (1.0, 0.0)


def test_every_mark_reaches_its_field_and_every_field_read_is_marked():
    config, _ = load()
    marked = 0
    for path, mark in P.FIELDS:
        assert isinstance(mark, Kernel)
        value = config
        for key in path:
            value = getattr(value, key)
        assert isinstance(value, (int, float, str)), path
        marked += 1
    assert marked + len(P.DERIVED) == P.N_PARAM


def test_the_layout_is_part_of_the_compiled_cache_key():
    """The indices come from the schema's order: compiled code built from another schema
    must not be loaded (the cache is keyed on the hashed packages)."""
    assert "config" in cache.COMPILED and "physics" in cache.COMPILED
