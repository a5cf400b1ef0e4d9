"""twin: a digital twin of the GMTA-E1 electric van on a chassis dynamometer."""

__version__ = "0.1.0"
