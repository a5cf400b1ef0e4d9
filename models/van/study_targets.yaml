# The study's figures (models/van/README.md, "Reference facts cited") as scalar targets for `twin calibrate --targets`.
# The numbers live in study_figures.yaml (one home each; `figure:` names the entry and key); this file
# adds what each figure means for the twin (kind and conditions), the uncertainty `sigma` it can be held
# to, and why. `not_used` lists every other figure of study_figures.yaml and why it is no target.
# Fitted with this file: study_fit.yaml (its header says how). The shipped van (params.yaml) is never
# tuned to these figures.
#
# Qualitative statements are no targets (no number to hold them to): Fig. 7 (model: lower ratios use
# less energy, except on WLTC-2), Fig. 10 (model: SOC higher with 3.54 on every cycle), Fig. 12 (grades:
# less energy with 3.54), Fig. 13 (energy in one minute: similar at low speed, lower with 3.54 at high
# speed). Fig. 7, 12 and 13 give no number in the text at all; the curves themselves are not published
# as data.
#
# Uncertainties (sigma), in the units of the target:
# * top speed, 2 km/h: whole km/h measured on the dyno, and a real drive's speed limit is a taper where the
#   twin's backward search has a sharp limit (the forward twin reaches 119.3 km/h where the backward
#   search gives 117.0 with the same envelope).
# * SOC at the end of a cycle, 12 % of the SOC the cycle uses: these are the study's *model* results
#   (Fig. 10), and its model differs from its own tests by up to +11.8 % of the cycle energy (Fig. 14);
#   NEDC 12 % of 4.01 = 0.48, WLTC-2 12 % of 3.64 = 0.44, WLTC-3 12 % of 9.0 = 1.08 (also covers the
#   rounding of "91 %").
# * savings (test, Sec. 7.4): each is the difference of two measured cycles; with 1 % repeatability
#   per measured cycle energy (driven trace within its tolerance band, DAQ integration) the difference
#   has sqrt(2) x 1 % = 1.4 % of the cycle energy: 1.4 percentage points on the savings in per cent, and
#   in Wh 1.4 % of the energy the study's own saving / percentage implies (NEDC 10.76 / 2.81 % = 383 Wh
#   -> 5.4 Wh; WLTC-3 72.5 / 8.28 % = 876 Wh -> 12.3 Wh). The Wh and % figures of one cycle come from the
#   same two runs: together they say the saving and the energy level.
# * efficiency at constant speed (Fig. 15), 3 percentage points: the text rounds to tens ("above 60 %",
#   "do not exceed 30 %") and whole per cent ("75 %"), read off a plot of one-minute means.
figures_file: study_figures.yaml
targets:
  # Fig. 8, Sec. 6: top speed on the dyno, best gear, per axle (the dyno applies its road load)
  - {kind: top_speed_kmh, fr: 4.3, gear: best, figure: [top_speed_kph_by_final_ratio, 4.3], sigma: 2.0,
     source: "Sec. 6, Fig. 8 (measured)"}
  - {kind: top_speed_kmh, fr: 3.54, gear: best, figure: [top_speed_kph_by_final_ratio, 3.54], sigma: 2.0,
     source: "Sec. 6, Fig. 8 (measured)"}
  # Fig. 10, Sec. 5.2: SOC after one cycle from full charge, 4.3 axle (the study's model)
  - {kind: soc_end_pct, cycle: nedc, fr: 4.3, figure: [soc_end_pct, nedc], sigma: 0.48,
     source: "Sec. 5.2, Fig. 10 (model)"}
  - {kind: soc_end_pct, cycle: wltc2, fr: 4.3, figure: [soc_end_pct, wltc2], sigma: 0.44,
     source: "Sec. 5.2, Fig. 10 (model)"}
  - {kind: soc_end_pct, cycle: wltc3b, fr: 4.3, figure: [soc_end_pct, wltc3b], sigma: 1.08,
     source: "Sec. 5.2, Fig. 10 (model)"}
  # Fig. 14, Sec. 7.4: measured savings of 3.54 against 4.3
  - {kind: saving_wh, cycle: nedc, fr_from: 4.3, fr_to: 3.54, figure: [saving_wh, nedc], sigma: 5.4,
     source: "Sec. 7.4, Fig. 14 (test)"}
  - {kind: saving_wh, cycle: wltc3b, fr_from: 4.3, fr_to: 3.54, figure: [saving_wh, wltc3b], sigma: 12.3,
     source: "Sec. 7.4, Fig. 14 (test)"}
  - {kind: saving_pct, cycle: nedc, fr_from: 4.3, fr_to: 3.54, figure: [saving_pct, nedc], sigma: 1.4,
     source: "Sec. 7.4, Fig. 14 (test)"}
  - {kind: saving_pct, cycle: wltc3b, fr_from: 4.3, fr_to: 3.54, figure: [saving_pct, wltc3b], sigma: 1.4,
     source: "Sec. 7.4, Fig. 14 (test)"}
  # WLTC-2's saving is not given; the abstract's range covers every cycle driven
  - {kind: saving_pct, cycle: wltc2, fr_from: 4.3, fr_to: 3.54, side: within, figure: saving_range_pct,
     sigma: 1.4, source: "Abstract, Sec. 8 (savings between 3 % and 8 % on the cycles used)"}
  # Fig. 15, Sec. 7.5: efficiency (wheel / battery) at constant speed, the best of the gears driven there
  - {kind: efficiency_pct, speed_kmh: 20, gear: tested, fr: 4.3, side: at_most,
     figure: [efficiency_at_most_pct_below_kph, 60], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 20, gear: tested, fr: 3.54, side: at_most,
     figure: [efficiency_at_most_pct_below_kph, 60], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 40, gear: tested, fr: 4.3, side: at_most,
     figure: [efficiency_at_most_pct_below_kph, 60], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 40, gear: tested, fr: 3.54, side: at_most,
     figure: [efficiency_at_most_pct_below_kph, 60], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 90, gear: tested, fr: 4.3, side: at_least,
     figure: [efficiency_at_least_pct_above_kph, 80], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 90, gear: tested, fr: 3.54, side: at_least,
     figure: [efficiency_at_least_pct_above_kph, 80], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 100, gear: tested, fr: 4.3, side: at_least,
     figure: [efficiency_at_least_pct_above_kph, 80], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 100, gear: tested, fr: 3.54, side: at_least,
     figure: [efficiency_at_least_pct_above_kph, 80], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  - {kind: efficiency_pct, speed_kmh: 110, gear: tested, fr: 4.3, side: at_least,
     figure: [efficiency_at_least_pct_above_kph, 80], sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
  # the maximum: with 3.54, which the text says is the more efficient axle at high speed
  - {kind: efficiency_pct, speed_kmh: 110, gear: tested, fr: 3.54, figure: [efficiency_peak_pct_at_kph, 110],
     sigma: 3.0, source: "Sec. 7.5, Fig. 15"}
not_used:
  - figure: final_ratios
    why: the two axles the study compares; they say which ratios the studies and the report run, not a result
  - figure: max_torque_nm
    why: a Table 1 input of unstated shaft, read into the envelope of params.yaml (twin check); not a result
  - figure: max_speed_kph
    why: Table 1's top speed is the 4.3 axle's measured 117 km/h, already a target (top_speed_kph_by_final_ratio)
  - figure: motor_voltage_range_v
    why: the drive's operating range, an input; the pack never reaches 220 V (twin check)
  - figure: model_vs_test_pct
    why: compares the study's model with its own tests and gives neither energy; the twin can be only one of the two
  - figure: wltc3_distance_km
    why: a property of the published trace (tests/unit/test_cycles.py), not of the van
  - figure: wltc3_max_speed_kph
    why: a property of the published trace, not of the van
  - figure: gears_by_speed_kph
    why: conditions, not a result - the gears of the efficiency targets (gear tested)
  - figure: grade_profiles_per_ratio
    why: the number of random grade profiles the study drew (Fig. 12), no measured figure
