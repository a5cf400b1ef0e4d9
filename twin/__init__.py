"""twin: a digital twin of the GMTA-E1 electric van on a chassis dynamometer."""

__version__ = "0.1.0"

from twin.api import answer, compare, grades, range_test, run, steady, sweep, topspeed  # noqa: E402
from twin.api import range_test as range  # noqa: E402,A001 - `twin.range`, as the CLI's `twin range`
from twin.backward import run_backward, sweep_backward  # noqa: E402
from twin.config import load_vehicle  # noqa: E402
from twin.cycles import load_cycle  # noqa: E402

__all__ = ["__version__", "answer", "compare", "grades", "load_cycle", "load_vehicle", "range", "range_test", "run",
           "run_backward", "steady", "sweep", "sweep_backward", "topspeed"]
