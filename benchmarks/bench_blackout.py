"""A sensor blackout of a driver without a command timeout, offline, with ideal timing.

Prints numbers; asserts nothing.  Run from the repository root:

    python benchmarks/bench_blackout.py

The closed loop (``simulate``, default design) runs 10 -> 70 bar; when the pressure first
passes 30 bar the measurements stop for 300 ms.  A driver that holds the last command forever
then integrates the press with it (``hold``), or with the controller's safe state once the
measurement watchdog fires after n control periods: the safe command approached at the rate
limits of (25), one step of the command guard per period (``watchdog n Ts``).  Printed: the
peak pressure over the blackout.  ``test/test_driver_watch.py`` runs the same case through the
nodes in realtime.
"""

from __future__ import annotations

import numpy as np

from hydro_press_control.command_guard import guard_command
from hydro_press_control.parameters import ControllerParameters, PlantParameters
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.simulation import simulate

BLACKOUT_STEPS = 300
START_PRESSURE = 30e5


def blackout_peak(timeout_periods: int | None) -> float:
    """Peak pressure [Pa] over the blackout (None: the held command, no watchdog)."""
    run = simulate(SetpointProfile("rise", 1e6, 0.8, (Segment(0.1, 70e5),)))
    k = int(np.argmax(run.pressure > START_PRESSURE))
    plant_params, limits = PlantParameters.default(), ControllerParameters.default().limits
    plant = PressPlant(plant_params)
    for i in range(k):
        plant.step(run.u_alpha[i], run.u_v[i])
    u_alpha, u_v = run.u_alpha[k - 1], run.u_v[k - 1]
    peak = plant.measurement().pressure
    for j in range(BLACKOUT_STEPS):
        if timeout_periods is not None and j >= timeout_periods:
            guarded = guard_command(0.0, 0.0, u_alpha, u_v, plant_params.step_period, limits, True)
            u_alpha, u_v = guarded.u_alpha, guarded.u_v
        plant.step(u_alpha, u_v)
        peak = max(peak, plant.measurement().pressure)
    return peak


def main() -> None:
    print("| driver without timeout, 300 ms blackout at 30 bar (setpoint 70) | peak [bar] |")
    print("|---|---|")
    print(f"| hold the last command | {blackout_peak(None) / 1e5:.1f} |")
    for n in (5, 20, 50):
        print(f"| watchdog {n} Ts | {blackout_peak(n) / 1e5:.1f} |")


if __name__ == "__main__":
    main()
