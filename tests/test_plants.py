"""Physics of every registered plant: energy, mass matrix, derivatives, linearisation."""

import numpy as np
import pytest

from conftest import random_states
from smctune.linear import linearise
from smctune.plants import CartPole, DoubleInvertedPendulum


def rk4(fun, x, dt, steps):
    for _ in range(steps):
        k1 = fun(x)
        k2 = fun(x + 0.5 * dt * k1)
        k3 = fun(x + 0.5 * dt * k2)
        k4 = fun(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_energy_is_conserved_without_input(plant, rng):
    x0 = random_states(plant, rng, 8, scale=0.6)
    e0 = plant.energy(x0)
    x1 = rk4(lambda x: plant.dynamics(x, 0.0), x0, 1e-4, 20000)  # 2 s
    scale = np.abs(e0) + 1.0
    assert np.all(np.abs(plant.energy(x1) - e0) / scale < 1e-9)
    assert np.any(np.abs(x1 - x0) > 0.1)  # the motion was not trivial


def test_input_does_work_equal_to_force_times_cart_speed(plant, rng):
    # dE/dt = u * z' for a force u on the cart (z is the last coordinate).
    x = random_states(plant, rng, 16)
    u = rng.uniform(-5, 5, 16)
    xdot = plant.dynamics(x, u)
    h = 1e-6
    dE = (plant.energy(x + h * xdot) - plant.energy(x - h * xdot)) / (2 * h)
    np.testing.assert_allclose(dE, u * x[:, -1], rtol=1e-6, atol=1e-7)


def _bodies(plant, q):
    """(mass, inertia, position (2,), orientation) of each body, from first principles."""
    p = plant.params
    if isinstance(plant, DoubleInvertedPendulum):
        th1, th2, z = q
        L1 = 2 * p.l2 if p.L2 is None else p.L2
        I2 = p.m2 * (2 * p.l2) ** 2 / 12 if p.I2 is None else p.I2
        I3 = p.m3 * (2 * p.l3) ** 2 / 12 if p.I3 is None else p.I3
        tip = np.array([z + L1 * np.sin(th1), L1 * np.cos(th1)])
        return [
            (p.m1, 0.0, np.array([z, 0.0]), 0.0),
            (p.m2, I2, np.array([z + p.l2 * np.sin(th1), p.l2 * np.cos(th1)]), th1),
            (p.m3, I3, tip + p.l3 * np.array([np.sin(th2), np.cos(th2)]), th2),
        ]
    th, z = q
    I = p.m_pole * (2 * p.l) ** 2 / 12 if p.I is None else p.I
    return [
        (p.m_cart, 0.0, np.array([z, 0.0]), 0.0),
        (p.m_pole, I, np.array([z + p.l * np.sin(th), p.l * np.cos(th)]), th),
    ]


def _independent_mass_matrix(plant, q, h=1e-6):
    """M = sum m J^T J + I Jw^T Jw with Jacobians by central differences of positions."""
    n = len(q)
    M = np.zeros((n, n))
    for body in range(len(_bodies(plant, q))):
        J = np.zeros((2, n))
        Jw = np.zeros(n)
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = h
            plus, minus = _bodies(plant, q + dq)[body], _bodies(plant, q - dq)[body]
            J[:, j] = (plus[2] - minus[2]) / (2 * h)
            Jw[j] = (plus[3] - minus[3]) / (2 * h)
        m, inertia = _bodies(plant, q)[body][:2]
        M += m * J.T @ J + inertia * np.outer(Jw, Jw)
    return M


def test_mass_matrix_matches_independent_derivation(plant, rng):
    for x in random_states(plant, rng, 5, scale=1.5):
        q = x[0::2]
        np.testing.assert_allclose(
            plant.mass_matrix_array(x), _independent_mass_matrix(plant, q), rtol=1e-8, atol=1e-10
        )


def test_potential_matches_heights(plant, rng):
    g = plant.params.g
    for x in random_states(plant, rng, 5, scale=1.5):
        q = x[0::2]
        V = sum(m * g * pos[1] for m, _, pos, _ in _bodies(plant, q))
        assert plant.energy(x * np.tile([1.0, 0.0], plant.n)) == pytest.approx(V, rel=1e-12)


def test_exact_derivatives_match_finite_differences(plant, rng):
    x = random_states(plant, rng, 10)
    xdot = plant.dynamics(x, rng.uniform(-3, 3, 10))
    f, b, fdot, bdot = plant.f_b_dot(x, xdot)
    h = 1e-6
    fp, bp = plant.f_b(x + h * xdot)
    fm, bm = plant.f_b(x - h * xdot)
    np.testing.assert_allclose(fdot, (fp - fm) / (2 * h), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(bdot, (bp - bm) / (2 * h), rtol=1e-6, atol=1e-8)
    np.testing.assert_array_equal(f, plant.f_b(x)[0])


def test_linearisation_matches_finite_differences(plant):
    A, b = linearise(plant)
    n2 = 2 * plant.n
    h = 1e-6
    A_fd = np.empty((n2, n2))
    for j in range(n2):
        e = np.zeros(n2)
        e[j] = h
        A_fd[:, j] = (plant.dynamics(e, 0.0) - plant.dynamics(-e, 0.0)) / (2 * h)
    b_fd = (plant.dynamics(np.zeros(n2), h) - plant.dynamics(np.zeros(n2), -h)) / (2 * h)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-8)
    assert np.linalg.eigvals(A).real.max() > 0  # upright is unstable


def test_cartpole_linearisation_matches_textbook():
    plant = CartPole()
    p = plant.params
    M, m, l, g = p.m_cart, p.m_pole, p.l, p.g
    I = p.pole_inertia
    den = (M + m) * (I + m * l**2) - (m * l) ** 2
    A, b = linearise(plant)
    assert A[1, 0] == pytest.approx((M + m) * m * g * l / den, rel=1e-12)
    assert A[3, 0] == pytest.approx(-((m * l) ** 2) * g / den, rel=1e-12)
    assert b[1] == pytest.approx(-m * l / den, rel=1e-12)
    assert b[3] == pytest.approx((I + m * l**2) / den, rel=1e-12)


def test_batched_evaluation_is_elementwise(plant, rng):
    x = random_states(plant, rng, 7)
    f, b = plant.f_b(x)
    for i in range(7):
        fi, bi = plant.f_b(x[i])
        np.testing.assert_array_equal(fi, f[i])
        np.testing.assert_array_equal(bi, b[i])
