"""The classical fourth-order Runge-Kutta step, written once for every model of the package.

The simulated press (:func:`hydro_press_control.model.plant_advance`, 7 states) and the
governor's prediction (:mod:`hydro_press_control.governor`, 5 states) both advance their state
with the step :func:`rk4_stepper` makes for their right-hand side.  A state is a tuple of
floats; the right-hand side is a kernel ``derivatives(state, *args) -> tuple`` of the same
length.  One step of ``dt`` is

    k1 = f(x),  k2 = f(x + dt/2 k1),  k3 = f(x + dt/2 k2),  k4 = f(x + dt k3),
    x+ = x + dt/6 (k1 + 2 k2 + 2 k3 + k4),

evaluated in that order for every component (so the plant and the prediction give the very
same numbers as the hand-unrolled loops they replace).

Under numba the two tuple combinations are generated for the state's length at compile time
(no arrays, nothing allocated); without numba they are plain Python over tuples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from hydro_press_control._jit import njit, overload

State = tuple[float, ...]


def _stage(state: State, step: float, slope: State) -> State:
    """``state + step * slope``, component by component."""
    return tuple([x + step * k for x, k in zip(state, slope, strict=True)])


def _combine(state: State, weight: float, k1: State, k2: State, k3: State, k4: State) -> State:
    """``state + weight (k1 + 2 k2 + 2 k3 + k4)``, component by component."""
    return tuple(
        [
            x + weight * (a + 2.0 * b + 2.0 * c + d)
            for x, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
        ]
    )


def _unrolled(name: str, arguments: str, component: str, size: int) -> Callable[..., Any]:
    """A function ``name(arguments)`` returning the tuple of ``component`` for i < ``size``.

    The arguments are annotated ``Any`` as the typing functions below are: numba requires the
    implementation's parameters to equal the typing function's.
    """
    items = "".join(component.format(i=i) + ", " for i in range(size))
    parameters = ", ".join(f"{argument}: Any" for argument in arguments.split(", "))
    namespace: dict[str, Any] = {}
    # the source is made from the two literal templates below only
    exec(
        f"from __future__ import annotations\ndef {name}({parameters}):\n    return ({items})\n",
        namespace,
    )
    return namespace[name]


@overload(_stage)
def _stage_compiled(state: Any, step: Any, slope: Any) -> Callable[..., Any]:
    return _unrolled("_stage", "state, step, slope", "state[{i}] + step * slope[{i}]", len(state))


@overload(_combine)
def _combine_compiled(
    state: Any, weight: Any, k1: Any, k2: Any, k3: Any, k4: Any
) -> Callable[..., Any]:
    return _unrolled(
        "_combine",
        "state, weight, k1, k2, k3, k4",
        "state[{i}] + weight * (k1[{i}] + 2.0 * k2[{i}] + 2.0 * k3[{i}] + k4[{i}])",
        len(state),
    )


def rk4_stepper(
    derivatives: Callable[..., State],
) -> Callable[[State, float, tuple[Any, ...]], State]:
    """The classical Runge-Kutta step of ``state' = derivatives(state, *args)``.

    Parameters
    ----------
    derivatives : callable
        A kernel ``derivatives(state, *args)`` returning the time derivative of ``state`` (a
        tuple of the same length).  Under numba it must be compiled too.

    Returns
    -------
    callable
        ``step(state, dt, args)``: the state after one step of ``dt`` [s] from ``state`` with
        ``args`` held over the step (zero-order hold).  On ``x' = lambda x`` the step
        multiplies by ``1 + z + z^2/2 + z^3/6 + z^4/24``, ``z = lambda dt``
        (:func:`rk4_amplification`).

    Notes
    -----
    The derivative is bound here rather than passed to one compiled step: numba cannot cache a
    kernel that passes a compiled function as an argument (numba issue 6972), but it inlines a
    step bound to it like any other call, and the kernels calling the step are cached.  The
    step itself is compiled anew in each process, only when a calling kernel is.
    """

    def rk4_step(state: State, dt: float, args: tuple[Any, ...]) -> State:
        half = 0.5 * dt
        k1 = derivatives(state, *args)
        k2 = derivatives(_stage(state, half, k1), *args)
        k3 = derivatives(_stage(state, half, k2), *args)
        k4 = derivatives(_stage(state, dt, k3), *args)
        return _combine(state, dt / 6.0, k1, k2, k3, k4)

    rk4_step.__qualname__ = rk4_step.__name__ = f"rk4_step_{derivatives.__name__}"
    return njit(rk4_step, cache=False)


# The stability rule of the step (the parameter sets check their substeps and Ts with it)

#: Safety factor of the RK4 stability checks: a step this much longer must still be stable.
RK4_MARGIN = 1.1


def rk4_amplification(z: complex) -> complex:
    """Amplification factor R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 of classical RK4 on y' = l y.

    One step of length h multiplies the mode by R(h l); the step is stable when |R| <= 1.
    """
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


def rk4_stable(poles: Iterable[complex], step: float) -> bool:
    """Whether RK4 with ``step`` [s] (times :data:`RK4_MARGIN`) is stable for every pole."""
    return all(abs(rk4_amplification(RK4_MARGIN * step * complex(p))) <= 1.0 for p in poles)


def rk4_substeps_needed(poles: Sequence[complex], period: float) -> int:
    """The fewest RK4 substeps of ``period`` [s] that are stable for every pole."""
    fastest = max((abs(complex(p)) for p in poles), default=0.0)
    n = max(1, math.ceil(fastest * period * RK4_MARGIN / 2.83))  # 2.83: the imaginary axis
    while not rk4_stable(poles, period / n):
        n += 1
    return n
