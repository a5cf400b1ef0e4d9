"""What the twin prints and draws says what it means: units in headers, differences only where they mean
something, the report's text without Markdown, the forward speed plot shading what the van cannot follow."""

from __future__ import annotations

import numpy as np
import pytest

from twin import api
from twin.plots import speed_figure
from twin.report import format_summaries


def _summary(model: str, **kw) -> dict:  # noqa: ANN003
    base = {"model": model, "cycle": "nedc", "final_ratio": 4.3, "energy_battery_net_wh": 100.0,
            "audit_residual_pct": 1e-14, "runtime_s": 0.01, "soc_end": 0.95}
    return {**base, **kw}


def test_the_difference_column_shows_only_meaningful_differences() -> None:
    table = format_summaries([_summary("backward"), _summary("forward", energy_battery_net_wh=101.0,
                                                             audit_residual_pct=0.05, runtime_s=4.0, soc_end=0.94)],
                             difference=True)
    rows = {line.split("  ")[0]: line for line in table.splitlines()}
    assert rows["internal (cell) energy, net [Wh]"].rstrip().endswith("+1 (+1.00 %)")
    assert rows["energy audit residual [%]"].rstrip().endswith("5.00e-02")  # no difference: two noises
    assert rows["run time [s]"].rstrip().endswith("4.000")
    assert "%" not in rows["SOC end [%]"].split("95.000")[-1].replace("[%]", "")  # a percentage: absolute only


def test_study_tables_carry_units_and_say_when_they_show_a_subset(van_params) -> None:  # noqa: ANN001
    from twin.cycles import load_cycle
    from twin.studies import sweep

    res = sweep.run_sweep(van_params, [load_cycle("nedc")], [3.0 + 0.1 * k for k in range(21)])
    text = sweep.format_text(res)
    for head in ("final ratio", "at the terminals [Wh/km]", "terminals [Wh]", "internal (cells) [Wh/km]",
                 "internal loss [Wh]", "SOC end [%]", "cannot follow [s]"):
        assert head in text
    assert "12 of 22 ratios shown, the study's 4.3 and 3.54 among them" in text  # 3.54 added, 4.3 on the grid
    small = sweep.format_text(sweep.run_sweep(van_params, [load_cycle("nedc")], [4.3, 3.54]))
    assert "ratios shown" not in small


def test_report_html_has_no_markdown_and_no_unmeasured_claim() -> None:
    from twin.studies import report

    assert report._inline("run `twin compare` <now>") == "run <code>twin compare</code> &lt;now&gt;"
    src = open(report.__file__, encoding="utf-8").read()
    assert "about 1 %" not in src


def test_forward_speed_plot_shades_where_the_van_cannot_follow(van_params, tmp_path) -> None:  # noqa: ANN001
    path = tmp_path / "steep.csv"  # 0 -> 100 km/h in 5 s: far beyond the van's 25.9 kW
    path.write_text("time_s,speed_kmh\n" + "".join(f"{k},{min(20 * k, 100)}\n" for k in range(16)))
    (fwd,) = api.run("dyno", str(path), van_params, model="forward")
    assert fwd.series["infeasible"].any()
    assert fwd.summary["trace"]["infeasible_s"] == pytest.approx(np.count_nonzero(fwd.series["infeasible"]) * 0.05, rel=1e-12)
    fig = speed_figure(fwd.series)
    labels = [h.get_label() for h in fig.axes[0].get_legend_handles_labels()[0]]
    assert "cannot follow" in labels


def test_standstill_reads_0_0_not_minus_0_0() -> None:
    from twin.render.overlay import _no_negative_zero

    assert f"{_no_negative_zero(-0.04, 1):6.1f}" == "   0.0"
    assert f"{_no_negative_zero(-0.06, 1):.1f}" == "-0.1"  # a real negative value stays
    assert f"{-0.04:6.1f}" == "  -0.0"  # what plain formatting prints


def test_the_speed_strip_draws_only_time_labels_that_fit_the_window_whole() -> None:
    """The time labels are written per frame, each only where the window holds it whole: a label the left or
    right edge would cut is left out (issue 12: "the speed strip's time labels are cut at both edges"), and
    none is cut at a chunk boundary either, because the chunks no longer carry labels."""
    from twin.render import overlay as ov

    n = 2001
    t = np.linspace(0.0, 200.0, n)
    sig = ov.OverlaySignals(time_s=t, speed_ref_mps=np.full(n, 100 / 3.6), speed_mps=np.full(n, 100 / 3.6),
                            gear=np.full(n, 5), motor_speed_rad_s=np.zeros(n), motor_torque_nm=np.zeros(n),
                            battery_soc=np.ones(n), battery_power_w=np.zeros(n), phase=None, title="")
    pps = 20.0
    strip = ov._SpeedStrip(sig, 200, pps, 120.0, 0.0, 200.0, 14.0)
    width = int(60.0 * pps)
    label_w = lambda text: 10 * len(text)  # noqa: E731 - "60 s" is 40 px wide, 20 px each side of its time
    col60 = strip.col(60.0)
    # the window starts 10 px right of the "60 s" label's centre: that label would be cut, it is left out
    left = int(round(col60 + 10))
    texts = [text for _, text in strip.labels_in(left, width, label_w)]
    assert "60 s" not in texts and texts == ["90 s"]
    # 20 px left of its centre: the whole label fits, at x = 20
    left = int(round(col60 - 20))
    got = {text: x for x, text in strip.labels_in(left, width, label_w)}
    assert got["60 s"] == pytest.approx(20.0, abs=1e-6)
    # the right edge: a window ending 10 px past the "90 s" centre cuts it
    left = int(round(strip.col(90.0) + 10 - width))
    labels = strip.labels_in(left, width, label_w)
    assert "90 s" not in [text for _, text in labels] and labels
    for x, text in labels:
        assert x - 0.5 * label_w(text) >= 0 and x + 0.5 * label_w(text) <= width
