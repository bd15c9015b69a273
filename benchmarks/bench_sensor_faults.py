"""Pressure sensor faults against the checks of ``sensor_faults.py``, offline.

Prints numbers; asserts nothing.  Run from the repository root:

    python benchmarks/bench_sensor_faults.py          # the frozen, bias and drift cases
    python benchmarks/bench_sensor_faults.py --box    # + no false alarm on the declared box

The closed loop is ``simulate`` on the package defaults with the controller node's default
``sensor_fault_*`` checks; the faulty reading is injected with ``simulate(sensor=...)``.
``--box`` runs every profile of ``config/profiles/`` on the 64 corners of the declared box
(pump and valve gain +-20 %, bulk modulus, dead volume and load stiffness +-30 %, leakage 0 or
2.8e-11), at 0.2 bar noise, without and with the sensor effects (1 ms measurement and command
delay, a 14-bit ADC step), and prints the alarms and the closest approach to each threshold.
"""

from __future__ import annotations

import itertools
import sys
import time

from hydro_press_control.node_parameters import ControllerNodeParameters
from hydro_press_control.parameters import PlantParameters, config_dir
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.records import Measurement
from hydro_press_control.simulation import simulate

SETTINGS = ControllerNodeParameters.default().sensor_fault_settings()
NOISY = PlantParameters.default().replace(pressure_noise_std=2e4)
EFFECTS = NOISY.replace(measurement_delay=1e-3, command_delay=1e-3, pressure_resolution=1525.9)
BOX = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": 0.2,
    "bulk_modulus": 0.3,
    "dead_volume": 0.3,
    "contact_stiffness": 0.3,
}


class Freeze:
    """The pressure reading held at its value of ``at`` [s] from then on."""

    def __init__(self, at: float) -> None:
        self.at = at
        self.value: float | None = None

    def __call__(self, t: float, m: Measurement) -> Measurement:
        if t < self.at:
            return m
        if self.value is None:
            self.value = m.pressure
        return m._replace(pressure=self.value)


def offset(fn):  # type: ignore[no-untyped-def]
    """The reading plus ``fn(t - 1 s)`` from 1 s on."""
    return lambda t, m: m._replace(pressure=m.pressure + (fn(t - 1.0) if t >= 1.0 else 0.0))


def cases() -> None:
    step = SetpointProfile("freeze", 1e6, 2.0, (Segment(0.1, 30e5), Segment(1.2, 40e5)))
    for name, press in (("noise", NOISY), ("noise+delays+adc", EFFECTS)):
        for checks in (SETTINGS, None):
            f = simulate(step, press, sensor_faults=checks, sensor=Freeze(1.0)).metadata[
                "sensor_faults"
            ]
            at = f["frozen_at"]
            caught = "-" if at is None else f"{at - 1.2:.3f} s after the step"
            print(
                f"frozen from 1.0 s, setpoint 30 -> 40 bar at 1.2 s, {name}, checks "
                f"{'on' if checks else 'off'}: caught {caught}, true peak "
                f"{f['true_pressure_peak'] / 1e5:.1f} bar"
            )
    faults = (
        ("bias +20 bar", lambda s: 20e5),
        ("bias -20 bar", lambda s: -20e5),
        ("drift +1 bar/s", lambda s: 1e5 * s),
        ("drift -1 bar/s", lambda s: -1e5 * s),
    )
    for setpoint in (30e5, 100e5):
        hold = SetpointProfile("hold", 1e6, 25.0, (Segment(0.1, setpoint),))
        for label, fn in faults:
            f = simulate(hold, NOISY, sensor_faults=SETTINGS, sensor=offset(fn)).metadata[
                "sensor_faults"
            ]
            at = f["load_mismatch_at"]
            warn = "none in 24 s" if at is None else f"{at - 1.0:.2f} s after the fault began"
            print(f"setpoint {setpoint / 1e5:.0f} bar, {label} from 1.0 s: load WARN {warn}")


def box() -> None:
    profiles = sorted((config_dir() / "profiles").glob("*.yaml"))
    for base_name, base in (("noise", NOISY), ("noise+delays+adc", EFFECTS)):
        start = time.perf_counter()
        alarms, closest_frozen, closest_load = 0, float("inf"), 0.0
        for signs in itertools.product((-1.0, 1.0), repeat=len(BOX) + 1):
            *gains, leak = signs
            changes = {
                n: getattr(base, n) * (1.0 + s * r)
                for (n, r), s in zip(BOX.items(), gains, strict=True)
            }
            press = base.replace(leakage_coefficient=2.8e-11 if leak > 0 else 0.0, **changes)
            for path in profiles:
                profile = SetpointProfile.from_file(path)
                f = simulate(profile, press, sensor_faults=SETTINGS).metadata["sensor_faults"]
                if f["frozen_at"] is not None or f["load_mismatches"]:
                    alarms += 1
                    print("ALARM", path.stem, signs, f)
                closest_frozen = min(closest_frozen, f["frozen_margin"])
                closest_load = max(closest_load, f["load_margin"])
        print(
            f"box, {base_name}: {64 * len(profiles)} runs, {alarms} alarms; smallest measured / "
            f"least change {closest_frozen:.3f} (frozen below {SETTINGS.frozen_ratio}), largest "
            f"load residual / bound {closest_load:.3f} (WARN above 1); "
            f"{time.perf_counter() - start:.0f} s"
        )


if __name__ == "__main__":
    cases()
    if "--box" in sys.argv[1:]:
        box()
