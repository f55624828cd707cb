"""Tests of the manipulator models (the paper's eq. 11, section 6)."""

import numpy as np
import pytest
import scipy.integrate
import sympy as sp

import nfblocks as nfb
from nfblocks.models.arm import numerical_jacobians


def lagrangian_two_link(m1, m2, a1, a2, g):
    """Independent derivation: Euler-Lagrange equations of two tip masses.

    Returns a function (q, dq, tau) -> ddq built from sympy's symbolic
    M(q) and h(q, dq) = d/dt(dL/ddq) - M ddq - dL/dq.
    """
    q1, q2, d1, d2 = sp.symbols('q1 q2 d1 d2')
    x1, y1 = a1 * sp.cos(q1), a1 * sp.sin(q1)
    x2, y2 = x1 + a2 * sp.cos(q1 + q2), y1 + a2 * sp.sin(q1 + q2)
    q, dq = [q1, q2], [d1, d2]

    def vel(p):
        return sum(sp.diff(p, qi) * di for qi, di in zip(q, dq))

    T = sp.Rational(1, 2) * (m1 * (vel(x1)**2 + vel(y1)**2)
                             + m2 * (vel(x2)**2 + vel(y2)**2))
    V = g * (m1 * y1 + m2 * y2)
    L = T - V
    M = sp.Matrix(2, 2, lambda i, j: sp.diff(L, dq[i], dq[j]))
    # d/dt dL/ddq_i = sum_j M_ij ddq_j + sum_j d(dL/ddq_i)/dq_j dq_j
    h = sp.Matrix([sum(sp.diff(sp.diff(L, dq[i]), q[j]) * dq[j]
                       for j in range(2)) - sp.diff(L, q[i])
                   for i in range(2)])
    Mf = sp.lambdify((q1, q2), M, 'numpy')
    hf = sp.lambdify((q1, q2, d1, d2), h, 'numpy')

    def fd(qv, dqv, tau):
        Mv = np.array(Mf(*qv), dtype=float)
        hv = np.array(hf(*qv, *dqv), dtype=float).reshape(-1)
        return np.linalg.solve(Mv, tau - hv)

    return fd, Mf


@pytest.mark.parametrize('params', [
    dict(m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8),
    dict(m1=2.3, m2=0.7, a1=0.4, a2=1.3, g=9.81),
    dict(m1=0.5, m2=3.0, a1=1.7, a2=0.2, g=0.0),
])
def test_forward_dynamics_against_lagrangian(params, rng):
    arm = nfb.TwoLinkArm(**params)
    fd, Mf = lagrangian_two_link(**params)
    for _ in range(20):
        q, dq, tau = rng.uniform(-3, 3, size=(3, 2))
        ref = fd(q, dq, tau)
        got = arm.forward_dynamics(q, dq, tau)
        assert np.allclose(got, ref, rtol=1e-10, atol=1e-10)
        assert np.allclose(arm.inertia(q), np.array(Mf(*q), float),
                           rtol=1e-12, atol=1e-12)


def test_tau_d_enters_on_the_dynamics_side(rng):
    arm = nfb.TwoLinkArm()
    q, dq, tau, td = rng.normal(size=(4, 2))
    assert np.allclose(arm.forward_dynamics(q, dq, tau, td),
                       arm.forward_dynamics(q, dq, tau - td))


@pytest.mark.parametrize('model', [
    nfb.TwoLinkArm(m1=1.3, m2=0.6, a1=0.8, a2=1.1),
    nfb.TwoLinkArm(friction=nfb.Friction(viscous=[0.3, 0.2], coulomb=0.5)),
    nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3)),
    nfb.PlanarArm([1.0, 2.0, 0.5, 0.3], [0.5, 0.4, 0.3, 0.2]),
])
def test_round_trip_and_inertia(model, rng):
    n = model.n
    for _ in range(10):
        q, dq, ddq = rng.uniform(-2, 2, size=(3, n))
        tau = model.inverse_dynamics(q, dq, ddq)
        assert np.allclose(model.forward_dynamics(q, dq, tau), ddq,
                           rtol=1e-11, atol=1e-11)
        M = model.inertia(q)
        assert np.allclose(M, M.T, rtol=0, atol=1e-13)
        assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize('model', [
    nfb.TwoLinkArm(m1=1.3, m2=0.6, a1=0.8, a2=1.1),
    nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3)),
])
def test_mdot_minus_2vm_is_skew(model, rng):
    n = model.n
    h = 1e-6
    for _ in range(20):
        q, dq, x = rng.uniform(-2, 2, size=(3, n))
        Mdot = (model.inertia(q + h * dq) - model.inertia(q - h * dq)) / (2 * h)
        S = Mdot - 2 * model.coriolis(q, dq)
        assert abs(x @ S @ x) < 1e-7 * (1 + np.abs(S).max())
        assert np.allclose(S, -S.T, atol=1e-7)


def test_planar_arm_two_links_equals_two_link_arm(rng):
    a = nfb.TwoLinkArm(m1=1.4, m2=0.9, a1=0.7, a2=1.2, g=9.81)
    p = nfb.PlanarArm([1.4, 0.9], [0.7, 1.2], g=9.81)
    for _ in range(10):
        q, dq, tau = rng.normal(size=(3, 2))
        assert np.allclose(a.coriolis(q, dq), p.coriolis(q, dq), atol=1e-13)
        assert np.allclose(a.gravity(q), p.gravity(q), atol=1e-12)
        assert np.allclose(a.forward_dynamics(q, dq, tau),
                           p.forward_dynamics(q, dq, tau), atol=1e-12)


def test_gravity_is_gradient_of_potential(rng):
    for model in (nfb.TwoLinkArm(), nfb.ThreeLinkArm()):
        q = rng.normal(size=model.n)
        h = 1e-6
        grad = [(model.potential(q + h * e) - model.potential(q - h * e))
                / (2 * h) for e in np.eye(model.n)]
        assert np.allclose(model.gravity(q), grad, atol=1e-7)


@pytest.mark.parametrize('model', [nfb.TwoLinkArm(g=0.0),
                                   nfb.ThreeLinkArm(g=0.0)])
def test_energy_conserved_without_torque_gravity_friction(model):
    n = model.n

    def f(t, x):
        return np.concatenate((x[n:], model.forward_dynamics(
            x[:n], x[n:], np.zeros(n))))

    x0 = np.concatenate((np.linspace(0.3, -0.5, n), np.linspace(1.0, 2.0, n)))
    sol = scipy.integrate.solve_ivp(f, (0, 10), x0, method='DOP853',
                                    rtol=1e-13, atol=1e-13, dense_output=True)
    E = [model.energy(x[:n], x[n:]) for x in sol.y.T]
    drift = np.max(np.abs(np.array(E) - E[0])) / E[0]
    assert drift < 1e-8


def test_analytic_jacobians_equal_central_differences(rng):
    for model in (nfb.TwoLinkArm(m1=1.2, m2=0.8),
                  nfb.TwoLinkArm(friction=nfb.Friction(0.4, 0.3, 0.5))):
        for _ in range(10):
            q, dq, tau, td = rng.uniform(-2, 2, size=(4, 2))
            Ja = model.jacobians(q, dq, tau, td)
            Jn = numerical_jacobians(model, q, dq, tau, td)
            for a, b in zip(Ja, Jn):
                assert np.allclose(a, b, rtol=1e-7, atol=1e-7)


def test_friction():
    f = nfb.Friction(viscous=[0.5, 0.1], coulomb=2.0, smoothing=1e-3)
    arm = nfb.TwoLinkArm(friction=f)
    F = arm.friction([1.0, -2.0])
    assert np.allclose(F, [0.5 + 2.0, -0.2 - 2.0], atol=1e-12)
    assert np.allclose(nfb.TwoLinkArm().friction([1.0, 2.0]), 0)
    # friction dissipates: dq . F(dq) >= 0
    assert np.dot([1.0, -2.0], F) > 0


def test_replace_and_immutability():
    arm = nfb.TwoLinkArm()
    light = arm.replace(m2=0.8)
    assert light.m2 == 0.8 and arm.m2 == 1.0
    with pytest.raises(Exception):
        arm.m2 = 3.0
    with pytest.raises(TypeError, match='m3'):
        arm.replace(m3=1.0)


@pytest.mark.parametrize('kw, name', [
    (dict(m1=-1.0), 'm1'), (dict(m2=0.0), 'm2'), (dict(a1=-0.1), 'a1'),
    (dict(a2=float('nan')), 'a2'), (dict(g=-9.8), 'g'),
])
def test_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        nfb.TwoLinkArm(**kw)


def test_bad_sizes():
    arm = nfb.TwoLinkArm()
    with pytest.raises(ValueError, match='q'):
        arm.forward_dynamics([0, 0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match='masses and lengths'):
        nfb.PlanarArm([1, 1], [1, 1, 1])
    with pytest.raises(ValueError, match='masses'):
        nfb.PlanarArm([1, -1], [1, 1])
    with pytest.raises(ValueError, match='viscous'):
        nfb.Friction(viscous=-1)


def test_models_meet_protocol():
    for model in (nfb.TwoLinkArm(), nfb.ThreeLinkArm()):
        assert isinstance(model, nfb.Manipulator)
