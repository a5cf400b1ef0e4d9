"""Issue 18: the answer first (one table, generated), one consumption, scripting and provenance.

The answer table's numbers are checked against direct runs; the generated docs/ANSWER.md and the README's
copy against a fresh computation (the backward column here, both models by `benchmarks/answer_table.py
--check`); summary.json's provenance, `twin model --export`, `twin examples`, the missing-map message and
the studies as DataFrames against what they claim.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
from pathlib import Path

import mujoco
import numpy as np
import pytest

import twin
from twin.backward import run_backward
from twin.cli import main
from twin.studies import answer

ROOT = Path(__file__).resolve().parents[2]


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ----------------------------------------------------------------------------------------------- the answer


def test_answer_saving_is_the_terminal_energy_difference_of_two_direct_runs(van_params):
    res = answer.run_answer(van_params, ["nedc", "wltc1"], ["backward"])
    for row in res["rows"]:
        cyc = twin.load_cycle(row["cycle"])
        a = run_backward(van_params.with_final_ratio(4.3), cyc).summary
        b = run_backward(van_params.with_final_ratio(3.54), cyc).summary
        saving = a["energy_battery_terminal_net_wh"] - b["energy_battery_terminal_net_wh"]
        m = row["backward"]
        assert m["saving_wh"] == pytest.approx(saving, rel=1e-12)
        assert m["saving_pct"] == pytest.approx(100 * saving / b["energy_battery_terminal_net_wh"], rel=1e-12)
        assert m["saving_internal_wh"] == pytest.approx(a["energy_battery_net_wh"] - b["energy_battery_net_wh"],
                                                        rel=1e-12)
        assert m["follows_trace"] == (a["trace"]["infeasible_s"] == 0 == b["trace"]["infeasible_s"])
    nedc, wltc1 = res["rows"]
    assert nedc["study"] == {"saving_wh": 10.76, "saving_pct": 2.81} and wltc1["study"] is None
    assert wltc1["backward"]["follows_trace"] and not nedc["backward"]["follows_trace"]
    text = answer.format_text(res)
    assert "+10.76 Wh (+2.81 %)" in text and answer.BEHIND in text.splitlines()[2]  # NEDC: behind at both axles


def test_answer_marks_a_saving_that_is_not_comparable():
    a = {"energy_terminal_wh": 100.0, "energy_internal_wh": 110.0, "infeasible_s": 20.0, "distance_deficit_m": 200.0}
    b = {"energy_terminal_wh": 90.0, "energy_internal_wh": 99.0, "infeasible_s": 5.0, "distance_deficit_m": 20.0}
    s = answer._saving(a, b)
    assert not s["comparable"] and s["saving_wh"] == 10.0
    assert answer._cell(s).endswith("not comparable")


def test_generated_answer_table_is_current_in_docs_and_readme(van_params):
    doc = (ROOT / "docs" / "ANSWER.md").read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    spec = importlib.util.spec_from_file_location("answer_table", ROOT / "benchmarks" / "answer_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    block = readme.split(mod.BEGIN)[1].split(mod.END)[0].lstrip("\n")
    assert doc == mod.TITLE + block  # the README carries exactly the generated table
    fresh = answer.run_answer(van_params, models=["backward"])
    _, rows = answer.table_rows(fresh)
    lines = [ln for ln in block.splitlines() if ln.startswith("| ") and not ln.startswith("| cycle")]
    assert len(lines) == len(rows) == 4
    for line, row in zip(lines, rows):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:3] == row[:3], "docs/ANSWER.md is stale: python benchmarks/answer_table.py --write"
        assert cells[4] == row[3]  # the backward energies 4.3 -> 3.54


def test_twin_answer_cli_json_and_bad_input(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "answer", "--model", "backward", "--cycle", "wltc1", "--json")
    assert code == 0
    res = json.loads(out)
    assert res["models"] == ["backward"] and res["rows"][0]["cycle"] == "wltc1"
    code, out, _ = run_cli(capsys, "answer", "--model", "backward", "--cycle", "wltc1", "--markdown")
    assert code == 0 and out.startswith("**How much energy") and "| WLTC-1 |" in out
    target = tmp_path / "a.md"
    code, _, _ = run_cli(capsys, "answer", "--model", "backward", "--cycle", "wltc1", "--out", str(target))
    assert code == 0 and target.read_text(encoding="utf-8").startswith("**How much")
    code, _, err = run_cli(capsys, "answer", "--model", "backward", "--out", str(target))
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "answer", "--fr", "3.0")
    assert code == 2 and "--fr does not apply" in err


# ----------------------------------------------------------------------------------------------- one consumption


def test_consumption_is_at_the_terminals_and_the_cells_figure_is_named(van_params):
    for name in ("nedc", "wltc1"):
        s = run_backward(van_params, twin.load_cycle(name)).summary
        km = s["distance_km"]
        assert s["consumption_wh_per_km"] == pytest.approx(s["energy_battery_terminal_net_wh"] / km, rel=1e-12)
        assert s["consumption_internal_wh_per_km"] == pytest.approx(s["energy_battery_net_wh"] / km, rel=1e-12)
        # cells = terminals + the pack's internal loss (R i^2)
        assert s["energy_battery_net_wh"] - s["energy_battery_terminal_net_wh"] == pytest.approx(
            s["losses_wh"]["battery"], rel=1e-9)
    from twin.report import format_summaries

    table = format_summaries([s])
    assert "consumption at the terminals [Wh/km]" in table and "internal (cell) consumption [Wh/km]" in table
    assert "battery internal loss [Wh]" in table and "consumption, cells" not in table


# ----------------------------------------------------------------------------------------------- provenance


def test_summary_json_records_its_provenance_apart_from_the_figures(capsys, tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--cycle", "wltc1", "--model", "backward", "--out", str(out)]
    code, _, _ = run_cli(capsys, *argv)
    assert code == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    prov = s["provenance"]
    assert prov["twin_version"] == twin.__version__ and prov["mujoco_version"] == mujoco.__version__
    assert prov["numpy_version"] == np.__version__ and prov["vehicle"] == "gmta_e1"
    assert shlex.split(prov["command"]) == ["twin", *argv]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", prov["utc"])
    # what the golden results compare (RunResult.summary) has none of it
    res = twin.run(None, "wltc1", model="backward")
    direct = res[0].summary
    assert "provenance" not in direct
    from twin.io import write_run_dir

    (later,) = write_run_dir(tmp_path / "from_python", res, twin.load_vehicle())  # same process, after the CLI
    assert json.loads((later / "summary.json").read_text(encoding="utf-8"))["provenance"]["command"] is None
    assert {k: v for k, v in s.items() if k not in ("provenance", "runtime_s")}.keys() <= set(direct) | {"ended_early"}


# ----------------------------------------------------------------------------------------------- twin model --export


def test_model_export_writes_the_mjcf_the_twin_steps(capsys, tmp_path, van_params):
    from twin.forward.sim import build_model

    path = tmp_path / "van.xml"
    code, out, _ = run_cli(capsys, "model", "--export", str(path), "--fr", "3.54")
    assert code == 0 and "python -m mujoco.viewer --mjcf" in out
    exported = mujoco.MjModel.from_xml_path(str(path))
    ref, _ = build_model("dyno", van_params.with_final_ratio(3.54))
    assert exported.opt.timestep == ref.opt.timestep == van_params.simulation.timestep_s
    assert exported.opt.integrator == ref.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    # MuJoCo writes MJCF numbers with 6 significant digits (MjSpec.to_xml has no precision option): the
    # chassis mass 1369.993 kg reads back as 1369.99 kg, so the figures agree to 5e-6 relative, not bit for bit
    for name in ("body_mass", "body_inertia", "dof_armature", "eq_data", "actuator_ctrlrange", "wrap_prm"):
        np.testing.assert_allclose(getattr(exported, name), getattr(ref, name), rtol=5e-6, atol=0, err_msg=name)
    assert not np.array_equal(exported.eq_data, build_model("dyno", van_params)[0].eq_data)  # 3.54, not 4.3
    before = path.read_bytes()
    code, _, err = run_cli(capsys, "model", "--export", str(path))
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1 and path.read_bytes() == before
    code, _, err = run_cli(capsys, "model", "--export", str(tmp_path / "missing" / "van.xml"))
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "missing").exists()
    code, _, _ = run_cli(capsys, "model", "--export", str(path), "--force")
    assert code == 0 and path.read_bytes() != before  # 4.3 now, 3.54 before


# ----------------------------------------------------------------------------------------------- twin examples


def test_examples_copies_the_shipped_files_and_they_work(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli(capsys, "examples")
    assert code == 0
    d = tmp_path / "twin-examples"
    for rel in ("params.yaml", "motor_map.csv", "study_figures.yaml", "examples/measured_nedc.csv",
                "examples/measured_nedc.yaml", "examples/coastdown_dyno.csv"):
        assert (d / rel).is_file(), rel
    assert (d / "params.yaml").read_bytes() == (ROOT / "models" / "van" / "params.yaml").read_bytes()
    code, _, err = run_cli(capsys, "examples")
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    code, out, _ = run_cli(capsys, "run", "--cycle", "wltc1", "--model", "backward", "--params", str(d / "params.yaml"),
                           "--json")
    assert code == 0 and json.loads(out)["cycle"] == "wltc1"  # the copied parameters load from anywhere
    assert not list(tmp_path.glob(".twin-tmp-*"))  # written under a temporary name, renamed whole


def test_a_params_file_without_its_map_says_where_it_looked(capsys, tmp_path):
    (tmp_path / "params.yaml").write_bytes((ROOT / "models" / "van" / "params.yaml").read_bytes())
    code, _, err = run_cli(capsys, "run", "--cycle", "nedc", "--model", "backward", "--params",
                           str(tmp_path / "params.yaml"))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "motor_map.csv" in err and str(tmp_path) in err and "make_motor_map.py" in err
    assert "twin examples" in err and "motor.loss_source=model" in err


# ----------------------------------------------------------------------------------------------- the API


def test_the_studies_return_dataframes_matching_the_study_functions(van_params):
    import pandas as pd

    from twin.studies import sweep as sweep_study

    df = twin.sweep(["nedc", "wltc1"], [4.3, 3.54], params=van_params)
    assert isinstance(df, pd.DataFrame) and len(df) == 4
    res = sweep_study.run_sweep(van_params, [twin.load_cycle("nedc"), twin.load_cycle("wltc1")], [4.3, 3.54])
    assert df.to_dict("records") == sweep_study.csv_rows(res)
    assert df.attrs["result"]["cycles"]["wltc1"]["optimum_fr"] == res["cycles"]["wltc1"]["optimum_fr"]
    g = twin.grades("nedc", [4.3, 3.54], n_profiles=2, params=van_params)
    assert list(g["profile"]) == [0, 0, 1, 1] and "energy_battery_terminal_net_wh" in g
    st = twin.steady([60], [4.3], params=van_params)
    assert set(st["gear"]) == {1, 2, 3, 4, 5} and (st["speed_kmh"] == 60).all()
    top = twin.topspeed([4.3, 3.54], params=van_params)
    assert len(top) == 10 and set(top["fr"]) == {4.3, 3.54}
    rg = twin.range("wltc1", [4.3], params=van_params, max_repetitions=2)
    assert len(rg) == 1 and rg["range_km"].iloc[0] > 0 and twin.range is twin.range_test
    ans = twin.answer(van_params, models=["backward"])
    assert list(ans["cycle"]) == list(answer.CYCLES) and "backward_saving_wh" in ans
