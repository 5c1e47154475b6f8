"""The estimate-against-truth figure with the filter's 3-sigma band (issue 30).

On synthetic columns written here: a truth, an estimate off it by a known error and a
known 1-sigma, so the fraction outside the band is known exactly; the band lines the rerun
view draws around the estimate error are +- 3 sigma; the figure is a PNG; nothing is drawn
for a run without an estimate.
"""

from __future__ import annotations

import base64

import numpy as np

from tiltcli.outputs import plots as EP
from tiltcli.outputs import rerun_views as RV


def _cols(n: int = 400):
    t = np.arange(n) * 0.1
    truth = 300.0 + np.sin(t)
    err = np.where(np.arange(n) % 10 == 0, 1.0, 0.1)  # every tenth sample 1 m off
    return {
        "time_s": t,
        "altitude_m": truth,
        "est_altitude_m": truth + err,
        "est_sigma_altitude_m": np.full(n, 0.2),  # band 0.6 m: the 1 m samples outside
        "gust_u_m_s": np.zeros(n),
        "est_wind_u_m_s": np.full(n, 0.5),
        "est_sigma_wind_u_m_s": np.full(n, 1.0),  # calm truth inside the 3 m band
    }


def test_outside_fraction():
    cols = _cols()
    assert EP.banded(cols) == ["altitude_m", "wind_u_m_s"]
    assert EP.outside_fraction(cols, "altitude_m") == 0.1
    assert EP.outside_fraction(cols, "wind_u_m_s") == 0.0


def test_figure_is_a_png_and_absent_without_estimates():
    plot = EP.estimate_band_plot(_cols(), "run 0")
    assert plot is not None and plot.fmt == "png"
    assert base64.b64decode(plot.content)[:8] == b"\x89PNG\r\n\x1a\n"
    assert EP.estimate_band_plot({"time_s": np.arange(3.0), "altitude_m": np.ones(3)}) is None


def test_rerun_error_series_carry_the_3_sigma_band():
    cols = _cols()
    out = RV.estimate_series(cols)
    np.testing.assert_allclose(out["est_error_altitude_m_plus_3sigma"], 0.6)
    np.testing.assert_allclose(out["est_error_altitude_m_minus_3sigma"], -0.6)
