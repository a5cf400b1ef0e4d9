"""Exception types. The CLI turns every `TwinInputError` into one line on stderr and exit code 2."""


class TwinInputError(ValueError):
    """Bad user input: a parameter file, a cycle, a scene, a command-line value.

    The message must name the offending item (file, dotted key, column, joint) and say what is wrong.
    """


class SimulationError(RuntimeError):
    """The physics engine reported a problem (instability, bad acceleration) during a run."""


class ResultRefused(SimulationError):
    """A computation ran to its end but its result fails its own check (a dyno setting that did not
    converge, a calibration the forward model contradicts): nothing is written, exit status 3."""
