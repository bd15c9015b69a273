"""The named choices of the package: governor modes, allocators, control laws, timing policies.

Each kind of choice is one :class:`Registry`, the one place its names are written: the parameter
specs take their ``choices`` from it (so an unknown name is refused when the parameter is set,
with the list of the known ones), the kernels take their integer codes from it, the programs
take their option lists from it, and ``docs/nodes.md``'s table of choices is generated from it
(:func:`choices_markdown`; ``test/test_registries.py`` fails when the page differs).

A registry holds names and their meaning only.  The code that implements a name lives where
that kind of thing is computed, in a table of its own keyed by the same names (governor modes:
``governor.MODE_FILTERS``; control laws, allocators and observer flows:
``controller.IMPLEMENTED_CONTROL_LAWS``, ``IMPLEMENTED_ALLOCATORS``,
``IMPLEMENTED_OBSERVER_FLOWS``; prediction disturbances: ``governor.IMPLEMENTED_DISTURBANCES``);
:meth:`Registry.require_implemented` refuses a name without one, and ``test_registries.py``
checks that both tables hold the same names, so a name added here alone fails a test instead of
running as another.  The timing modes are still implemented by branches in the nodes (and the
plant's two steppers in ``loop/plant_steppers.py``), not by a table of policy objects.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from hydro_press_control.errors import ParameterError


@dataclass(frozen=True)
class Choice:
    """One named choice: its name, its code in the compiled kernels, what it does."""

    name: str
    code: int
    summary: str


class Registry:
    """An ordered table of named choices of one parameter (the first is not a default).

    Parameters
    ----------
    parameter : str
        The parameter that takes the names, ``node.name`` (for the messages).
    choices : iterable of (name, summary)
        The names in order, each with a one-line summary; a name's code is its position.
    """

    def __init__(self, parameter: str, choices: Iterable[tuple[str, str]]) -> None:
        self.parameter = parameter
        self.choices = tuple(
            Choice(name, code, summary) for code, (name, summary) in enumerate(choices)
        )
        self.names: tuple[str, ...] = tuple(c.name for c in self.choices)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"{parameter}: a name is listed twice in {self.names}")
        self._codes = {c.name: c.code for c in self.choices}

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __contains__(self, name: object) -> bool:
        return name in self._codes

    def __len__(self) -> int:
        return len(self.names)

    def known(self) -> str:
        """The names, comma-separated (for messages and ``--help``)."""
        return ", ".join(self.names)

    def check(self, name: str, where: str | None = None) -> str:
        """``name`` if it is known; else :class:`ParameterError` naming the known ones."""
        if name not in self._codes:
            raise ParameterError(
                f"{where or self.parameter} = {name!r} must be one of {self.known()}"
            )
        return name

    def code(self, name: str) -> int:
        """The kernels' integer code of ``name`` (refused if unknown)."""
        return self._codes[self.check(name)]

    def require_implemented(self, implemented: Iterable[str], where: str) -> None:
        """Refuse a registry whose names and the implementations in ``where`` differ."""
        have = set(implemented)
        missing = [n for n in self.names if n not in have]
        extra = sorted(have - set(self.names))
        if missing or extra:
            raise ParameterError(
                f"{self.parameter}: {where} implements {', '.join(sorted(have)) or 'nothing'}; "
                + (f"no implementation of {', '.join(missing)}" if missing else "")
                + ("; " if missing and extra else "")
                + (f"not in the registry: {', '.join(extra)}" if extra else "")
            )

    def markdown_rows(self) -> list[str]:
        """One Markdown table row per name: parameter, name, summary."""
        return [f"| `{self.parameter}` | `{c.name}` | {c.summary} |" for c in self.choices]


GOVERNOR_MODES = Registry(
    "reference_governor.mode",
    (
        ("smooth", "the paper's smooth reference governor (26)-(27): rate limiter + bisection"),
        ("nominal", "the reference governor (23)-(25): lowpass filter + bisection"),
        ("lowpass", "the first-order setpoint filter alone (the paper's LPF baseline)"),
        ("none", "the setpoint as it is (clamped to the setpoint range)"),
    ),
)
ALLOCATORS = Registry(
    "pressure_controller.allocator",
    (
        ("midrange", "the paper's mid-range split (17): the pump takes the filtered flow"),
        (
            "constraint_aware",
            "pump share limited to (24); the valve makes up what the measured swashplate does "
            "not deliver, limited to (24)",
        ),
    ),
)
CONTROL_LAWS = Registry(
    "pressure_controller.control_law",
    (
        ("dob", "the DOB law (12), (16) with the allocator"),
        (
            "pid_ff",
            "the baseline: saturated PID on the valve in flow units, the pump fed forward",
        ),
    ),
)
OBSERVER_FLOWS = Registry(
    "pressure_controller.observer_flow",
    (
        ("demand", "(12) driven by the demanded flow Q_in,d (the paper)"),
        ("measured", "(12) driven by the flow of the measured swashplate and spool"),
        ("limited", "(12) driven by the measured swashplate and the valve command as limited"),
    ),
)
PREDICTION_DISTURBANCES = Registry(
    "reference_governor.prediction_disturbance",
    (
        ("zero", "the predicted plant has no disturbance"),
        ("observer", "the observer's d_hat, held over the horizon"),
        (
            "flow_balance",
            "d_hat less the actuators' flow error (measured minus demanded inflow), held",
        ),
    ),
)
TIMING_MODES = Registry(
    "timing_mode",
    (
        (
            "lockstep",
            "the plant is the time source: step k from the inputs stamped t_k (runs equal "
            "simulate() to 1e-12)",
        ),
        ("realtime", "each node on its own wall-clock timer, with the freshest inputs"),
    ),
)

#: Every registry, in the order of the docs' table.
REGISTRIES: tuple[Registry, ...] = (
    GOVERNOR_MODES,
    CONTROL_LAWS,
    ALLOCATORS,
    OBSERVER_FLOWS,
    PREDICTION_DISTURBANCES,
    TIMING_MODES,
)


def choices_markdown() -> str:
    """The table of every named choice (``docs/nodes.md``, between its markers)."""
    rows = ["| parameter | name | what it does |", "|---|---|---|"]
    for registry in REGISTRIES:
        rows += registry.markdown_rows()
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    print(choices_markdown(), end="")
