# The van's pack as PyBaMM sees it: a cell-equivalent layout of one PyBaMM parameter set's cell.
#
# The study gives the pack only as a whole (Table 1: 105 V nominal, 304 Ah, 32 kWh, Li-ion); it names no
# cell. To hand the pack's load to an electrochemical cell model, the pack is read as cells_in_series x
# cells_in_parallel identical cells of the named parameter set. Every number here is a choice (S = how it
# was chosen); `twin export pybamm` and `twin pybamm` read this file, nothing else does.
parameter_set: Chen2020          # PyBaMM's LG M50 (21700, NMC811/graphite-SiOx, 5.0 Ah nominal, 2.5-4.2 V)
model: SPMe                      # PyBaMM model: SPMe (fast, the default) or DFN
cells_in_parallel: 61            # S: 304 Ah / 5.0 Ah = 60.8, rounded up (the pack's capacity at least reached)
cells_in_series: 32              # S: the pack's open-circuit voltage at full charge, E0 + A = 133.5 V, over the
                                 #    cell's 4.2 V at 100 % SOC = 31.8, rounded (32 x 4.2 V = 134.4 V)
ambient_temperature_c: 25.0      # S: the ambient of PyBaMM's Chen2020 set (298.15 K); the WLTP type 1 test runs at
                                 #    23 degC nominal (GTR 15), 2 K below: within that test's tolerance band
thermal: lumped                  # PyBaMM thermal option: one cell temperature, heat to the ambient
initial_soc: 0.95                # S: the cell's SOC at the start ('run': the run's own). The van starts full
                                 #    (battery.soc_initial 1.0) and the twin's pack takes regeneration up to
                                 #    battery.max_voltage_v = 140 V (4.375 V a cell); a Chen2020 cell at 100 % SOC
                                 #    reaches its 4.2 V upper cut-off at WLTC-1's first braking (24.7 s) and PyBaMM
                                 #    stops there. At 95 % every WLTC-1 pulse stays below 4.2 V (highest 4.147 V).
