"""`twin dyno-setting`: the dyno's set coefficients for a target road load (GTR 15 Annex 4 §8.1).

The independent reference is the van's loss on the rollers computed by hand from the scene's joint damping
and friction (MuJoCo's dof_damping / dof_frictionloss of every joint that turns with the rollers, at its
speed per m/s of roller surface): F_loss = sum_j frictionloss_j k_j + (sum_j damping_j k_j^2) v. The
converged setting must be target - that loss, within the speed-band fit's own bias (below 1 N here)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from twin.cli import main
from twin.lab.coastdown import TOLERANCE_N

ROOT = Path(__file__).resolve().parents[2]
TARGET = (150.0, 2.0, 0.45)  # differs from the shipped road load (201.6, 0, 0.574)
FIT_BIAS_N = 1.5
"""What the speed-band fit itself makes of a coast was measured below 0.7 N at every band (docs/PERFORMANCE.md,
2026-12-18); the hand calculation and the procedure must agree within about twice that."""
REF_KPH = np.arange(20.0, 111.0, 10.0)


def _force(c, v_mps):
    c = [c["f0_n"], c["f1_n_per_mps"], c["f2_n_per_mps2"]] if isinstance(c, dict) else c
    return c[0] + c[1] * v_mps + c[2] * v_mps ** 2


def hand_loss(scene, params):
    """(L0 [N], L1 [N/(m/s)]) of the scene's joints that turn with the rollers in neutral, by hand."""
    from twin import names
    from twin.forward.sim import build_model

    model, info = build_model(scene, params, physics_only=True)
    r_w, i_fd = params.vehicle.wheel_radius_m, params.driveline.final_drive_ratio
    per_mps = {**{j: 1.0 / info.roller_radius_m for j in names.ROLLER_JOINTS},
               **{j: 1.0 / r_w for j in names.DRIVEN_WHEEL_JOINTS},
               names.DIFF_CARRIER: 1.0 / r_w, names.GEARBOX_OUTPUT: i_fd / r_w}
    l0 = l1 = 0.0
    for joint, k in per_mps.items():
        dof = int(model.joint(joint).dofadr[0])
        l0 += float(model.dof_frictionloss[dof]) * k
        l1 += float(model.dof_damping[dof]) * k * k
    return l0, l1


LOSSES = {"roller_damping": 0.4, "roller_friction": 5.0, "wheel_damping": 0.2, "wheel_friction": 1.5,
          "driveline_damping": 0.01}


@pytest.fixture(scope="module")
def lossy_scene(tmp_path_factory):
    """The dyno scene with losses: roller bearings (damping, friction), wheel bearings (idem) and driveline
    drag (damping on the gearbox output and the carrier; the rotor is disconnected in neutral)."""
    tmp = tmp_path_factory.mktemp("lossy")
    van = (ROOT / "models" / "van" / "van.xml").read_text()
    van = van.replace('<joint axis="0 1 0"/>', f'<joint axis="0 1 0" damping="{LOSSES["wheel_damping"]}" '
                      f'frictionloss="{LOSSES["wheel_friction"]}"/>', 1)
    van = van.replace('<joint axis="1 0 0"/>', f'<joint axis="1 0 0" damping="{LOSSES["driveline_damping"]}"/>', 1)
    (tmp / "van.xml").write_text(van)
    dyno = (ROOT / "scenes" / "dyno.xml").read_text()
    dyno = dyno.replace('file="common/', f'file="{ROOT}/scenes/common/').replace(
        'file="../models/van/van.xml"', f'file="{tmp}/van.xml"')
    dyno = dyno.replace('damping="0" frictionloss="0"/>', f'damping="{LOSSES["roller_damping"]}" '
                        f'frictionloss="{LOSSES["roller_friction"]}"/>', 1)
    (tmp / "dyno_lossy.xml").write_text(dyno)
    return tmp / "dyno_lossy.xml"


def _run(capsys, *args):
    code = main(["dyno-setting", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_converges_on_the_twin_dyno_scene(capsys, tmp_path, van_params):
    out_file = tmp_path / "set.yaml"
    code, out, err = _run(capsys, "--target", ",".join(map(str, TARGET)), "--json", "--out", out_file)
    assert code == 0, err
    res = json.loads(out)
    rows = res["iterations"]
    assert res["converged"] and res["n_corrections"] == rows[-1]["iteration"] >= 1
    assert [r["iteration"] for r in rows] == list(range(len(rows)))
    # iteration 0: GTR 15's single-axis start, far off the target; the last: within 10 N everywhere
    assert rows[0]["set"] == pytest.approx({"f0_n": 75.0, "f1_n_per_mps": 0.4, "f2_n_per_mps2": 0.45}, rel=1e-12)
    assert not rows[0]["within_tolerance"] and abs(rows[0]["worst_error_n"]) > 50.0
    assert list(rows[-1]["errors_n"]) == [f"{v:g}" for v in REF_KPH]
    assert max(abs(e) for e in rows[-1]["errors_n"].values()) <= TOLERANCE_N
    # independent: the shipped scene's joints have no damping and no friction, so set = target (to the fit bias)
    l0, l1 = hand_loss(ROOT / "scenes" / "dyno.xml", van_params)
    assert (l0, l1) == (0.0, 0.0)
    v = REF_KPH / 3.6
    assert np.max(np.abs(_force(res["set"], v) - (_force(TARGET, v) - l0 - l1 * v))) < FIT_BIAS_N
    # the file: a dyno_set block with the printed setting and its provenance
    text = out_file.read_text()
    assert "GTR 15 Annex 4 §8.1" in text and "--target 150.0,2.0,0.45" in text
    assert yaml.safe_load(text)["dyno_set"] == pytest.approx(res["set"], rel=1e-5)


def test_lossy_scene_setting_is_target_minus_the_hand_computed_loss(capsys, lossy_scene, van_params):
    l0, l1 = hand_loss(lossy_scene, van_params)
    r_roll, r_w, i_fd = 0.6096, van_params.vehicle.wheel_radius_m, van_params.driveline.final_drive_ratio
    assert l0 == pytest.approx(2 * LOSSES["roller_friction"] / r_roll + 2 * LOSSES["wheel_friction"] / r_w)
    assert l1 == pytest.approx(2 * LOSSES["roller_damping"] / r_roll ** 2 + 2 * LOSSES["wheel_damping"] / r_w ** 2
                               + LOSSES["driveline_damping"] * (i_fd ** 2 + 1) / r_w ** 2)
    code, out, err = _run(capsys, "--target", ",".join(map(str, TARGET)), "--scene", lossy_scene, "--json")
    assert code == 0, err
    res = json.loads(out)
    v = REF_KPH / 3.6
    loss = l0 + l1 * v  # 27 N at 20 km/h .. 309 N at 110 km/h
    assert np.max(np.abs(_force(res["vehicle_loss"], v) - loss)) < FIT_BIAS_N
    assert np.max(np.abs(_force(res["set"], v) - (_force(TARGET, v) - loss))) < FIT_BIAS_N
    # the first correction is already target - loss, and the twin's dyno is linear in the setting: one suffices
    assert np.max(np.abs(_force(res["iterations"][1]["set"], v) - (_force(TARGET, v) - loss))) < FIT_BIAS_N
    assert res["converged"] and res["n_corrections"] == 1


def test_measured_coast_sets_the_dyno_for_the_measured_van(capsys, tmp_path, lossy_scene, van_params):
    """The 'real' van is the lossy scene, coasted at a known setting and logged with sensor noise; the
    setting found on the lossless shipped scene from that log must make the real van meet the target."""
    from twin.lab.coastdown import fit_coastdown
    from twin.forward import coastdown
    from twin.physics.road_load import RoadLoadCoefficients
    from twin.lab.synthetic import coastdown_frame, write_measured_csv

    known = RoadLoadCoefficients(100.0, 0.5, 0.5)
    cd = coastdown(van_params, lossy_scene, 125.0, 12.0, road=known)
    csv = tmp_path / "coast_on_dyno.csv"
    write_measured_csv(coastdown_frame(cd["time_s"], cd["speed_mps"], 10.0, 0.05, seed=3), csv)
    code, out, err = _run(capsys, "--target", ",".join(map(str, TARGET)), "--measured", csv,
                          "--measured-set", "100,0.5,0.5", "--json")
    assert code == 0, err
    res = json.loads(out)
    l0, l1 = hand_loss(lossy_scene, van_params)
    v = REF_KPH / 3.6
    assert res["iterations"][0]["source"] == "measured"
    assert np.max(np.abs(_force(res["set"], v) - (_force(TARGET, v) - l0 - l1 * v))) < 2 * FIT_BIAS_N  # + noise
    # the lab's check: the real van on the dyno at the found setting coasts down like the target
    real = coastdown(van_params, lossy_scene, 125.0, 12.0, road=RoadLoadCoefficients(*res["set"].values()))
    fit = fit_coastdown([(real["time_s"], real["speed_mps"], "real")], real["m_eq_neutral_kg"])
    assert np.max(np.abs(_force(fit["coefficients"], v) - _force(TARGET, v))) < TOLERANCE_N / 2


def test_a_tight_tolerance_iterates_and_an_unmet_one_exits_3(capsys, tmp_path):
    code, out, err = _run(capsys, "--target", ",".join(map(str, TARGET)), "--tolerance", "0.02", "--json")
    assert code == 0, err
    rows = json.loads(out)["iterations"]
    worst = [abs(r["worst_error_n"]) for r in rows]
    assert len(rows) >= 3 and worst[-1] <= 0.02 and all(b < a for a, b in zip(worst, worst[1:]))
    out_file = tmp_path / "set.yaml"
    code, out, err = _run(capsys, "--target", ",".join(map(str, TARGET)), "--tolerance", "0.02",
                          "--max-iterations", "1", "--out", out_file)
    assert code == 3 and len(err.strip().splitlines()) == 1 and "did not converge" in err
    assert " 1 simulated" in out  # the table is printed before the error
    assert not out_file.exists()


def test_the_coast_step_does_not_bias_the_setting(van_params):
    """The parameter file's 50 ms step against a 5x finer one: within 0.5 N (5 % of the tolerance)."""
    from dataclasses import replace

    from twin.lab.dyno_setting import dyno_setting
    from twin.physics.road_load import RoadLoadCoefficients

    fine = van_params.replace(simulation=replace(van_params.simulation, timestep_s=0.01, control_dt_s=0.01))
    a, b = (dyno_setting(p, RoadLoadCoefficients(*TARGET)) for p in (van_params, fine))
    v = REF_KPH / 3.6
    assert np.max(np.abs(_force(a["set"], v) - _force(b["set"], v))) < 0.5


def test_target_forms_agree(van_params, tmp_path):
    from twin.lab.dyno_setting import read_coefficients

    numbers, _ = read_coefficients("150,2,0.45", "--target", van_params)
    (tmp_path / "rl.yaml").write_text("road_load:\n  f0_n: 150\n  f1_n_per_mps: 2\n  f2_n_per_mps2: 0.45\n")
    block, src = read_coefficients(str(tmp_path / "rl.yaml"), "--target", van_params)
    assert block == numbers and "road_load of" in src
    kmh, _ = read_coefficients("150,0.5,0.003", "--target", van_params, kmh_units=True)
    assert (kmh.f0_n, kmh.f1_n_per_mps, kmh.f2_n_per_mps2) == pytest.approx((150.0, 0.5 * 3.6, 0.003 * 3.6 ** 2))
    shipped, _ = read_coefficients(str(ROOT / "models" / "van" / "params.yaml"), "--target", van_params)
    assert shipped.f0_n == pytest.approx(0.015 * 1370.0 * 9.81)  # f0: null -> mu_rr m g
    neg, _ = read_coefficients("-5,2,0.45", "--measured-set", van_params, setting=True)  # a setting may be < 0
    assert neg.f0_n == -5.0


@pytest.mark.parametrize("args, needle", [
    (["--target", "150,2"], "neither three numbers"),
    (["--target", "a,b,c"], "expects three numbers"),
    (["--target", "150,2,nan"], "finite"),
    (["--target=-1,2,0.45"], "f0_n must be >= 0"),
    (["--target", "missing.yaml"], "does not exist"),
    (["--target", "0,0,0"], "does not coast"),
    (["--target", "150,2,0.45", "--measured-set", "1,2,3"], "go together"),
    (["--target", "150,2,0.45", "--scene", "road"], "dyno scene"),
    (["--target", "150,2,0.45", "--from", "20", "--to", "30"], "must be above"),
    (["--target", "150,2,0.45", "--tolerance", "0"], "must be > 0"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(capsys, tmp_path, args, needle):
    out_file = tmp_path / "new" / "set.yaml"
    code, out, err = _run(capsys, *args, "--out", out_file)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "new").exists()


def test_existing_out_is_refused_without_force(capsys, tmp_path):
    out_file = tmp_path / "set.yaml"
    out_file.write_text("keep\n")
    code, _, err = _run(capsys, "--target", "150,2,0.45", "--out", out_file)
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    assert out_file.read_text() == "keep\n"
