# what the CSV cannot say (see twin/lab/measured.py)
cycle: nedc              # phases by time
final_ratio: 4.3
params: ../params.yaml
test_mass_kg: 1370
ambient_c: 23
sample_rate_hz: 2
signs: {battery_current: discharge_positive, wheel: traction_positive}
description: synthetic run made by the twin's forward model (make_examples.py)
