"""Oracles for the equations of motion: gymnasium's CartPole, energy, and the linearization."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.physics import CartPoleParams, clamp_force, derivatives, rk4_step, total_energy

G = 9.8


def frictionless(params: CartPoleParams) -> CartPoleParams:
    return dataclasses.replace(params, cart_friction=0.0, pole_friction=0.0)


def gymnasium_accelerations(state, force):
    """ẍ and θ̈ from gymnasium's own CartPole-v1 code (one Euler step recovers them)."""
    env = gym.make("CartPole-v1").unwrapped
    env.kinematics_integrator = "euler"
    env.force_mag = abs(force)
    env.reset(seed=0)
    env.state = np.array(state, dtype=np.float64)
    env.step(1 if force >= 0 else 0)
    new = env.state
    return (new[1] - state[1]) / env.tau, (new[3] - state[3]) / env.tau


@pytest.mark.parametrize("seed", range(5))
def test_single_pole_matches_gymnasium_cartpole_without_friction(seed):
    # gymnasium's constants are the single-pole benchmark's: M = 1, m = 0.1, half length 0.5, g 9.8
    params = frictionless(CartPoleParams.single())
    rng = np.random.default_rng(seed)
    for _ in range(20):
        state = rng.uniform([-2, -2, -0.5, -3], [2, 2, 0.5, 3])
        force = float(rng.uniform(-10, 10))
        xacc, thacc = gymnasium_accelerations(state, force)
        d = derivatives(state, force, params)
        np.testing.assert_allclose(d[[0, 2]], state[[1, 3]])
        np.testing.assert_allclose([d[1], d[3]], [xacc, thacc], rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("n_poles", [1, 2])
def test_energy_is_conserved_without_friction_and_force(n_poles):
    params = frictionless(CartPoleParams() if n_poles == 2 else CartPoleParams.single())
    start = np.array([0.0, 0.3, 0.4, -0.5, -0.2, 1.0][: 2 + 2 * n_poles])
    e0 = total_energy(start, params)

    def drift(h):
        s = start.copy()
        worst = 0.0
        for _ in range(int(round(10.0 / h))):  # 10 s, poles swinging through large angles
            s = rk4_step(s, 0.0, params, h)
            worst = max(worst, abs(total_energy(s, params) - e0))
        return worst

    d1, d2 = drift(0.01), drift(0.005)
    assert d1 < 1e-6 * max(1.0, abs(e0))
    # What is left is RK4's truncation error: halving the step shrinks it by about 2^4.
    assert d2 < d1 / 8


def analytic_linearization(params: CartPoleParams) -> np.ndarray:
    """A of ẋ = A x at the upright equilibrium, derived by hand from equations A.1 (μc = 0).

    sin θ ≈ θ, cos θ ≈ 1, θ̇² ≈ 0: m̃_i = m_i/4, F̃_i = ¾ (μp θ̇_i / l_i + m_i g θ_i),
    ẍ = (F + Σ F̃_i) / (M + Σ m_i/4), θ̈_i = −3/(4 l_i) (ẍ + g θ_i + μp θ̇_i / (m_i l_i)).
    """
    n = params.n_poles
    d = 2 + 2 * n
    g, mu = params.gravity, params.pole_friction
    ms, ls = params.pole_masses, params.half_lengths
    denom = params.cart_mass + sum(m / 4 for m in ms)
    xacc = np.zeros(d)  # row of ẍ in terms of the state
    for i, (m, ln) in enumerate(zip(ms, ls)):
        xacc[2 + 2 * i] = 0.75 * m * g / denom
        xacc[3 + 2 * i] = 0.75 * mu / ln / denom
    a = np.zeros((d, d))
    a[0, 1] = 1.0
    a[1] = xacc
    for i, (m, ln) in enumerate(zip(ms, ls)):
        a[2 + 2 * i, 3 + 2 * i] = 1.0
        row = xacc.copy()
        row[2 + 2 * i] += g
        row[3 + 2 * i] += mu / (m * ln)
        a[3 + 2 * i] = -0.75 / ln * row
    return a


@pytest.mark.parametrize("n_poles", [1, 2])
def test_linearization_at_upright_is_unstable_as_the_linear_equations_say(n_poles):
    base = CartPoleParams() if n_poles == 2 else CartPoleParams.single()
    params = dataclasses.replace(base, cart_friction=0.0)  # sgn(ẋ) has no derivative at 0
    d = 2 + 2 * n_poles
    eps = 1e-6
    jac = np.column_stack(
        [
            (derivatives(eps * e, 0.0, params) - derivatives(-eps * e, 0.0, params)) / (2 * eps)
            for e in np.eye(d)
        ]
    )
    a = analytic_linearization(params)
    np.testing.assert_allclose(jac, a, rtol=1e-6, atol=1e-6)
    ours = np.sort_complex(np.linalg.eigvals(jac))
    np.testing.assert_allclose(ours, np.sort_complex(np.linalg.eigvals(a)), rtol=1e-5, atol=1e-6)
    assert ours.real.max() > 1.0  # unstable: a pole falls with a time constant under a second
    if n_poles == 1:
        m, ln, big_m = 0.1, 0.5, 1.0  # closed form for one frictionless pole
        rate = math.sqrt(3 * G * (big_m + m) / (ln * (4 * big_m + m)))
        assert ours.real.max() == pytest.approx(rate, rel=1e-4)


def test_gravity_sign_convention_makes_upright_unstable_and_plus_g_stable():
    up = CartPoleParams.single(gravity=+9.8)
    d = derivatives([0.0, 0.0, 0.05, 0.0], 0.0, up)
    assert d[3] < 0  # with +9.8 a tilted pole would swing back: the wrong convention
    assert derivatives([0.0, 0.0, 0.05, 0.0], 0.0, CartPoleParams.single())[3] > 0


def test_cart_friction_opposes_motion_and_vanishes_at_rest():
    p = CartPoleParams.single()
    p0 = dataclasses.replace(p, cart_friction=0.0)
    rest = [0.0, 0.0, 0.0, 0.0]
    np.testing.assert_array_equal(derivatives(rest, 1.0, p), derivatives(rest, 1.0, p0))  # sgn 0
    moving = [0.0, 1.0, 0.0, 0.0]
    assert derivatives(moving, 1.0, p)[1] < derivatives(moving, 1.0, p0)[1]


def test_minimum_force_rule():
    p = CartPoleParams()
    fmin = 10 / 256
    assert clamp_force(0.0, p) == fmin
    assert clamp_force(1e-9, p) == fmin
    assert clamp_force(-1e-9, p) == -fmin
    assert clamp_force(-3.0, p) == -3.0
    assert clamp_force(fmin, p) == fmin


def test_task_table_constants_are_the_benchmarks():
    two = envs.task("2a").params
    assert (two.pole_masses, two.half_lengths, two.cart_mass) == ((0.1, 0.01), (0.5, 0.05), 1.0)
    assert (two.cart_friction, two.pole_friction, two.gravity) == (0.0005, 0.000002, -9.8)
    assert (two.dt, two.substeps, two.decision_seconds) == (0.01, 2, 0.02)
    assert envs.task("1b").params.pole_masses == (0.1,)
    assert envs.task("1a").failure_angle_deg == 12 and envs.task("2b").failure_angle_deg == 36


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"pole_masses": (0.1,), "half_lengths": (0.5, 0.05)}, "same length"),
        ({"pole_masses": (-0.1, 0.01)}, "positive"),
        ({"force_min": 11.0}, "force_min"),
    ],
)
def test_params_validation(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        CartPoleParams(**kwargs)
