"""Parameter sets of the plant, the controller, the governor and the profile publisher.

Each set is a frozen dataclass whose fields carry a :class:`ParamSpec` (unit, description, allowed
range).  The values themselves live in one place, the package's ROS-format YAML files in
``config/`` (``node_name: ros__parameters: ...``), whose comments give the reason for each value;
``XParameters.default()`` loads them.  The nodes declare their ROS parameters from the same specs,
so a value is checked the same way at start-up, on ``ros2 param set`` and offline.

The plant's and the controller's sets are separate on purpose: the controller and the governor's
prediction use the controller's *nominal* model, the plant its *true* one, so model mismatch can be
studied by editing one file.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from hydro_press_control.errors import ParameterError as ParameterError
from hydro_press_control.records import CONSTRAINED, ConstraintLimits
from hydro_press_control.registries import ALLOCATORS as ALLOCATORS
from hydro_press_control.registries import CONTROL_LAWS as CONTROL_LAWS
from hydro_press_control.registries import GOVERNOR_MODES as GOVERNOR_MODES
from hydro_press_control.registries import OBSERVER_FLOWS as OBSERVER_FLOWS
from hydro_press_control.registries import PREDICTION_DISTURBANCES as PREDICTION_DISTURBANCES
from hydro_press_control.registries import TIMING_MODES as TIMING_MODES
from hydro_press_control.rk4 import rk4_amplification as rk4_amplification
from hydro_press_control.rk4 import rk4_stable as rk4_stable
from hydro_press_control.rk4 import rk4_substeps_needed as rk4_substeps_needed
from hydro_press_control.ros_yaml import (
    check_structure,
    dump_parameters,
    load_parameter_file,
    sections_for,
)

PACKAGE_NAME = "hydro_press_control"


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one parameter.

    Attributes
    ----------
    name : str
        Parameter name, as in the YAML file and on ``ros2 param``.
    kind : type
        ``float``, ``int``, ``str``, ``bool`` or ``tuple`` (a string array: a tuple of str).
    unit : str
        Unit of the value ("-" for dimensionless).
    description : str
        What the value is (with the paper's symbol where it has one).
    minimum, maximum : float or None
        Inclusive range for numbers.
    choices : tuple of str or None
        Allowed values for strings.
    read_only : bool
        A node cannot change it after start-up (``ros2 param set`` is refused).
    """

    name: str
    kind: type
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def describe_range(self) -> str:
        """Human-readable allowed range, e.g. ``[1, 1e+06] kg``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        if self.kind is tuple:
            return "a list of strings"
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        return f"[{lo}, {hi}] {self.unit}".rstrip()

    def check(self, value: Any, where: str = "") -> Any:
        """Return ``value`` converted to the spec's kind, or raise :class:`ParameterError`."""
        label = f"{where}.{self.name}" if where else self.name
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{label} = {value!r} must be true or false")
            return value
        if self.kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{label} = {value!r} must be a string")
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f"{label} = {value!r} must be {self.describe_range()}")
            return value
        if self.kind is tuple:
            if value is None:  # a string array declared without a value (rclpy: not set)
                return ()
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                raise ParameterError(f"{label} = {value!r} must be a list of strings")
            return tuple(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{label} = {value!r} must be a number in {self.describe_range()}")
        if self.kind is int:
            if isinstance(value, float):
                if not value.is_integer():
                    raise ParameterError(f"{label} = {value!r} must be an integer")
                value = int(value)
        else:
            value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{label} = {value!r} must be finite, in {self.describe_range()}")
        if (self.minimum is not None and value < self.minimum) or (
            self.maximum is not None and value > self.maximum
        ):
            raise ParameterError(
                f"{label} = {value!r} is out of range {self.describe_range()} ({self.description})"
            )
        return value


def _p(
    unit: str,
    description: str,
    minimum: float | None = None,
    maximum: float | None = None,
    kind: type = float,
    choices: tuple[str, ...] | None = None,
    read_only: bool = False,
) -> Any:
    """A dataclass field carrying its :class:`ParamSpec` pieces as metadata."""
    return field(
        metadata={
            "kind": kind,
            "unit": unit,
            "description": description,
            "minimum": minimum,
            "maximum": maximum,
            "choices": choices,
            "read_only": read_only,
        }
    )


# --------------------------------------------------------------------------------------------
# Finding and reading the YAML files
# --------------------------------------------------------------------------------------------


def _candidate_config_dirs() -> list[Path]:
    here = Path(__file__).resolve().parent
    candidates: list[Path] = []
    env = os.environ.get("HYDRO_PRESS_CONFIG_DIR")
    if env:
        candidates.append(Path(env))
    try:  # a colcon or apt install: the ament index knows the share directory
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            candidates.append(Path(get_package_share_directory(PACKAGE_NAME)) / "config")
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass
    except ImportError:
        pass
    # <prefix>/lib/pythonX.Y/site-packages/hydro_press_control -> <prefix>/share/<pkg>/config
    for prefix in (here.parents[3] if len(here.parents) > 3 else None, Path(sys.prefix)):
        if prefix is not None:
            candidates.append(prefix / "share" / PACKAGE_NAME / "config")
    candidates.append(here.parent / "config")  # source tree / pip install -e
    return candidates


@cache
def config_dir() -> Path:
    """Directory of the package's YAML files.

    Looks in ``$HYDRO_PRESS_CONFIG_DIR``, the ament index (colcon or apt install), the install
    prefix's ``share/hydro_press_control/config`` (pip install) and the source tree (pip install
    -e), in that order.
    """
    for candidate in _candidate_config_dirs():
        if (candidate / "plant.yaml").is_file():
            return candidate
    searched = ", ".join(str(c) for c in _candidate_config_dirs())
    raise ParameterError(f"cannot find the package's config directory; searched: {searched}")


# --------------------------------------------------------------------------------------------
# Parameter sets
# --------------------------------------------------------------------------------------------

T = TypeVar("T", bound="ParameterSet")


class ParameterSet:
    """Base of the validated, frozen parameter sets."""

    NODE_NAME: ClassVar[str] = ""
    CONFIG_FILE: ClassVar[str] = ""

    @classmethod
    def specs(cls) -> dict[str, ParamSpec]:
        """The set's parameter specs, in declaration order."""
        klass: type = cls  # as plain ``type``: mypy takes ``type[Self]`` for unhashable
        return _specs_of(klass)

    @classmethod
    def from_dict(cls: type[T], values: Mapping[str, Any], base: T | None = None) -> T:
        """Validate ``values`` and build the set.

        Parameters
        ----------
        values : mapping
            Parameter name -> value.  Unknown names are an error.
        base : ParameterSet, optional
            Values for names missing from ``values``; without it every name is required.
        """
        specs = cls.specs()
        unknown = sorted(set(values) - set(specs))
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) for {cls.NODE_NAME}: {', '.join(unknown)} "
                f"(known: {', '.join(specs)})"
            )
        checked: dict[str, Any] = {}
        for name, spec in specs.items():
            if name in values:
                checked[name] = spec.check(values[name], cls.NODE_NAME)
            elif base is not None:
                checked[name] = getattr(base, name)
            else:
                raise ParameterError(
                    f"missing parameter {cls.NODE_NAME}.{name} "
                    f"({spec.description}, {spec.describe_range()})"
                )
        instance = cls(**checked)
        instance.check_consistency()
        return instance

    @classmethod
    def from_file(cls: type[T], path: str | os.PathLike[str], base: T | None = None) -> T:
        """Load the set from a ROS parameters file (section ``NODE_NAME``).

        With ``base`` the file may give only some values (an override file).
        """
        values = load_parameter_file(path, cls.NODE_NAME)
        try:
            return cls.from_dict(values, base=base)
        except ParameterError as err:
            raise ParameterError(f"{path}: {err}") from err

    @classmethod
    def default(cls: type[T]) -> T:
        """The package's defaults, from ``config/<CONFIG_FILE>``."""
        klass: type = cls  # as plain ``type``: mypy takes ``type[T]`` for unhashable
        return _default_of(klass)  # type: ignore[return-value]  # the set of class ``cls``

    def to_dict(self) -> dict[str, Any]:
        """Name -> value, in declaration order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def replace(self: T, **changes: Any) -> T:
        """A validated copy with some values changed."""
        return type(self).from_dict(changes, base=self)

    def to_ros_yaml(self) -> str:
        """The set as a ROS 2 parameters file text (``node_name: ros__parameters: ...``)."""
        return dump_parameters(self.NODE_NAME, self.to_dict())

    def check_consistency(self) -> None:
        """Cross-parameter checks; raise :class:`ParameterError`."""


@cache
def _specs_of(cls: type) -> dict[str, ParamSpec]:
    specs = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata
        specs[f.name] = ParamSpec(
            name=f.name,
            kind=meta["kind"],
            unit=meta["unit"],
            description=meta["description"],
            minimum=meta["minimum"],
            maximum=meta["maximum"],
            choices=meta["choices"],
            read_only=meta["read_only"],
        )
    return specs


@cache
def _default_of(cls: type[ParameterSet]) -> ParameterSet:
    return cls.from_file(config_dir() / cls.CONFIG_FILE)


def _second_order_poles(omega: float, zeta: float) -> tuple[complex, complex]:
    """Poles of s^2 + 2 zeta omega s + omega^2 [rad/s].

    Lightly damped (zeta < 1): -zeta omega +- j omega sqrt(1 - zeta^2), of magnitude omega (the
    natural frequency, not zeta omega: the imaginary part limits an explicit integrator too).
    """
    root = cmath.sqrt(zeta * zeta - 1.0)
    return (omega * (-zeta + root), omega * (-zeta - root))


def _mass_spring_poles(mass: float, damping: float, stiffness: float) -> tuple[complex, complex]:
    """Poles of m s^2 + c s + k [rad/s]."""
    return _second_order_poles(
        math.sqrt(stiffness / mass), damping / (2.0 * math.sqrt(stiffness * mass))
    )


def delay_steps(delay: float, period: float, name: str = "delay") -> int:
    """The whole number of periods ``period`` [s] in ``delay`` [s].

    A delay is simulated in whole step periods (the plant is sampled at its step); one that is
    not a whole number of periods (within 1e-6 of a period) is refused rather than rounded.

    Raises
    ------
    ParameterError
        If ``delay`` is negative or not a whole number of periods.
    """
    steps = round(delay / period)
    if delay < 0.0 or abs(delay / period - steps) > 1e-6:
        lower = math.floor(delay / period) * period
        raise ParameterError(
            f"{name} = {delay:g} s is not a whole number of step periods (step_period = "
            f"{period:g} s): use {max(lower, 0.0):g} or {lower + period:g} s"
        )
    return steps


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ParameterError(message)


@dataclass(frozen=True)
class PlantParameters(ParameterSet):
    """The simulated press: model (1)-(10) with rod side, load, leakage, relief, sensors, delays."""

    NODE_NAME: ClassVar[str] = "press_plant"
    CONFIG_FILE: ClassVar[str] = "plant.yaml"

    mass: float = _p("kg", "moving mass of ram and load m", 1.0, 1e6)
    area_cap: float = _p("m^2", "cap-side piston area A1", 1e-5, 10.0)
    area_rod: float = _p("m^2", "rod-side piston area A2", 0.0, 10.0)
    rod_pressure: float = _p("Pa", "rod-side pressure P2 (held constant)", 0.0, 1e8)
    supply_pressure: float = _p("Pa", "pump discharge pressure Ps", 1e5, 1e8)
    tank_pressure: float = _p("Pa", "tank pressure Pt (gauge)", 0.0, 1e7)
    leakage_coefficient: float = _p("m^3/(s Pa)", "internal leakage coefficient Ct", 0.0, 1e-8)
    bulk_modulus: float = _p("Pa", "oil bulk modulus beta_e", 1e7, 1e10)
    dead_volume: float = _p("m^3", "cap-side volume V01 at contact (x_p = 0)", 1e-6, 10.0)
    pump_flow_gain: float = _p("m^3/(s rad)", "pump flow coefficient k_p", 1e-6, 1.0)
    valve_flow_gain: float = _p(
        "m^3/(s m sqrt(Pa))", "valve flow gain k_q per metre of spool", 1e-9, 1e-2
    )
    valve_position_gain: float = _p("m/V", "spool position per volt k_x", 1e-7, 1.0)
    pump_natural_frequency: float = _p("rad/s", "swashplate natural frequency w_alpha", 0.1, 1e4)
    pump_damping: float = _p("-", "swashplate damping ratio zeta_alpha", 0.05, 10.0)
    valve_natural_frequency: float = _p("rad/s", "spool natural frequency w_v", 0.1, 1e5)
    valve_damping: float = _p("-", "spool damping ratio zeta_v", 0.05, 10.0)
    swashplate_angle_max: float = _p("rad", "swashplate magnitude limit M in (5)-(6)", 1e-4, 1.0)
    swashplate_rate_max: float = _p("rad/s", "swashplate rate limit S_R in (5)", 1e-4, 100.0)
    valve_position_max: float = _p("m", "spool magnitude limit in (8)", 1e-6, 0.1)
    valve_velocity_max: float = _p("m/s", "spool velocity limit S_R in (8)", 1e-5, 100.0)
    contact_stiffness: float = _p("N/m", "stiffness of workpiece and frame in contact", 1e3, 1e12)
    contact_damping: float = _p("N s/m", "damping of the contact", 0.0, 1e9)
    gravity: float = _p("m/s^2", "acceleration of gravity along x_p (0: horizontal press)", 0, 20)
    relief_pressure: float = _p("Pa", "cracking pressure of the cap-side relief valve", 1e5, 1e8)
    relief_flow_gain: float = _p("m^3/(s Pa)", "relief flow per Pa above cracking", 0.0, 1e-6)
    initial_pressure: float = _p(
        "Pa", "cap-side pressure at start (static equilibrium)", 0, 1e8, read_only=True
    )
    pressure_noise_std: float = _p("Pa", "standard deviation of the pressure sensor noise", 0, 1e6)
    pressure_resolution: float = _p(
        "Pa", "ADC step of the pressure reading, quantised after the noise (0: none)", 0, 1e6
    )
    measurement_delay: float = _p(
        "s", "transport delay of every measurement, whole step periods (0: none)", 0, 1.0
    )
    command_delay: float = _p(
        "s", "delay of the commands to the actuators, whole step periods (0: none)", 0, 1.0
    )
    noise_seed: int = _p(
        "-", "seed of the sensor noise generator", 0, 2**31 - 1, kind=int, read_only=True
    )
    step_period: float = _p("s", "plant step (control) period Ts", 1e-5, 1.0, read_only=True)
    substeps: int = _p("-", "RK4 integration substeps per step period", 1, 1000, kind=int)

    def check_consistency(self) -> None:  # noqa: D102
        _require(
            self.area_rod < self.area_cap,
            f"press_plant.area_rod = {self.area_rod:g} must be below area_cap = {self.area_cap:g}",
        )
        _require(
            self.tank_pressure < self.supply_pressure,
            "press_plant.tank_pressure must be below supply_pressure",
        )
        _require(
            self.tank_pressure <= self.initial_pressure <= self.supply_pressure,
            f"press_plant.initial_pressure = {self.initial_pressure:g} must lie between "
            f"tank_pressure and supply_pressure",
        )
        for name in ("measurement_delay", "command_delay"):
            delay_steps(getattr(self, name), self.step_period, f"press_plant.{name}")
        dt = self.step_period / self.substeps
        modes = {
            "spool": _second_order_poles(self.valve_natural_frequency, self.valve_damping),
            "swashplate": _second_order_poles(self.pump_natural_frequency, self.pump_damping),
            "ram on oil and workpiece": _mass_spring_poles(
                self.mass,
                self.contact_damping,
                self.contact_stiffness + self.bulk_modulus * self.area_cap**2 / self.dead_volume,
            ),
            "relief and leakage": (
                complex(
                    -self.bulk_modulus
                    / self.dead_volume
                    * (self.relief_flow_gain + self.leakage_coefficient)
                ),
            ),
        }
        for what, poles in modes.items():
            if not rk4_stable(poles, dt):
                fastest = max(abs(p) for p in poles)
                needed = rk4_substeps_needed(poles, self.step_period)
                raise ParameterError(
                    f"press_plant: the RK4 substep step_period/substeps = {dt:g} s is too long "
                    f"for the {what} mode (natural frequency {fastest:.4g} rad/s): use substeps "
                    f">= {needed}"
                )


@dataclass(frozen=True)
class ControllerParameters(ParameterSet):
    """DOB controller, mid-range allocator, nominal model and constraints (Table 2, (24))."""

    NODE_NAME: ClassVar[str] = "pressure_controller"
    CONFIG_FILE: ClassVar[str] = "controller.yaml"

    Ts: float = _p("s", "control period T_s", 1e-5, 1.0, read_only=True)
    control_law: str = _p(
        "-",
        f"control law: {CONTROL_LAWS.known()} (registries.CONTROL_LAWS; pid_ff uses the pid_* "
        "parameters)",
        kind=str,
        choices=CONTROL_LAWS.names,
    )
    k1: float = _p("1/s", "observer gain k_1 in (12)", 1e-3, 1e6)
    k2: float = _p("m^3/(s Pa s)", "observer gain k_2 in (12)", 1e-15, 1e-2)
    c1: float = _p("1/s", "tracking gain c_1 in (16)", 1e-3, 1e5)
    T_da: float = _p("s", "allocator filter time constant T_da in (17)", 1e-4, 100.0)
    zeta_da: float = _p("-", "allocator filter damping zeta_da in (17)", 0.05, 10.0)
    allocator: str = _p(
        "-",
        f"flow split: {ALLOCATORS.known()} (registries.ALLOCATORS)",
        kind=str,
        choices=ALLOCATORS.names,
    )
    observer_flow: str = _p(
        "-",
        "flow driving the observer (12): demand (Q_in,d, the paper), measured (measured "
        "swashplate and spool) or limited (measured swashplate, valve command as limited): "
        "the last two cannot wind up",
        kind=str,
        choices=OBSERVER_FLOWS.names,
    )
    piston_feedforward: float = _p(
        "-",
        "share phi of the measured piston flow A1 x_p' in (16) (1: the paper's); the rest of "
        "the piston's flow is taken from the quasi-static piston, (1 - phi) A1^2 / load_stiffness "
        "times the reference rate and the tracking term",
        0.0,
        1.0,
    )
    load_stiffness: float = _p(
        "N/m",
        "nominal load stiffness of the quasi-static piston in (16) (piston_feedforward < 1)",
        1e3,
        1e15,
    )
    tracking_pressure_weight: float = _p(
        "-",
        "weight lambda of the measured pressure in (16)'s tracking error, which takes "
        "x_hat + lambda (x - x_hat) for x (x_hat: the observer's (12) estimate; 1: the paper's "
        "measured x; below 1 the sensor noise reaches the valve less)",
        0.0,
        1.0,
    )
    hold_band: float = _p(
        "Pa",
        "within this of the reference, c1 falls linearly towards hold_gain_ratio times c1 at "
        "zero tracking error (sensor noise and a delayed sensor move the valve less while "
        "holding; 0: constant gains, as the paper)",
        0.0,
        1e7,
    )
    hold_gain_ratio: float = _p(
        "-",
        "c1 (and with hold_observer the observer's bandwidth) at zero tracking error, "
        "relative to far from the reference (see hold_band)",
        0.01,
        1.0,
    )
    hold_observer: bool = _p(
        "-",
        "the hold band lowers the observer's bandwidth too: k1 by hold_gain_ratio, k2 by its "
        "square (false: only c1)",
        kind=bool,
    )
    hold_valve_band: float = _p(
        "V",
        "the hold band keeps the full gains while the measured spool x_v / k_x is beyond this "
        "(the valve still busy after a transient; 0: the tracking error alone)",
        0.0,
        100.0,
    )
    area_cap: float = _p("m^2", "nominal cap-side piston area A1", 1e-5, 10.0)
    bulk_modulus: float = _p("Pa", "nominal bulk modulus beta_e", 1e7, 1e10)
    dead_volume: float = _p("m^3", "nominal volume V01 at contact", 1e-6, 10.0)
    pump_flow_gain: float = _p("m^3/(s rad)", "nominal pump flow coefficient k_p", 1e-6, 1.0)
    valve_flow_gain: float = _p(
        "m^3/(s V sqrt(Pa))", "nominal valve flow gain k_q k_x (Table 1)", 1e-12, 1e-3
    )
    valve_position_gain: float = _p("m/V", "spool position per volt k_x (reads x_v in V)", 1e-7, 1)
    supply_pressure: float = _p("Pa", "nominal supply pressure Ps", 1e5, 1e8)
    tank_pressure: float = _p("Pa", "nominal tank pressure Pt", 0.0, 1e7)
    pressure_margin: float = _p(
        "Pa", "guard of (22): least pressure drop assumed across the valve", 1.0, 1e7
    )
    pump_natural_frequency: float = _p("rad/s", "nominal swashplate w_alpha", 0.1, 1e4)
    pump_damping: float = _p("-", "nominal swashplate zeta_alpha", 0.05, 10.0)
    valve_natural_frequency: float = _p("rad/s", "nominal spool w_v", 0.1, 1e5)
    valve_damping: float = _p("-", "nominal spool zeta_v", 0.05, 10.0)
    u_alpha_min: float = _p("rad", "swashplate command lower limit in (24)", -1.0, 0.0)
    u_alpha_max: float = _p("rad", "swashplate command upper limit in (24)", 0.0, 1.0)
    du_alpha_min: float = _p("rad/s", "swashplate command rate lower limit in (24)", -100.0, 0.0)
    du_alpha_max: float = _p("rad/s", "swashplate command rate upper limit in (24)", 0.0, 100.0)
    u_v_min: float = _p("V", "valve command lower limit in (24)", -100.0, 0.0)
    u_v_max: float = _p("V", "valve command upper limit in (24)", 0.0, 100.0)
    du_v_min: float = _p("V/s", "valve command rate lower limit in (24)", -1e6, 0.0)
    du_v_max: float = _p("V/s", "valve command rate upper limit in (24)", 0.0, 1e6)
    limit_command_rate: bool = _p(
        "-",
        "the command guard enforces the rate limits too (false: only the magnitude "
        "limits and finiteness, so a baseline's rate-violating demands reach the plant)",
        kind=bool,
    )
    plausible_pressure_margin: float = _p(
        "Pa",
        "a measured pressure more than this below tank_pressure or above "
        "supply_pressure is refused",
        0.0,
        1e8,
    )
    plausible_pressure_rate: float = _p(
        "Pa/s",
        "a measured pressure that changed faster since the last plausible one is refused",
        1e3,
        1e13,
    )
    plausible_piston_speed: float = _p(
        "m/s", "a measured piston speed above this is refused", 1e-6, 1e3
    )
    plausible_piston_stroke: float = _p(
        "m", "a measured piston position beyond +- this is refused", 1e-4, 100.0
    )
    pid_gain: float = _p(
        "1/s",
        "pid_ff: proportional gain K_c in flow units: the flow demand K_c (x_d - x) / h "
        "would close the pressure error at the rate K_c",
        1e-3,
        1e5,
    )
    pid_integral_time: float = _p("s", "pid_ff: integral time T_i", 1e-4, 1e4)
    pid_derivative_time: float = _p("s", "pid_ff: derivative time T_d (on the pressure)", 0, 10)
    pid_derivative_filter: float = _p(
        "s", "pid_ff: time constant T_f of the derivative's first-order filter", 0.0, 10.0
    )
    pid_integral_band: float = _p(
        "Pa",
        "pid_ff: the integral integrates only while the pressure error is within this "
        "(conditional integration; it also stops while a command is held by a limit)",
        0.0,
        1e8,
    )

    def check_consistency(self) -> None:  # noqa: D102
        for name in CONSTRAINED:
            lo, hi = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            _require(lo < hi, f"pressure_controller.{name}_min must be below {name}_max")
        _require(
            self.tank_pressure < self.supply_pressure,
            "pressure_controller.tank_pressure must be below supply_pressure",
        )
        h = self.bulk_modulus / self.dead_volume
        ts = self.Ts
        # the observer error of (12) by forward Euler:
        #   x~(k+1) = (1 - k1 Ts) x~ + h Ts d~,  d~(k+1) = -k2 Ts x~ + d~
        poles = np.roots([1.0, self.k1 * ts - 2.0, 1.0 - self.k1 * ts + self.k2 * h * ts**2])
        _require(
            float(np.max(np.abs(poles))) < 1.0,
            f"pressure_controller: the discrete observer is unstable at Ts = {ts:g} s "
            f"(k1 = {self.k1:g}, k2 h = {self.k2 * h:.4g}: poles {np.round(poles, 4)}); "
            "lower Ts, k1 or k2",
        )
        _require(
            self.c1 * ts < 1.0,
            f"pressure_controller: c1 Ts = {self.c1 * ts:g} must be below 1 (the discrete "
            "tracking error would not decay monotonically)",
        )
        _require(
            self.control_law != "pid_ff" or self.pid_gain * ts < 1.0,
            f"pressure_controller: pid_gain Ts = {self.pid_gain * ts:g} must be below 1 (the "
            "discrete proportional loop would not decay monotonically)",
        )
        actuator_poles = (
            *_second_order_poles(self.valve_natural_frequency, self.valve_damping),
            *_second_order_poles(self.pump_natural_frequency, self.pump_damping),
        )
        fastest = max(abs(p) for p in actuator_poles)
        _require(
            rk4_stable(actuator_poles, ts),
            f"pressure_controller: Ts = {ts:g} s is too long for the governor's prediction "
            f"(one RK4 step per Ts) of the actuator dynamics ({fastest:.4g} rad/s)",
        )

    @property
    def limits(self) -> ConstraintLimits:
        """The constraints (24) as a :class:`ConstraintLimits` (its fields are named as ours)."""
        return ConstraintLimits(
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(ConstraintLimits)}
        )


@dataclass(frozen=True)
class GovernorParameters(ParameterSet):
    """Reference governors (23)-(27) and their baseline filter."""

    NODE_NAME: ClassVar[str] = "reference_governor"
    CONFIG_FILE: ClassVar[str] = "governor.yaml"

    mode: str = _p(
        "-",
        f"governor: {GOVERNOR_MODES.known()} (registries.GOVERNOR_MODES)",
        kind=str,
        choices=GOVERNOR_MODES.names,
    )
    prediction_horizon: float = _p("s", "prediction horizon T_p", 1e-4, 10.0)
    lowpass_time_constant: float = _p("s", "setpoint filter time constant", 1e-4, 100.0)
    feedback_gain: float = _p("1/s", "rate limiter feedback gain K_f in (26)", 1e-3, 1e4)
    rate_bound: float = _p("Pa/s", "rate limiter bound M_f in (27)", 1.0, 1e10)
    rate_bound_floor: float = _p(
        "-",
        "least factor on M_f in (27): the limiter's bound is M_f max(alpha_{k-1}, floor) "
        "(0: the paper, whose filter freezes while alpha_k = 0)",
        0.0,
        1.0,
    )
    bisection_iterations: int = _p(
        "-",
        "halvings of alpha_k after alpha_k = 1 fails (at least 3: with a coarser search the "
        "smooth RG can freeze at alpha_k = 0)",
        3,
        50,
        kind=int,
    )
    load_stiffness: float = _p(
        "N/m", "prediction: stiffness of the quasi-static piston (1e15: rigid)", 1e3, 1e15
    )
    prediction_disturbance: str = _p(
        "-",
        "disturbance of the predicted plant: zero, observer (d_hat held) or flow_balance",
        kind=str,
        choices=PREDICTION_DISTURBANCES.names,
    )
    check_valve_demand_rate: bool = _p(
        "-",
        "the prediction checks the valve demand's rate against (25) (false: with the "
        "constraint-aware allocator, which keeps the command's rate itself, the demand's "
        "magnitude only; the mid-range allocator's demand is always checked)",
        kind=bool,
    )
    uncertainty_pump_gain: float = _p(
        "-",
        "declared uncertainty: largest relative deviation of the true pump gain k_p from "
        "the nominal one",
        0.0,
        0.9,
    )
    uncertainty_valve_gain: float = _p(
        "-",
        "declared uncertainty: largest relative deviation of the true valve gain k_q k_x",
        0.0,
        0.9,
    )
    uncertainty_bulk_modulus: float = _p(
        "-", "declared uncertainty: largest relative deviation of the true bulk modulus", 0.0, 0.9
    )
    uncertainty_dead_volume: float = _p(
        "-",
        "declared uncertainty: largest relative deviation of the true dead volume V01",
        0.0,
        10.0,
    )
    uncertainty_load_stiffness: float = _p(
        "-", "declared uncertainty: largest relative deviation of the true load stiffness", 0.0, 0.9
    )
    uncertainty_leakage: float = _p(
        "m^3/(s Pa)",
        "declared uncertainty: largest leakage coefficient the press may have "
        "(beyond the one d_hat already holds)",
        0.0,
        1e-8,
    )
    stall_time: float = _p(
        "s",
        "the governor reports 'stalled' once the reference has not closed 10 % of its "
        "distance to the setpoint for this long",
        1e-3,
        1e4,
    )
    setpoint_min: float = _p("Pa", "lowest accepted setpoint (lower ones are clamped)", 0, 1e8)
    setpoint_max: float = _p("Pa", "highest accepted setpoint (higher ones are clamped)", 0, 1e8)

    def check_consistency(self) -> None:  # noqa: D102
        _require(
            self.setpoint_min < self.setpoint_max,
            "reference_governor.setpoint_min must be below setpoint_max",
        )

    def clamp_setpoint(self, setpoint: float) -> float:
        """``setpoint`` [Pa] as this governor accepts it (:func:`clamp_setpoint`)."""
        return clamp_setpoint(setpoint, self.setpoint_min, self.setpoint_max)


SetpointT = TypeVar("SetpointT", float, np.ndarray)


def clamp_setpoint(setpoint: SetpointT, setpoint_min: float, setpoint_max: float) -> SetpointT:
    """The setpoint as the governor accepts it: ``min(max(x_d, setpoint_min), setpoint_max)``.

    The one statement of the governor's setpoint range (the governor's step, the node's
    initial hold, the metrics of a recording and the bound use it).

    Parameters
    ----------
    setpoint : float or numpy.ndarray
        x_d [Pa]; a NaN stays NaN (the governor rejects it before).
    setpoint_min, setpoint_max : float
        The range [Pa] (``GovernorParameters.setpoint_min``, ``setpoint_max``).
    """
    if isinstance(setpoint, np.ndarray):
        return np.clip(setpoint.astype(np.float64, copy=False), setpoint_min, setpoint_max)
    return min(max(setpoint, setpoint_min), setpoint_max)


@dataclass(frozen=True)
class ProfileParameters(ParameterSet):
    """The setpoint profile publisher."""

    NODE_NAME: ClassVar[str] = "pressure_profile"
    CONFIG_FILE: ClassVar[str] = "profile.yaml"

    case: str = _p("-", "built-in profile name (config/profiles/<case>.yaml) or 'file'", kind=str)
    profile_file: str = _p("-", "profile YAML file used when case is 'file'", kind=str)


PLANT_SPECS = PlantParameters.specs()
CONTROLLER_SPECS = ControllerParameters.specs()
GOVERNOR_SPECS = GovernorParameters.specs()
PROFILE_SPECS = ProfileParameters.specs()


def check_compatible(plant: PlantParameters, controller: ControllerParameters) -> None:
    """Raise :class:`ParameterError` if plant and controller disagree on the control period."""
    if not math.isclose(plant.step_period, controller.Ts, rel_tol=1e-9):
        raise ParameterError(
            f"press_plant.step_period = {plant.step_period:g} s differs from "
            f"pressure_controller.Ts = {controller.Ts:g} s"
        )


def load_parameter_sets(
    path: str | None,
) -> tuple[PlantParameters, ControllerParameters, GovernorParameters]:
    """Package defaults, overridden by the sections of ``path`` (any of the three node names)."""
    plant, controller, governor = (
        PlantParameters.default(),
        ControllerParameters.default(),
        GovernorParameters.default(),
    )
    if path is None:
        return plant, controller, governor
    sections = check_structure(path)  # as rcl matches them: /press_plant, /**/press_plant, ...
    found = False
    sets: list[Any] = [plant, controller, governor]
    classes: tuple[type[ParameterSet], ...] = (
        PlantParameters,
        ControllerParameters,
        GovernorParameters,
    )
    for i, cls in enumerate(classes):
        if any(s.base_name == cls.NODE_NAME for s in sections_for(sections, f"/{cls.NODE_NAME}")):
            sets[i] = cls.from_file(path, base=sets[i])
            found = True
    if not found:
        raise ParameterError(
            f"{path}: no section for press_plant, pressure_controller or reference_governor"
        )
    return sets[0], sets[1], sets[2]
