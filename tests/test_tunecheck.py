"""tune-check: the paper's gains pass, K_I > K_D K_P fails with exit 1, bad input exits 2,
the linearised closed loop is judged by its spectral radius and, independently, by the
Jury test of det(zI - Phi), and it predicts the nonlinear small-perturbation response."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from _jury_matrices import defective_matrix  # the helper module lives next to this file
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.config import load
from tiltcli.controllers.jury import characteristic_polynomial, jury_test
from tiltcli.sim import linearise as L
from tiltcli.sim import tunecheck as T

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def invoke(*args: str):
    return runner.invoke(app, ["tune-check", *args], prog_name="tiltcli", env=ENV)


def test_paper_gains_pass_ideal_loops():
    res = invoke("--ideal-only", "--format", "json")
    assert res.exit_code == 0, res.stdout
    entries = json.loads(res.stdout)
    active = [e for e in entries if e["active"]]
    assert len(active) == 11  # 4 gain sets x 3 loops, minus helicopter speed (Table 2: N/A)
    assert all(e["stable"] and e["closed_form_stable"] for e in active)
    for e in active:  # Routh verdict agrees with numpy.roots
        assert e["stable"] == bool(np.all(np.roots(e["polynomial"]).real < 0))


def test_shipped_schedule_closed_loop_is_stable_by_both_verdicts():
    res = invoke("--format", "json")
    assert res.exit_code == 0
    closed = [e for e in json.loads(res.stdout) if e["kind"] == "closed-loop"]
    forward = [e for e in closed if e["design_point"].get("direction") != "back"]
    assert [e["design_point"]["mode"] for e in forward] == [
        "helicopter",
        "transition",
        "transition",
        "aeroplane",
    ]
    back = [e["design_point"] for e in closed if e["design_point"].get("direction") == "back"]
    assert len(back) >= 4 and max(d["tilt_deg"] for d in back) > 90.0  # issue 15
    for e in closed:
        assert e["stable"] and e["verdicts_agree"]
        assert e["spectral_radius"] < 1.0 and e["eigenvalues_outside_unit_circle"] == 0
        assert e["jury"]["verdict"] == "stable"
        assert e["jury"]["roots_outside_unit_circle"] == 0
        assert e["jury"]["roots_inside_unit_circle"] == e["order"] == len(e["states"])
        assert all(c["holds"] for c in e["jury"]["conditions"])
        assert len(e["jury"]["conditions"]) == e["order"] + 1  # Ogata 4-3: n + 1 conditions
        assert len(e["characteristic_polynomial_z"]) == e["order"] + 1
        for key in (
            "loop",
            "design_point",
            "poles",
            "min_damping",
            "slowest_time_constant_s",
            "agreement",
            "sample_time_s",
        ):
            assert key in e
        for removed in ("polynomial", "routh_first_column", "sign_changes"):
            assert removed not in e


def test_characteristic_polynomial_of_the_shipped_closed_loops():
    """det(zI - Phi) from the matrix agrees with numpy.poly of its eigenvalues (these are
    well separated enough for that), and its roots are the eigenvalues of Phi."""
    config, _ = load()
    for pt in L.design_points(config, 300.0):
        cl = L.linearise(config, pt)
        exact = np.array([float(c) for c in characteristic_polynomial(cl.phi)])
        eig = np.linalg.eigvals(cl.phi)
        assert np.allclose(exact, np.real(np.poly(eig)), rtol=1e-8, atol=1e-10), pt.name
        assert np.max(np.abs(np.polyval(exact, eig))) < 1e-10


def test_deliberately_unstable_closed_loop_is_called_unstable_by_both():
    """Phi of the 30 deg design point with its slowest real eigenvalue moved from
    1 - 1.2e-3 to 1 + 1e-4 (the eigenvector basis kept): both verdicts say unstable,
    one root outside."""
    config, _ = load()
    pt = next(p for p in L.design_points(config, 300.0) if p.tilt_deg == 30.0)
    cl = L.linearise(config, pt)
    zs, vecs = np.linalg.eig(cl.phi)
    k = int(np.argmax(np.where(np.abs(zs.imag) == 0.0, np.abs(zs), -1.0)))
    moved = zs.copy()
    moved[k] = 1.0 + 1e-4
    phi = np.real(vecs @ np.diag(moved) @ np.linalg.inv(vecs))
    entry = T.closed_loop_entry(dataclasses.replace(cl, phi=phi))
    assert not entry["stable"] and entry["verdicts_agree"]
    assert entry["spectral_radius"] == pytest.approx(1.0 + 1e-4, abs=1e-9)
    assert entry["eigenvalues_outside_unit_circle"] == 1
    assert entry["jury"]["verdict"] == "unstable"
    assert entry["jury"]["roots_outside_unit_circle"] == 1


def test_disagreeing_verdicts_are_never_stable():
    """A closed loop whose eigenvalues are ill-conditioned (an exactly stored, exactly
    stable matrix with a 6-fold defective eigenvalue at 1 - 2^-10, tests/test_jury.py):
    LAPACK's spectral radius exceeds 1, the exact Jury test says stable. The entry says
    so loudly and is not stable; an inconclusive Jury test never agrees either."""
    config, _ = load()
    cl = L.linearise(config, L.design_points(config, 300.0)[0])
    entry = T.closed_loop_entry(dataclasses.replace(cl, phi=defective_matrix(0)))
    assert entry["jury"]["verdict"] == "stable" and entry["spectral_radius"] > 1.0
    assert not entry["verdicts_agree"] and not entry["stable"]
    assert "DISAGREE" in entry["agreement"]
    agree, text = T._agreement(jury_test([1.0, 0.0, 1.0]), 0.99, 0)  # roots +-j
    assert not agree and "inconclusive" in text


def test_disagreement_is_printed_loudly_and_exits_1(monkeypatch: pytest.MonkeyPatch):
    """The aeroplane point's Phi replaced by the defective matrix: the table must not call
    it stable, must say DISAGREE, and the command exits 1."""
    linearise = L.linearise

    def replaced(config, pt, *args, **kwargs):
        cl = linearise(config, pt, *args, **kwargs)
        return dataclasses.replace(cl, phi=defective_matrix(1)) if pt.mode == "aeroplane" else cl

    monkeypatch.setattr(L, "linearise", replaced)
    res = invoke()
    assert res.exit_code == 1
    closed_table = res.stdout[res.stdout.index("linearised closed loop") :]
    row = next(line for line in closed_table.splitlines() if line.startswith("aeroplane "))
    assert row.split()[5] == "DISAGREE"  # the verdict column (the Jury test says stable)
    assert "aeroplane: SPECTRAL RADIUS AND JURY TEST DISAGREE" in " ".join(res.stdout.split())


def test_ki_above_kd_kp_fails_with_exit_1(tmp_path: Path):
    gains = tmp_path / "gains.toml"
    gains.write_text(
        "[control.gains.helicopter]\nkp_z = 0.07\nki_z = 0.1\nkd_z = 0.7\n"
    )  # 0.1 > 0.049
    res = invoke("--gains", str(gains), "--ideal-only", "--format", "json")
    assert res.exit_code == 1
    bad = [e for e in json.loads(res.stdout) if e["active"] and not e["stable"]]
    assert len(bad) == 1 and bad[0]["loop"] == "altitude" and bad[0]["sign_changes"] == 2
    assert bad[0]["design_point"]["name"] == "helicopter"


def test_paper_model_aeroplane_point_is_flagged_unstable():
    """With the zero flight-path assumption the aeroplane-mode altitude loop through pitch
    loses the flight-path damping and the linearised loop has RHP roots (the limit cycle
    seen in the --model paper transition)."""
    res = invoke("--set", 'model.angle_of_attack="zero-flight-path"', "--format", "json")
    assert res.exit_code == 1
    closed = {
        e["design_point"]["mode"]: e for e in json.loads(res.stdout) if e["kind"] == "closed-loop"
    }
    aeroplane = closed["aeroplane"]
    assert not aeroplane["stable"] and aeroplane["verdicts_agree"]
    assert aeroplane["spectral_radius"] > 1.0 and aeroplane["jury"]["verdict"] == "unstable"
    assert (
        aeroplane["jury"]["roots_outside_unit_circle"]
        == (aeroplane["eigenvalues_outside_unit_circle"])
    )
    assert aeroplane["jury"]["roots_outside_unit_circle"] >= 1


def test_run_directory_and_report(tmp_path: Path):
    out = tmp_path / "tc"
    res = invoke("--out", str(out), "--report")
    assert res.exit_code == 0, res.stderr
    for name in ("run.json", "config.toml", "tune-check.json", "metrics.json", "poles.png"):
        assert (out / name).is_file(), name
    assert json.loads((out / "run.json").read_text())["kind"] == "tune-check"
    metrics = json.loads((out / "metrics.json").read_text())
    entries = json.loads((out / "tune-check.json").read_text())
    closed = [e for e in entries if e["kind"] == "closed-loop"]
    assert metrics["all_stable"] is True and metrics["ideal_loops_stable"] == "11 of 11"
    assert set(metrics["closed_loop"]) == {e["design_point"]["name"] for e in closed}
    worst = min(closed, key=lambda e: e["min_damping"])
    assert metrics["least_damped_design_point"] == worst["design_point"]["name"]
    html = (out / "report.html").read_text()
    assert "tune-check" in html and "poles-figure" in html and "data:image/png;base64" in html


def test_unstable_schedule_still_writes_its_run_directory(tmp_path: Path):
    out = tmp_path / "paper"
    res = invoke("--set", 'model.angle_of_attack="zero-flight-path"', "--out", str(out))
    assert res.exit_code == 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["all_stable"] is False
    assert metrics["closed_loop"]["aeroplane"]["jury"] == "unstable"
    assert metrics["closed_loop"]["aeroplane"]["roots_outside_unit_circle"] >= 1


def test_out_with_poly_is_refused(tmp_path: Path):
    res = invoke("--poly", "1,2,3", "--out", str(tmp_path / "x"))
    assert res.exit_code == 2 and "--poly" in res.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--poly", "0,1,2"], "leading coefficient"),
        (["--poly", "1,a"], "separated by commas or spaces"),
        (["--poly", "1;2"], "separated by commas or spaces"),
        (["--poly", "1,nan,2"], "--poly"),
        (["--poly", ",".join(["1"] * 52)], "degree 51 is above the limit of 50"),
        (["--gains", "/nonexistent.toml"], "file not found"),
        (["--set", "control.gains.aeroplane.kp_z=-1"], "control.gains.aeroplane.kp_z"),
        (["--altitude-m", "-5"], "--altitude-m"),
    ],
)
def test_bad_input_exit_2(args: list[str], needle: str):
    res = invoke(*args)
    assert res.exit_code == 2 and needle in res.stderr


@pytest.mark.parametrize("text", ["1 2 3", "1,2,3", " 1, 2   3 "])
def test_poly_takes_commas_or_spaces_as_separate_coefficients(text: str):
    """ "1 2 3" is s^2 + 2 s + 3 (it was read as the constant 123 and called stable)."""
    res = invoke("--poly", text, "--format", "json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)[0]["polynomial"] == [1.0, 2.0, 3.0]


def test_poly_prints_routh_array():
    res = invoke("--poly", "1,1,2,8")
    assert res.exit_code == 1
    assert "s^3" in res.stdout and "2 root(s) in the right half plane" in res.stdout
    assert invoke("--poly", "1,2,3,4").exit_code == 0


def test_linearisation_predicts_small_perturbation_response():
    """At the 30 deg design point, a 0.2 deg pitch and 0.5 m altitude perturbation flown by
    the nonlinear sampled closed loop follows Phi^k dx0 of the linearisation, and its late
    decay rate matches the slowest eigenvalue excited."""
    config, _ = load()
    pt = next(p for p in L.design_points(config, 300.0) if p.tilt_deg == 30.0)
    cl = L.linearise(config, pt)
    step, x0, names, dt, _ = L.closed_loop_map(config, pt)
    dx0 = np.zeros_like(x0)
    dx0[names.index("theta_rad")] = math.radians(0.2)
    dx0[names.index("z_m")] = -0.5
    n = int(60.0 / dt)
    x = x0 + dx0
    lin = dx0[cl.kept_indices].copy()
    err, peak = 0.0, 0.0
    i_th = cl.state_names.index("theta_rad")
    # modal coordinates: the nonlinear response projected on the eigenvectors of Phi
    zs, vecs = np.linalg.eig(cl.phi)
    left = np.linalg.inv(vecs)
    s_modes = np.log(zs.astype(complex)) / dt
    k_slow = int(np.argmax(np.where(np.abs(zs) > 1e-9, s_modes.real, -np.inf)))
    modal = []
    for _ in range(n):
        x = step(x)
        lin = cl.phi @ lin
        d = (x - x0)[cl.kept_indices]
        err = max(err, abs(d[i_th] - lin[i_th]))
        peak = max(peak, abs(d[i_th]))
        modal.append(abs(left[k_slow] @ d))
    assert err < 0.02 * peak, (err, peak)
    # the slowest mode's amplitude in the nonlinear response decays at its eigenvalue's rate
    t = np.arange(1, n + 1) * dt
    rate = np.polyfit(t, np.log(np.array(modal)), 1)[0]
    assert s_modes[k_slow].real < 0
    assert abs(rate - s_modes[k_slow].real) < 0.03 * abs(s_modes[k_slow].real), (
        rate,
        s_modes[k_slow],
    )


def test_margins_section_in_table_and_json():
    """Every closed-loop entry carries the margins of its four loops; the table prints
    them; the verdict and exit code are unchanged."""
    res = invoke("--format", "json")
    assert res.exit_code == 0, res.stderr
    entries = json.loads(res.stdout)
    closed = [e for e in entries if e["kind"] == "closed-loop"]
    assert closed
    assert all("margins" not in e for e in closed if e["design_point"].get("direction"))
    closed = [e for e in closed if e["design_point"].get("direction") != "back"]
    for e in closed:
        assert list(e["margins"]) == ["altitude", "speed", "pitch", "tilt"]
        for loop, m in e["margins"].items():
            if m["active"]:
                assert m["closed_loop_stable"] is True, (e["design_point"]["name"], loop)
                assert m["phase_margin_deg"] > 0 and m["delay_margin_s"] > 0
    hover = closed[0]["margins"]
    assert hover["speed"]["active"] is False  # no speed loop in hover (paper 7.2)
    rows = T.margin_rows(entries)
    assert len(rows) == 4 * len(closed)
    table = invoke()
    assert table.exit_code == 0
    assert "loop margins" in table.stdout and "PM" in table.stdout


def test_margins_see_the_unstable_paper_model_aeroplane():
    """The paper model's aeroplane closed loop is unstable (see above): closing any loop
    broken at its controller output gives that closed loop, so the margins agree."""
    res = invoke("--set", 'model.angle_of_attack="zero-flight-path"', "--format", "json")
    assert res.exit_code == 1
    entries = json.loads(res.stdout)
    aero = next(
        e
        for e in entries
        if e.get("design_point", {})
        and e["kind"] == "closed-loop"
        and e["design_point"]["name"] == "aeroplane"
    )
    active = [m for m in aero["margins"].values() if m["active"]]
    assert active and all(m["closed_loop_stable"] is False for m in active)


def test_an_unstable_mode_names_the_states_it_lives_in() -> None:
    """A closed loop unstable in one state: the mode is named by that state (participation
    factors of the eigenvectors, independent of the verdicts)."""
    import numpy as np

    from tiltcli.sim.tunecheck import mode_states

    phi = np.array([[0.5, 0.1, 0.0], [0.0, 0.9, 0.0], [0.02, 0.0, 1.01]])
    modes = mode_states(phi, ["altitude", "speed", "pitch"])
    assert len(modes) == 1
    assert modes[0]["states"][0] == "pitch" and modes[0]["participation"][0] > 0.9
    assert modes[0]["abs_z"] == np.max(np.abs(np.linalg.eigvals(phi)))
    assert mode_states(np.diag([0.5, 0.9]), ["a", "b"]) == []
