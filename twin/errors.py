"""Exception types. The CLI turns every `TwinInputError` into one line on stderr and exit code 2.

A library error names the *parameter* that brought the bad value (`param("fps")` in its message); the
library's text shows the parameter's name, and the command line shows its flag instead, from the one
table `twin.cli.flags.FLAGS` (`TwinInputError.text(name_of)`). So the library knows nothing of the CLI's
option names, and a command-line user still reads the flag he typed.
"""

from __future__ import annotations

from collections.abc import Callable

_MARK = "\x1f"  # unit separator: never typed by a user, so a marked name cannot come from a value


def param(name: str) -> str:
    """A parameter named in an error message: shown as `name` by the library, as its flag by the CLI."""
    return f"{_MARK}{name}{_MARK}"


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (or its type name), for one-line errors."""
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


class TwinInputError(ValueError):
    """Bad user input: a parameter file, a cycle, a scene, a command-line value.

    The message must name the offending item (file, dotted key, column, joint, or the parameter, marked
    with `param`) and say what is wrong.
    """

    def __init__(self, message: object = "") -> None:
        self.template = str(message)
        super().__init__(self.text())

    def __reduce__(self):  # noqa: ANN204 - keeps the template through pickling (process pools, Dask)
        return type(self), (self.template,)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The parameters the message names, in order."""
        return tuple(self.template.split(_MARK)[1::2])

    def text(self, name_of: Callable[[str], str] | None = None) -> str:
        """The message with each named parameter written by `name_of` (default: its name)."""
        parts = self.template.split(_MARK)
        parts[1::2] = [name_of(p) if name_of is not None else p for p in parts[1::2]]
        return "".join(parts)


class SimulationError(RuntimeError):
    """The physics engine reported a problem (instability, bad acceleration) during a run."""


class ResultRefused(SimulationError):
    """A computation ran to its end but its result fails its own check (a dyno setting that did not
    converge, a calibration the forward model contradicts): nothing is written, exit status 3."""
