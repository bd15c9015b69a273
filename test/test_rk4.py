"""The package's one RK4 step against closed forms: linear systems of every state length used."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from hydro_press_control._jit import njit
from hydro_press_control.rk4 import rk4_amplification, rk4_stepper


def _decoupled_kernel(size: int) -> Callable[..., tuple[float, ...]]:
    """The kernel of ``x_i' = rates_i x_i`` for ``size`` states, each component on its own."""
    items = ", ".join(f"rates[{i}] * state[{i}]" for i in range(size))
    namespace: dict[str, Any] = {}
    exec(f"def f(state, rates):\n    return ({items},)\n", namespace)
    return njit(namespace["f"], cache=False)


def _oscillator(state: tuple[float, float], omega: float) -> tuple[float, float]:
    position, velocity = state
    return velocity, -omega * omega * position


_oscillator_step = rk4_stepper(njit(_oscillator, cache=False))


@pytest.mark.parametrize("size", [1, 2, 5, 7])
def test_one_step_is_the_rk4_amplification_of_each_component(size: int) -> None:
    # on x' = lambda x one step multiplies by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, z = lambda dt
    step = rk4_stepper(_decoupled_kernel(size))
    rates = tuple(-10.0 * (i + 1) for i in range(size))
    state = tuple(1.0 + i for i in range(size))
    dt = 0.013
    after = step(state, dt, (rates,))
    assert len(after) == size
    for x0, x1, rate in zip(state, after, rates, strict=True):
        assert x1 == pytest.approx(rk4_amplification(complex(rate * dt)).real * x0, rel=1e-14)


def test_the_compiled_step_equals_the_plain_python_step() -> None:
    step = rk4_stepper(_decoupled_kernel(7))
    rates = (-3.0, -1.0, 0.5, 2.0, -7.0, -0.1, 4.0)
    state = (1.0, -2.0, 3.0, 0.25, -1.5, 9.0, 0.0)
    compiled = step(state, 0.01, (rates,))
    python = getattr(step, "py_func")(state, 0.01, (rates,))  # noqa: B009 - set by njit
    assert compiled == python  # the same operations in the same order: bit for bit


def test_harmonic_oscillator_converges_at_fourth_order_to_the_closed_form() -> None:
    omega, t_end = 2.0 * math.pi, 1.3

    def error(n: int) -> float:
        dt = t_end / n
        state: tuple[float, ...] = (1.0, 0.0)
        for _ in range(n):
            state = _oscillator_step(state, dt, (omega,))
        exact = (math.cos(omega * t_end), -omega * math.sin(omega * t_end))
        return math.hypot(state[0] - exact[0], (state[1] - exact[1]) / omega)

    coarse, fine = error(200), error(400)
    assert fine < 1e-7
    assert 14.0 < coarse / fine < 18.0  # halving dt divides the error by 2^4


def test_oscillator_steps_are_the_powers_of_the_rk4_matrix_polynomial() -> None:
    # a linear system x' = A x: one RK4 step is x+ = (I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24) x
    omega, dt, n = 3.0, 0.02, 50
    a = np.array([[0.0, 1.0], [-(omega**2), 0.0]]) * dt
    step_matrix = np.eye(2) + a + a @ a / 2 + a @ a @ a / 6 + a @ a @ a @ a / 24
    state: tuple[float, ...] = (0.3, -1.2)
    for _ in range(n):
        state = _oscillator_step(state, dt, (omega,))
    expected = np.linalg.matrix_power(step_matrix, n) @ np.array([0.3, -1.2])
    np.testing.assert_allclose(state, expected, rtol=1e-12, atol=1e-14)
