"""Offline closed loop over the core blocks: plant, governor, controller, in lockstep.

Each step ``k`` runs the same sequence as the nodes in lockstep mode (docs/architecture.md):
the plant's measurement at ``t_k``, the governor's revised reference from it and the controller's
state, the controller's commands, then the plant advances one period.  No ROS, no network.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
    check_compatible,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import SetpointProfile
from hydro_press_control.series import RunSeries

ProgressCallback = Callable[[int, int], None]


def simulate(
    profile: SetpointProfile,
    plant_params: PlantParameters | None = None,
    controller_params: ControllerParameters | None = None,
    governor_params: GovernorParameters | None = None,
    *,
    mode: str | None = None,
    progress: ProgressCallback | None = None,
) -> RunSeries:
    """Run ``profile`` through the closed loop and return every signal per step.

    Parameters
    ----------
    profile : SetpointProfile
        The operator's setpoint x_d(t).
    plant_params, controller_params, governor_params : optional
        Parameter sets; the package defaults where omitted.
    mode : str, optional
        Governor mode, overriding ``governor_params.mode``.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` every 100 steps.

    Returns
    -------
    RunSeries
        One sample per control step; ``metadata`` holds the parameter sets, the profile, the
        governor mode and the wall time (``wall_s``).
    """
    plant_params = plant_params or PlantParameters.default()
    controller_params = controller_params or ControllerParameters.default()
    governor_params = governor_params or GovernorParameters.default()
    check_compatible(plant_params, controller_params)
    ts = controller_params.Ts
    n = int(round(profile.duration / ts)) + 1

    plant = PressPlant(plant_params)
    controller = PressureController(controller_params)
    governor = make_governor(governor_params, controller_params, mode=mode)
    first = plant.measurement()
    controller.reset(first)
    governor.reset(first.pressure)

    t = np.arange(n) * ts
    setpoint = profile.values(t)
    names = ("reference", "pressure", "u_alpha", "u_v", "piston_position", "piston_velocity",
             "swashplate_angle", "swashplate_rate", "valve_position", "valve_velocity", "q_in",
             "q_pump", "q_valve", "alpha_k", "filtered_setpoint", "governor_compute_s")
    rec = {name: np.empty(n) for name in names}
    foreseen = np.zeros(n, dtype=bool)
    hold_infeasible = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)

    wall_start = time.perf_counter()
    for k in range(n):
        m = plant.measurement()
        g = governor.step(setpoint[k], m, controller.state)
        out = controller.step(m, g.reference)
        rec["reference"][k] = g.reference
        rec["pressure"][k] = m.pressure
        rec["u_alpha"][k] = out.u_alpha
        rec["u_v"][k] = out.u_v
        rec["piston_position"][k] = m.piston_position
        rec["piston_velocity"][k] = m.piston_velocity
        rec["swashplate_angle"][k] = m.swashplate_angle
        rec["swashplate_rate"][k] = m.swashplate_rate
        rec["valve_position"][k] = m.valve_position
        rec["valve_velocity"][k] = m.valve_velocity
        rec["q_in"][k] = out.q_in
        rec["q_pump"][k] = out.q_pump
        rec["q_valve"][k] = out.q_valve
        rec["alpha_k"][k] = g.alpha
        rec["filtered_setpoint"][k] = g.filtered_setpoint
        rec["governor_compute_s"][k] = g.compute_time_s
        foreseen[k] = g.violation_foreseen
        hold_infeasible[k] = g.hold_infeasible
        iterations[k] = g.iterations
        plant.step(out.u_alpha, out.u_v)
        if progress is not None and k % 100 == 0:
            progress(k, n)
    wall_s = time.perf_counter() - wall_start
    if progress is not None:
        progress(n, n)

    return RunSeries(
        ts=ts,
        t=t,
        setpoint=setpoint,
        limits=controller_params.limits,
        label=governor.mode,
        violation_foreseen=foreseen,
        hold_infeasible=hold_infeasible,
        iterations=iterations,
        metadata={
            "source": "offline simulator",
            "governor_mode": governor.mode,
            "profile": profile.to_dict(),
            "parameters": {
                "press_plant": plant_params.to_dict(),
                "pressure_controller": controller_params.to_dict(),
                "reference_governor": {**governor_params.to_dict(), "mode": governor.mode},
            },
            "limits_source": "controller parameters of the run",
            "wall_s": wall_s,
        },
        **rec,
    )
