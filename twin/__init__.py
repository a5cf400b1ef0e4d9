"""twin: a digital twin of the GMTA-E1 electric van on a chassis dynamometer."""

__version__ = "0.1.0"

from twin.api import run  # noqa: E402
from twin.backward import run_backward, sweep_backward  # noqa: E402
from twin.config import load_vehicle  # noqa: E402
from twin.cycles import load_cycle  # noqa: E402

__all__ = ["__version__", "load_cycle", "load_vehicle", "run", "run_backward", "sweep_backward"]
