"""Make the example measured runs in this folder with the twin itself (deterministic):

* measured_nedc.csv + .yaml: the forward (MuJoCo) van at final ratio 4.3 on the NEDC with R83's gears,
  logged at 2 Hz with sensor noise (speed 0.05 km/h, voltage 0.2 V, current 0.5 A, wheel power 50 W)
  and a 1-s dropout of the current at 300 s;
* coastdown_dyno.csv: a coast-down on the twin's dyno from 125 km/h in neutral, 10 Hz, 0.05 km/h noise.

Run from the repository root: python models/van/examples/make_examples.py
"""

from pathlib import Path

import twin
from twin.forward import coastdown, run_forward
from twin.io import write_text
from twin.lab.synthetic import coastdown_frame, measured_frame, write_measured_csv

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent.parent


def main() -> None:
    params = twin.load_vehicle(ROOT / "models" / "van" / "params.yaml", ["driveline.final_drive_ratio=4.3"])
    res = run_forward(params, twin.load_cycle("nedc"), ROOT / "scenes" / "dyno.xml", record_trajectory=False)
    df = measured_frame(res, rate_hz=2.0, seed=11, dropout=("battery_current_a", 300.0, 1.0))
    write_measured_csv(df, HERE / "measured_nedc.csv",
                       "synthetic: the twin's forward model on the NEDC at final ratio 4.3, 2 Hz, with sensor noise "
                       "(made by models/van/examples/make_examples.py)")
    write_text(HERE / "measured_nedc.yaml",
               "# what the CSV cannot say (see twin/lab/measured.py)\n"
               "cycle: nedc              # phases by time\n"
               "final_ratio: 4.3\n"
               "params: ../params.yaml\n"
               "test_mass_kg: 1370\n"
               "ambient_c: 23\n"
               "sample_rate_hz: 2\n"
               "signs: {battery_current: discharge_positive, wheel: traction_positive}\n"
               "description: synthetic run made by the twin's forward model (make_examples.py)\n")
    cd = coastdown(params, ROOT / "scenes" / "dyno.xml", v0_kph=125.0, v1_kph=12.0)
    cdf = coastdown_frame(cd["time_s"], cd["speed_mps"], rate_hz=10.0, noise_kmh=0.05, seed=11)
    write_measured_csv(cdf, HERE / "coastdown_dyno.csv",
                       "synthetic: coast-down of the twin's van on its dyno in neutral from 125 km/h, 10 Hz "
                       "(made by models/van/examples/make_examples.py)")


if __name__ == "__main__":
    main()
