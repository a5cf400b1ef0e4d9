# The figures the study (models/van/README.md, "Reference facts cited") publishes about the GMTA-E1, one home each.
# No model reads them: `twin check`, `twin topspeed`, `twin steady` and `twin report` set the twin's own
# results beside them. params.yaml names this file (stated.figures_file). Every entry is
# {value, source}; the source is the figure, table or section of the paper. Units are in the keys;
# per-cycle figures are keyed by the twin's cycle names, per-axle ones by the final-drive ratio.

final_ratios:
  value: [4.3, 3.54]
  source: Sec. 3 and Fig. 4 (the original axle's final ratio, 4.3, and the new axle's, 3.54)
max_torque_nm:
  value: 691.51
  source: Table 1, "maximum torque" (which shaft is not said)
max_speed_kph:
  value: 117.0
  source: Table 1, "maximum speed"
top_speed_kph_by_final_ratio:
  value: {4.3: 117.0, 3.54: 139.0}
  source: Sec. 6 and Fig. 8 (measured on the chassis dyno, best gear, per final-drive ratio)
motor_voltage_range_v:
  value: [96.0, 220.0]
  source: Sec. 3 (operating region of the electric motor)
soc_end_pct:
  value: {nedc: 95.99, wltc2: 96.36, wltc3b: 91.0}
  source: Sec. 5.2 and Fig. 10 (model, final ratio 4.3, one cycle from full charge)
saving_wh:
  value: {nedc: 10.76, wltc3b: 72.5}
  source: Sec. 7.4 (test, energy of 4.3 minus 3.54 per cycle)
saving_pct:
  value: {nedc: 2.81, wltc3b: 8.28}
  source: Sec. 7.4 (the same savings in per cent, "energy increase on the original ratio")
saving_range_pct:
  value: [3.0, 8.0]
  source: Abstract and Sec. 8 (conclusions), savings of 3.54 against 4.3
model_vs_test_pct:
  value:
    4.3: {wltc2: -2.39, nedc: 6.66}
    3.54: {nedc: 8.29, wltc3b: 11.77}
  source: Sec. 7.4 and Fig. 14 ((model - test) / test, cycle energy)
efficiency_peak_pct_at_kph:
  value: {110: 75.0}
  source: Sec. 7.5 and Fig. 15 (wheel / battery energy at constant speed; "at 110 km/h, the efficiency of the entire powertrain is 75 %, which is the maximum efficiency found in the vehicle")
efficiency_at_least_pct_above_kph:
  value: {80: 60.0}
  source: Sec. 7.5 and Fig. 15 ("efficiencies above 60 % are obtained when exceeding 80 km/h")
efficiency_at_most_pct_below_kph:
  value: {60: 30.0}
  source: Sec. 7.5 and Fig. 15 ("at speeds below 60 km/h, the efficiencies do not exceed 30 %")
wltc3_distance_km:
  value: 27.0
  source: Sec. 5.2
wltc3_max_speed_kph:
  value: 127.0
  source: Sec. 5.2
gears_by_speed_kph:
  value: {20: [1, 2, 3], 40: [2, 3, 4], 60: [3, 4, 5], 80: [4, 5], 90: [4, 5], 100: [5], 110: [5]}
  source: Sec. 7.5 (gears driven at each constant speed, Fig. 13 and 15)
grade_profiles_per_ratio:
  value: 80
  source: Sec. 7.2 and Fig. 12 (160 random-grade runs on WLTC-3, 80 per final ratio)
