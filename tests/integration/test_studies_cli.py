"""Study commands end to end: JSON on stdout, output folders, the HTML report, and bad input (exit 2)."""

from __future__ import annotations

import json

import pytest

from twin.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_sweep_json_marks_feasibility_and_optimum(capsys):
    code, out, _ = run_cli(capsys, "sweep", "--fr", "3.5:4.5:0.25", "--cycle", "nedc,wltc2", "--json")
    assert code == 0
    res = json.loads(out)
    assert set(res["cycles"]) == {"nedc", "wltc2"}
    for c in res["cycles"].values():
        assert [p["fr"] for p in c["points"]] == [3.5, 3.54, 3.75, 4.0, 4.25, 4.3, 4.5]  # the study's axles added
        for p in c["points"]:
            assert set(p) == {"fr", "consumption_wh_per_km", "feasible", "comparable", "infeasible_s",
                              "energy_battery_terminal_net_wh", "energy_battery_net_wh",
                              "consumption_internal_wh_per_km", "energy_battery_internal_loss_wh", "soc_end",
                              "distance_km", "distance_deficit_m", "study_ratio"}
            assert p["study_ratio"] == (p["fr"] in (3.54, 4.3))
            # one consumption: at the terminals; the cells' figure is terminals + the internal loss
            assert p["consumption_wh_per_km"] == pytest.approx(p["energy_battery_terminal_net_wh"] / p["distance_km"])
            assert p["energy_battery_net_wh"] == pytest.approx(p["energy_battery_terminal_net_wh"]
                                                               + p["energy_battery_internal_loss_wh"], rel=1e-9)
            assert p["feasible"] == (p["infeasible_s"] == 0)
        feas = [p for p in c["points"] if p["feasible"]]
        if feas:
            assert c["optimum_fr"] == min(feas, key=lambda p: p["consumption_wh_per_km"])["fr"]
        else:  # the optimum among the ratios that come closest to the trace's distance
            near = [p for p in c["points"]
                    if p["distance_deficit_m"] <= min(q["distance_deficit_m"] for q in c["points"]) + 10.0]
            assert c["optimum_fr"] == min(near, key=lambda p: p["consumption_wh_per_km"])["fr"]
            assert c["optimum_basis"] == "closest to the trace" and "cannot follow" in c["note"]


def test_sweep_out_refuses_overwrite_unless_force(capsys, tmp_path):
    out = tmp_path / "sw"
    code, text, _ = run_cli(capsys, "sweep", "--fr", "4.3,3.54", "--cycle", "nedc", "--out", str(out))
    assert code == 0 and "results written" in text
    for name in ("sweep.csv", "sweep.json", "sweep.png"):
        assert (out / name).is_file(), name
    header = (out / "sweep.csv").read_text().splitlines()[0]
    assert header == ("cycle,fr,consumption_wh_per_km,feasible,comparable,infeasible_s,energy_battery_terminal_net_wh,"
                      "energy_battery_net_wh,consumption_internal_wh_per_km,energy_battery_internal_loss_wh,soc_end,"
                      "distance_km,distance_deficit_m,study_ratio")
    before = (out / "sweep.csv").read_bytes()
    code, _, err = run_cli(capsys, "sweep", "--fr", "4.0", "--cycle", "nedc", "--out", str(out))
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    assert (out / "sweep.csv").read_bytes() == before
    code, _, _ = run_cli(capsys, "sweep", "--fr", "4.0", "--cycle", "nedc", "--out", str(out), "--force")
    assert code == 0 and (out / "sweep.csv").read_bytes() != before


def test_grades_json_and_out(capsys, tmp_path):
    out = tmp_path / "gr"
    code, text, _ = run_cli(capsys, "grades", "--profiles", "3", "--fr", "4.3,3.54", "--cycle", "nedc", "--seed", "2",
                            "--json", "--out", str(out))
    assert code == 0
    res = json.loads(text)
    assert res["profiles"] == 3 and res["generator"] == "paper" and len(res["runs"]) == 6
    assert [r["fr"] for r in res["per_ratio"]] == [4.3, 3.54]
    for r in res["per_ratio"]:
        assert set(r["energy_battery_net_wh"]) >= {"mean", "std", "min", "max"}
        assert 0 <= r["runs_infeasible"] <= 3
    s = res["savings"][0]
    assert s["fr"] == 3.54 and s["vs_fr"] == 4.3 and set(s["saving_wh"]) >= {"mean", "std"}
    for name in ("grades.csv", "grades.json", "grades.png", "grade_profile.png"):
        assert (out / name).is_file(), name


def test_grades_smooth_with_net_climb(capsys):
    code, text, _ = run_cli(capsys, "grades", "--profiles", "2", "--cycle", "nedc", "--generator", "smooth",
                            "--net-climb-m", "40", "--json")
    assert code == 0
    res = json.loads(text)
    assert res["profiles_stats"]["net_climb_m"]["mean"] == pytest.approx(40.0, rel=1e-6)


def test_steady_topspeed_range_json(capsys):
    code, text, _ = run_cli(capsys, "steady", "--speeds", "20,110", "--fr", "4.3,3.54", "--json")
    assert code == 0
    st = json.loads(text)
    assert len(st["points"]) == 2 * 2 * 5 and {p["status"] for p in st["points"]} >= {"ok", "overspeed"}
    code, text, _ = run_cli(capsys, "topspeed", "--fr", "4.3,3.54", "--json")
    assert code == 0
    top = {b["fr"]: b for b in json.loads(text)["max"]}
    assert top[4.3]["top_speed_unloaded_kmh"] == pytest.approx(117.0, abs=0.2)
    assert top[3.54]["top_speed_unloaded_kmh"] > top[4.3]["top_speed_unloaded_kmh"]
    code, text, _ = run_cli(capsys, "range", "--cycle", "wltc3b", "--fr", "4.3", "--json")
    assert code == 0
    rg = json.loads(text)["results"][0]
    assert rg["range_km"] > 0 and rg["end_reason"] and rg["repetitions"]


def test_report_html(capsys, tmp_path):
    path = tmp_path / "report.html"
    code, out, _ = run_cli(capsys, "report", "--out", str(path), "--profiles", "10", "--forward-profiles", "2",
                           "--json")
    assert code == 0 and path.is_file()
    page = path.read_text(encoding="utf-8")
    # issue 18: the answer first (both models, the study beside them), the grade study by both models
    assert page.index('<h2 id="answer">The answer</h2>') < page.index("Where the twin differs")
    assert "twin, backward model" in page and "twin, forward model" in page and "+10.76 Wh (+2.81 %)" in page
    assert "backward, the first 2" in page and "forward, the first 2" in page
    assert "the study&#x27;s axle" in page and "on the grid&#x27;s edge" in page
    for fig in ("fig7", "fig8", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15"):
        assert f'<img id="{fig}"' in page, fig
    assert page.count("data:image/png;base64,") >= 8 and 'src="http' not in page  # self-contained
    for number in ("95.99 %", "96.36 %", "91 %", "10.76 Wh", "72.5 Wh", "2.81 %", "8.28 %", "117 km/h", "139 km/h",
                   "75 %", "60 %", "-2.39 %", "+6.66 %", "+8.29 %", "+11.77 %"):
        assert number in page, number
    assert "Where the twin differs" in page
    # issue 13: the study's published WLTCs beside the one GTR 15 Annex 1 assigns, and where it still falls short
    assert "The cycles a test lab would drive" in page and "wltc3a-dsc0.521" in page and "§2.3.2" in page
    # issue 20: the study's answer as a band over the measured motor maps (default --maps all), from its numbers
    assert "The study's answer as a band over measured motor maps" in page
    for c, label in (("nedc", "NEDC"), ("wltc1", "WLTC-1"), ("wltc2", "WLTC-2"), ("wltc3b", "WLTC-3b")):
        lo = min((v, m) for m, v in json.loads(out)["map_band"]["cycles"][c]["saving_pct"].items() if m != "loss-model")
        assert f"<tr><td>{label}</td>" in page and f"{lo[0]:+.2f} % ({lo[1]})" in page
    before = path.read_bytes()
    code, _, err = run_cli(capsys, "report", "--out", str(path), "--profiles", "2")
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1 and path.read_bytes() == before


BAD = [
    (["sweep", "--fr", "", "--cycle", "nedc"], "no final ratio"),
    (["sweep", "--fr", "5.0:3.0:0.05", "--cycle", "nedc"], "reversed"),
    (["sweep", "--fr", "3.0:5.0:0", "--cycle", "nedc"], "step"),
    (["sweep", "--fr", "0,4.3", "--cycle", "nedc"], "> 0"),
    (["sweep", "--fr=-4.3", "--cycle", "nedc"], "> 0"),
    (["grades", "--profiles", "0"], "--profiles"),
    (["steady", "--speeds", "20,-40"], "> 0 km/h"),
    (["steady", "--speeds=-20,40"], "> 0 km/h"),
    (["sweep", "--cycle", "nedc,nosuchcycle"], "unknown cycle"),
    (["grades", "--profiles", "2", "--cycle", "nedc", "--dask", "tcp://127.0.0.1:9", "--dask-timeout", "1"], "Dask"),
    (["sweep", "--fr", "4.3", "--cycle", "nedc", "--model", "nosuchmodel"], "invalid choice"),
    (["grades", "--generator", "paper", "--net-climb-m", "10"], "smooth"),
]


@pytest.mark.parametrize("argv,needle", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_one_line_exit_2_no_files(capsys, tmp_path, argv, needle):
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, *argv, "--out", str(out))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin: error:"), err
    assert needle in lines[0]
    assert not out.exists()
    assert stdout == ""


def test_existing_output_file_refused_before_any_work(capsys, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "steady.png").write_bytes(b"keep")
    code, stdout, err = run_cli(capsys, "steady", "--speeds", "20", "--out", str(out))
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1 and stdout == ""
    assert sorted(p.name for p in out.iterdir()) == ["steady.png"] and (out / "steady.png").read_bytes() == b"keep"


def test_out_path_that_is_a_file_is_refused(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    code, _, err = run_cli(capsys, "topspeed", "--out", str(f))
    assert code == 2 and "not a folder" in err


def test_register_adds_commands_to_a_twin_like_parser():
    import argparse

    from twin.cli.common import TwinParser
    from twin.cli.studies import register

    parser = TwinParser(prog="twin")
    sub = parser.add_subparsers(dest="command", parser_class=TwinParser)
    register(sub)
    args = parser.parse_args(["sweep", "--fr", "3:4:0.5", "--set", "vehicle.mass_kg=1400"])
    assert isinstance(args, argparse.Namespace) and args.fr_spec == "3:4:0.5" and args.fr is None
    assert args.overrides == ["vehicle.mass_kg=1400"] and callable(args.func)
    for cmd in ("grades", "steady", "topspeed", "range", "report"):
        assert callable(parser.parse_args([cmd]).func)
