"""Run folders (twin.io): what `write_run_dir` writes is what the readers give back, and every reader's
bad case is one TwinInputError naming the file."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from twin import api
from twin.config import dump_params
from twin.cycles import load_cycle
from twin.errors import TwinInputError
from twin.io import find_trajectory, load_run_params, read_summary, resolve_scene, to_json, write_run_dir
from twin.plots import run_figures


@pytest.fixture(scope="module")
def backward_run(van_params):  # noqa: ANN001, ANN201
    return api.run(None, "nedc", van_params, model="backward")


def test_write_then_read_a_run_folder(backward_run, van_params, tmp_path) -> None:  # noqa: ANN001
    (folder,) = write_run_dir(tmp_path / "run", backward_run, van_params, figures=run_figures())
    assert folder == tmp_path / "run"
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["motor_map.csv", "params.yaml", "power.png", "soc.png", "speed.png", "study_figures.yaml",
                     "summary.json", "timeseries.csv"]
    res = backward_run[0]
    saved = read_summary(folder)
    prov = saved.pop("provenance")  # summary.json alone: the versions, command, vehicle and time of the write
    assert saved == json.loads(to_json(res.summary))
    assert prov["command"] is None and prov["vehicle"] == van_params.name  # written from Python, not the CLI
    table = pd.read_csv(folder / "timeseries.csv")
    assert len(table) == len(res.timeseries) == load_cycle("nedc").duration_s  # one row per 1-s interval
    assert list(table.columns) == list(res.timeseries.columns)
    for col in ("time_s", "speed_kph", "battery_soc"):  # written with 6 significant digits
        np.testing.assert_allclose(table[col], res.timeseries[col], rtol=1e-5, atol=1e-12)
    # the saved parameters load back to the same parameter set (motor map from the checkout)
    assert dump_params(load_run_params(folder)) == dump_params(van_params)


def test_several_results_go_into_one_folder_per_model(backward_run, van_params, tmp_path) -> None:  # noqa: ANN001
    res = backward_run[0]
    other = dataclasses.replace(res, summary={**res.summary, "model": "copy"})
    written = write_run_dir(tmp_path, [res, other], van_params)
    assert written == [tmp_path / "backward", tmp_path / "copy"]
    assert read_summary(tmp_path / "copy")["model"] == "copy"


def test_find_trajectory(tmp_path) -> None:  # noqa: ANN001
    with pytest.raises(TwinInputError, match="has no trajectory.npz"):
        find_trajectory(tmp_path)
    (tmp_path / "forward").mkdir()
    (tmp_path / "forward" / "trajectory.npz").write_bytes(b"x")
    assert find_trajectory(tmp_path) == tmp_path / "forward" / "trajectory.npz"  # `--model both` layout
    (tmp_path / "trajectory.npz").write_bytes(b"x")
    assert find_trajectory(tmp_path) == tmp_path / "trajectory.npz"


def test_read_summary_cases(tmp_path) -> None:  # noqa: ANN001
    assert read_summary(tmp_path) == {}
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(TwinInputError, match="must hold one JSON object"):
        read_summary(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(TwinInputError, match="is not readable JSON"):
        read_summary(tmp_path)


def test_load_run_params_needs_params_yaml(tmp_path) -> None:  # noqa: ANN001
    with pytest.raises(TwinInputError, match="has no params.yaml"):
        load_run_params(tmp_path)


def test_resolve_scene(tmp_path, monkeypatch, root) -> None:  # noqa: ANN001
    monkeypatch.chdir(tmp_path)  # a relative scene is found in the checkout, not only in the working folder
    assert resolve_scene("scenes/dyno.xml", tmp_path).resolve() == (root / "scenes" / "dyno.xml").resolve()
    (tmp_path / "mine.xml").write_text("<mujoco/>")
    assert resolve_scene("mine.xml", tmp_path / "elsewhere") == tmp_path / "mine.xml"
    with pytest.raises(TwinInputError, match="records no scene"):
        resolve_scene(None, tmp_path)
    with pytest.raises(TwinInputError, match="was not found"):
        resolve_scene("scenes/none.xml", tmp_path)
