# GMTA-E1 electric van: every physical number of the twin has its one home here.
# SI units, the unit is in every key. Provenance of each value: models/van/README.md.
# "T1" = Table 1 of the study, "paper" = its text (both restated in models/van/README.md, "Reference facts
# cited"); "chosen" = not in the study, chosen for physical consistency (reason in the README).
schema_version: 1
name: gmta_e1

environment:
  gravity_mps2: 9.81              # paper Sec. 4.1.1
  air_density_kg_m3: 1.225        # paper Sec. 4.1.2

vehicle:
  mass_kg: 1370.0                 # T1 (test mass; also the dyno inertia setting)
  wheel_radius_m: 0.29            # chosen: tyre dynamic radius
  frontal_area_m2: 2.15           # T1
  drag_coef: 0.436                # T1 (CFD)
  rolling_resistance_coef: 0.015  # T1
  mass_factor_wheels: 1.04        # paper eq. 5, first term (wheels)
  mass_factor_motor_coef: 0.0025  # paper eq. 5, second term coefficient (parts at motor speed)
  driver_mass_kg: 75.0            # GTR 15 Annex 1 / test mass definition: mass minus driver for the PMR

road_load:                        # dyno coefficients F = f0 + f1 v + f2 v^2 (v in m/s)
  f0_n: null                      # null: derived from the paper, mu_rr m g (eq. 1)
  f1_n_per_mps: 0.0               # the paper has no linear term
  f2_n_per_mps2: null             # null: derived from the paper, rho Cd A / 2 (eq. 2)

driveline:
  gear_ratios: [3.636, 1.9641, 1.428, 1.0, 0.801]   # T1, 1st..5th
  final_drive_ratio: 4.3          # T1 (original axle); 3.54 is the improved axle
  gearbox_efficiency: 0.95        # T1
  final_drive_efficiency: 0.95    # T1
  gearbox_output_inertia_kg_m2: 0.001   # chosen: small, keeps MuJoCo's mass matrix regular
  carrier_inertia_kg_m2: 0.002          # chosen: small, idem

motor:
  rated_power_w: 11185.5          # 15 hp (paper Sec. 3)
  rated_speed_rad_s: 183.25957145940458   # chosen: 1750 rpm, the rated (continuous) point of the loss-model calibration
  peak_power_w: 25920.0           # T1
  peak_torque_nm: 137.5           # chosen: 25.92 kW reached at 1800 rpm (4-pole, 60 Hz)
  max_speed_rad_s: 386.0          # chosen: 117 km/h top speed (T1) in 5th at final ratio 4.3
  regen_peak_torque_nm: 137.5     # chosen: symmetric induction machine
  regen_peak_power_w: 25920.0     # chosen: idem
  speed_limit_taper_fraction: 0.02   # chosen: above max_speed_rad_s the torque falls to 0 over 2 % of it
  loss_source: map                # map: read map_file | model: loss_model on map_grid, in memory (calibration)
  map_file: motor_map.csv         # loss map, speed x torque, both quadrants (relative to this file), generated
                                  # from loss_model on map_grid by make_motor_map.py; measured alternatives:
                                  # maps/mc_ac25.csv, maps/mc_ac30.csv, maps/mc_ac83.csv (maps/README.md)
  map_grid:                       # chosen: covers the envelope (386 rad/s, +-137.5 N m) with a small margin
    speed_max_rad_s: 400.0        # speeds 0..400 rad/s ...
    speed_points: 41              # ... in 10 rad/s steps
    torque_max_nm: 140.0          # torques -140..+140 N m ...
    torque_points: 57             # ... in 5 N m steps
  loss_model:                     # induction motor + inverter loss model, DC bus to shaft (MOTOR.md)
    pole_pairs: 2                 # P Sec. 3: four poles
    n_phases: 3                   # P Sec. 3: three phases
    base_speed_rad_s: 188.5       # chosen: 1800 rpm, the envelope corner peak_power_w / peak_torque_nm (188.51; `twin check` checks it)
    torque_constant_nm_per_a: 0.46        # chosen: 137.5 N m at about 300 A RMS
    magnetising_current_a: 45.0           # chosen: about a third of the rated current
    stator_resistance_ohm: 0.0028         # calibrated: rated-point efficiency 0.892 (R_s = R_r)
    rotor_resistance_ohm: 0.0028          # calibrated: idem
    inverter_threshold_v: 0.8             # chosen: knee voltage plus switching
    hysteresis_w_per_hz: 6.4              # chosen: 530 W iron loss at 58 Hz, 70 % hysteresis at 60 Hz
    eddy_w_per_hz2: 0.046                 # chosen: idem, 30 % eddy at 60 Hz
    friction_w_per_rad_s: 0.2             # chosen: friction + windage 137 W at 1750 rpm
    windage_w_s2_per_rad2: 0.003          # chosen: idem (windage-dominated)
    fixed_loss_w: 75.0                    # chosen: controls, gate drives, sensors (50-100 W)

battery:
  nominal_voltage_v: 105.0        # T1 ("E0"; read as the nominal voltage, see README)
  max_capacity_ah: 304.0          # T1
  internal_resistance_ohm: 0.07   # T1
  nominal_current_a: 160.0        # T1
  exponential_voltage_v: 106.0    # T1 ("alpha")
  exponential_capacity_ah: 260.0  # T1 ("beta")
  full_voltage_v: 122.2           # chosen: 1.164 V_nom (Simulink Li-ion example ratio)
  nominal_capacity_ah: 275.0      # chosen: 0.904 Q, between Q_exp and Q
  response_time_s: 10.0           # paper Sec. 4.2 (tau of the filtered current)
  rated_energy_kwh: 32.0          # T1 (check: 105 V x 304 Ah = 31.9 kWh)
  soc_initial: 1.0                # T1
  soc_max: 1.0                    # chosen: no charging above full
  soc_min: 0.0                    # chosen: range test ends here at the latest
  min_voltage_v: 90.0             # chosen: cut-off
  max_voltage_v: 140.0            # chosen: above the open-circuit voltage at full charge (E0 + A = 133.5 V)
  max_discharge_current_a: 350.0  # chosen
  max_charge_current_a: 200.0     # chosen

braking:
  regen_share: 1.0                # share of the braking demand offered to regeneration (1 = regen first)
  regen_fade_start_kph: 10.0      # chosen: regeneration starts to fade below 10 km/h ...
  regen_fade_end_kph: 3.0         # ... and is gone at 3 km/h (friction brakes stop the van)
  friction_max_decel_mps2: 9.81   # chosen: friction brakes decelerate the van at up to 1 g (forward model)

gears:
  strategy: auto                  # auto (nedc on NEDC, schedule elsewhere) | nedc | schedule | optimal | fixed:N
  upshift_kph: [15.0, 35.0, 50.0, 70.0]     # schedule: the NEDC shift points
  downshift_kph: [10.0, 25.0, 40.0, 60.0]   # schedule: hysteresis below them
  shift_time_s: 0.5               # forward model: torque interruption per shift
  min_dwell_s: 2.0                # forward model: shortest time between shifts (optimal strategy: both models)
  optimal_margin_w: 100.0         # optimal: battery-power saving needed to leave a feasible gear
  standstill_kph: 0.5             # schedule: below this speed 1st gear is held (ready to pull away)
  neutral_spin_down_s: 1.0        # forward model: in neutral with no gear to come, rotor to rest in ~this time

driver:                           # forward model PI driver (controllers/pi_driver.py)
  kp_n_per_mps: 3000.0
  ki_n_per_m: 300.0
  lookahead_s: 0.5
  feedforward: true
  integrator_limit_n: 3000.0

simulation:                       # forward model
  timestep_s: 0.05
  control_dt_s: 0.05
  standstill_mps: 0.05            # below this the absorber's constant term and the brakes fade to zero

stated:                           # the study's published figures, kept only to compare the twin with them
  figures_file: study_figures.yaml   # each figure with its source in the paper (relative to this file)
