"""Offline closed loop over the core blocks: plant, governor, controller, in lockstep.

Each step ``k`` runs the same sequence as the nodes in lockstep mode (docs/architecture.md):
the plant's measurement at ``t_k``, the governor's revised reference from it and the controller's
state, the controller's commands, then the plant advances one period.  No ROS, no network.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable

import numpy as np

from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor, warm_up
from hydro_press_control.model import P1
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
    check_compatible,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import SetpointProfile
from hydro_press_control.records import ControllerOutput, GovernorOutput, Measurement
from hydro_press_control.sensor_faults import SensorFaultDetector, SensorFaultSettings
from hydro_press_control.series import RunSeries, typed_signal
from hydro_press_control.topics import series_signals

ProgressCallback = Callable[[int, int], None]
#: ``sensor(t, measurement)``: what the controller and governor see instead of the reading.
SensorHook = Callable[[float, Measurement], Measurement]

_MEASUREMENT = Measurement._fields
_GOVERNOR = GovernorOutput._fields
_CONTROLLER = ControllerOutput._fields


#: Memory one simulated step takes while a run is recorded [bytes] (a row of Python floats and
#: then the series' arrays; measured: about 1 kB).
BYTES_PER_STEP = 1200


def available_memory() -> int | None:
    """Physical memory available now [bytes] (None where the system does not say)."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(n_steps: int, duration: float) -> None:
    """Refuse a run whose record would not fit into the memory available (ParameterError)."""
    available = available_memory()
    needed = n_steps * BYTES_PER_STEP
    if available is not None and needed > available // 2:
        raise ParameterError(
            f"profile duration {duration:g} s is {n_steps} steps, whose record needs about "
            f"{needed / 1e9:.3g} GB; {available / 1e9:.3g} GB of memory is available: shorten "
            "the profile (or run the nodes, which keep no record)"
        )


def simulate(
    profile: SetpointProfile,
    plant_params: PlantParameters | None = None,
    controller_params: ControllerParameters | None = None,
    governor_params: GovernorParameters | None = None,
    *,
    mode: str | None = None,
    progress: ProgressCallback | None = None,
    sensor_faults: SensorFaultSettings | None = None,
    sensor: SensorHook | None = None,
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
    sensor_faults : SensorFaultSettings, optional
        Run the pressure sensor checks (:mod:`~hydro_press_control.sensor_faults`) as the
        controller node does: a latched frozen sensor gives the safe state.  Until something is
        detected the run is identical to one without.
    sensor : callable, optional
        ``sensor(t, measurement)`` returns the measurement the loop sees at step time t [s]
        (a sensor fault injected); the series then records what the loop saw.

    Returns
    -------
    RunSeries
        One sample per control step; ``metadata`` holds the parameter sets, the profile, the
        governor mode and the wall time (``wall_s``); with ``sensor_faults`` or ``sensor``,
        ``metadata["sensor_faults"]`` holds the detections and the true pressure's peak.
    """
    plant_params = plant_params or PlantParameters.default()
    controller_params = controller_params or ControllerParameters.default()
    governor_params = governor_params or GovernorParameters.default()
    check_compatible(plant_params, controller_params)
    ts = controller_params.Ts
    n = round(profile.duration / ts) + 1
    check_memory(n, profile.duration)

    plant = PressPlant(plant_params)
    controller = PressureController(controller_params)
    governor = make_governor(governor_params, controller_params, mode=mode)
    first = plant.measurement()
    controller.reset(first)
    governor.reset(first.pressure)

    t = np.arange(n) * ts
    setpoint = profile.values(t)
    # one row per step: the Measurement, the GovernorOutput, the ControllerOutput, in field order
    rows: list[tuple[float, ...]] = []
    record = rows.append
    setpoints = setpoint.tolist()

    warm_up()  # compile (or load) the kernels outside the timed loop
    PressPlant(plant_params).step(0.0, 0.0)
    detector = None
    if sensor_faults is not None and sensor_faults.enabled:
        detector = SensorFaultDetector(sensor_faults, controller.constants)
    faults: dict[str, object] = {}
    peak = -np.inf
    wall_start = time.perf_counter()
    if detector is None and sensor is None:
        for k in range(n):
            m = plant.measurement()
            g = governor.step(setpoints[k], m, controller.state)
            out = controller.step(m, g.reference)
            record((*m, *g, *out))
            plant.step(out.u_alpha, out.u_v)
            if progress is not None and k % 100 == 0:
                progress(k, n)
    else:
        load_steps = 0
        for k in range(n):
            m = plant.measurement()
            if sensor is not None:
                m = sensor(k * ts, m)
            g = governor.step(setpoints[k], m, controller.state)
            if detector is not None and detector.update(k * ts, m).frozen:
                out = controller.safe_output()
            else:
                out = controller.step(m, g.reference)
            if detector is not None and detector.load_mismatch:
                load_steps += 1
            record((*m, *g, *out))
            peak = max(peak, float(plant.state[P1]))
            plant.step(out.u_alpha, out.u_v)
            if progress is not None and k % 100 == 0:
                progress(k, n)
        faults = {
            "frozen_at": None if detector is None else detector.frozen_at,
            "load_mismatch_steps": load_steps,
            "load_mismatches": 0 if detector is None else detector.load_mismatches,
            "load_mismatch_at": None if detector is None else detector.load_mismatch_at,
            "true_pressure_peak": peak,
            "frozen_margin": math.inf if detector is None else detector.frozen_margin,
            "load_margin": 0.0 if detector is None else detector.load_margin,
        }
    wall_s = time.perf_counter() - wall_start
    if progress is not None:
        progress(n, n)
    table = np.array(rows, dtype=np.float64)
    col = dict(zip(_MEASUREMENT + _GOVERNOR + _CONTROLLER, table.T, strict=True))

    # the records' fields are named as the contract's signals (topics.CONTRACT_TOPICS)
    signals = {
        signal.name: typed_signal(col[signal.name], signal.kind)
        for _topic, signal in series_signals()
        if signal.name in col
    }
    return RunSeries.from_signals(
        ts,
        t,
        controller_params.limits,
        {"setpoint": setpoint, **signals},
        label=governor.mode,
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
            "setpoints_rejected": int(col["setpoint_rejected"].sum()),
            "setpoints_clamped": int(col["setpoint_clamped"].sum()),
            "commands_guarded": dataclasses.asdict(controller.guard_counts),
            "measurements_refused": controller.measurement_check.refused,
            **({"sensor_faults": faults} if faults else {}),
        },
    )
