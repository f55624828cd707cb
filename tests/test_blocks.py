"""Every core block's outputs at hand-computed inputs, its Jacobian
against central differences, and its argument checks."""

import math

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks.blocks._util import central_difference


def check_jacobian(sys, t, x, u, rtol=1e-7):
    """sys.jacobian equals central differences of updfcn/outfcn."""
    A, B, C, D = sys.jacobian(t, np.asarray(x, float), np.asarray(u, float))
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    if sys.nstates:
        An = central_difference(lambda z: sys._rhs(t, z, u), x)
        Bn = central_difference(lambda z: sys._rhs(t, x, z), u) \
            if sys.ninputs else np.zeros((sys.nstates, 0))
        Cn = central_difference(lambda z: sys._out(t, z, u), x)
        assert np.allclose(A, An, rtol=rtol, atol=rtol)
        assert np.allclose(B, Bn, rtol=rtol, atol=rtol)
        assert np.allclose(C, Cn, rtol=rtol, atol=rtol)
    else:
        assert A.shape == (0, 0) and B.shape == (0, sys.ninputs)
        assert C.shape == (sys.noutputs, 0)
    Dn = central_difference(lambda z: sys._out(t, x, z), u) \
        if sys.ninputs else np.zeros((sys.noutputs, 0))
    assert D.shape == (sys.noutputs, sys.ninputs)
    assert np.allclose(D, Dn, rtol=rtol, atol=rtol)
    # declared feedthrough covers every real dependence
    ft = getattr(sys, 'feedthrough', True)
    ft = np.broadcast_to(ft, D.shape)
    assert not np.any((np.abs(Dn) > 1e-9) & ~ft)


# -- plant ------------------------------------------------------------------

def test_plant_signals_and_dynamics(rng):
    arm = nfb.TwoLinkArm(m1=1.2, m2=0.9)
    plant = nfb.arm_plant(arm)
    assert plant.input_labels == ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']
    assert plant.output_labels == ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']
    assert plant.state_labels == ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']
    x = rng.normal(size=4)
    u = rng.normal(size=4)
    dx = plant._rhs(0.0, x, u)
    assert np.allclose(dx[:2], x[2:])
    assert np.allclose(dx[2:], arm.forward_dynamics(x[:2], x[2:], u[:2],
                                                    u[2:]))
    assert np.allclose(plant._out(0.0, x, u), x)
    check_jacobian(plant, 0.0, x, u)


def test_plant_schedule():
    arm = nfb.TwoLinkArm()
    light = arm.replace(m2=0.8)
    plant = nfb.arm_plant(arm, schedule=[(5.0, light)])
    assert plant.breakpoints == (5.0,)
    x, u = np.array([0.1, 0.2, 0.3, 0.4]), np.array([1.0, 2.0, 0.0, 0.0])
    assert np.allclose(plant._rhs(4.999, x, u)[2:],
                       arm.forward_dynamics(x[:2], x[2:], u[:2]))
    assert np.allclose(plant._rhs(5.0, x, u)[2:],
                       light.forward_dynamics(x[:2], x[2:], u[:2]))
    with pytest.raises(ValueError, match='increasing'):
        nfb.arm_plant(arm, schedule=[(5.0, light), (4.0, arm)])
    with pytest.raises(ValueError, match='joints'):
        nfb.arm_plant(arm, schedule=[(5.0, nfb.ThreeLinkArm())])


def test_plant_three_links_and_initial_state():
    plant = nfb.arm_plant(nfb.ThreeLinkArm(), q0=[0.1, 0.2, 0.3])
    assert plant.ninputs == 6 and plant.nstates == 6
    assert plant.x0.tolist() == [0.1, 0.2, 0.3, 0, 0, 0]
    with pytest.raises(ValueError, match='q0'):
        nfb.arm_plant(nfb.TwoLinkArm(), q0=[1.0])
    with pytest.raises(TypeError, match='model'):
        nfb.arm_plant(object())


# -- references -------------------------------------------------------------

def test_sinusoid_reference_is_the_papers():
    ref = nfb.sinusoid_reference()
    assert ref.output_labels == ['qd[0]', 'qd[1]', 'dqd[0]', 'dqd[1]',
                                 'ddqd[0]', 'ddqd[1]']
    for t in (0.0, 0.7, 3.0):
        y = ref.output(t, [], [])
        assert np.allclose(y, [math.sin(t), math.cos(t), math.cos(t),
                               -math.sin(t), -math.sin(t), -math.cos(t)])
    check_jacobian(ref, 1.0, [], [])


def test_reference_derivatives_are_consistent():
    """dqd is the derivative of qd, and ddqd of dqd (central differences)."""
    h = 1e-5
    for ref in (nfb.sinusoid_reference([0.5, 2.0], [1.0, 3.0], 0.2, 0.1),
                nfb.quintic_reference([0, 1], [1, -1], 0.5, 2.5)):
        for t in (0.7, 1.3, 2.0):
            y = lambda s: ref.output(s, [], [])
            d = (y(t + h) - y(t - h)) / (2 * h)
            assert np.allclose(d[:4], y(t)[2:], atol=1e-7)


def test_quintic_endpoints():
    ref = nfb.quintic_reference([0.0, 1.0], [1.0, -1.0], 1.0, 3.0)
    assert np.allclose(ref.output(1.0, [], []), [0, 1, 0, 0, 0, 0])
    assert np.allclose(ref.output(3.0, [], []), [1, -1, 0, 0, 0, 0])
    assert np.allclose(ref.output(10.0, [], []), [1, -1, 0, 0, 0, 0])
    # midpoint of the quintic: halfway, peak velocity 15/8 * d / T
    assert np.allclose(ref.output(2.0, [], [])[:4],
                       [0.5, 0.0, 15 / 8 / 2, -2 * 15 / 8 / 2])
    with pytest.raises(ValueError, match='tf'):
        nfb.quintic_reference([0, 0], [1, 1], 2.0, 1.0)


def test_function_reference():
    ref = nfb.function_reference(
        lambda t: ([t, t**2], [1.0, 2 * t], [0.0, 2.0]), 2)
    assert ref.output(3.0, [], []).tolist() == [3, 9, 1, 6, 0, 2]
    bad = nfb.function_reference(lambda t: ([t], [1.0], [0.0]), 2)
    with pytest.raises(ValueError, match='shape'):
        bad.output(0.0, [], [])
    with pytest.raises(TypeError, match='callable'):
        nfb.function_reference(3, 2)


# -- filtered error -----------------------------------------------------------

def test_filtered_error_by_hand():
    err = nfb.filtered_error(Lambda=[5.0, 2.0])
    q, dq = np.array([0.1, -0.2]), np.array([0.3, 0.4])
    qd, dqd, ddqd = np.array([0.5, 0.5]), np.array([-1.0, 1.0]), \
        np.array([2.0, 3.0])
    y = err.output(0.0, [], np.concatenate((q, dq, qd, dqd, ddqd)))
    e = [0.4, 0.7]
    de = [-1.3, 0.6]
    r = [-1.3 + 5 * 0.4, 0.6 + 2 * 0.7]
    z1 = [2.0 + 5 * -1.3, 3.0 + 2 * 0.6]
    z2 = [-1.0 + 5 * 0.4, 1.0 + 2 * 0.7]
    expected = e + de + r + z1 + z2 + list(np.sin(q)) + list(np.cos(q)) \
        + list(dq)
    assert np.allclose(y, expected)
    assert err.output_labels[:6] == ['e[0]', 'e[1]', 'de[0]', 'de[1]',
                                     'r[0]', 'r[1]']
    assert err.output_labels[6:] == [f'x[{k}]' for k in range(10)]


def test_filtered_error_full_matrix(rng):
    L = np.array([[4.0, 1.0], [1.0, 3.0]])
    err = nfb.filtered_error(L)
    u = rng.normal(size=10)
    y = err.output(0.0, [], u)
    e, de = u[4:6] - u[:2], u[6:8] - u[2:4]
    assert np.allclose(y[4:6], de + L @ e)
    check_jacobian(err, 0.0, [], u)


@pytest.mark.parametrize('Lambda', [-1.0, [1.0, 0.0], [[1, 2], [0, 1]],
                                    [[1, 2], [2, 1]], [1.0, 2.0, 3.0]])
def test_filtered_error_rejects_bad_lambda(Lambda):
    with pytest.raises(ValueError, match='Lambda'):
        nfb.filtered_error(Lambda)


# -- disturbances -------------------------------------------------------------

def test_disturbances_by_hand():
    assert nfb.constant_disturbance(20.0).output(3.0, [], []).tolist() == \
        [20.0, 20.0]
    sig = nfb.Window(nfb.Constant(10.0) + nfb.Sinusoid(5.0, 18 * np.pi),
                     10.0, 20.0)
    d = nfb.disturbance(sig)
    assert d.output_labels == ['tau_d[0]', 'tau_d[1]']
    assert np.allclose(d.output(9.99, [], []), 0)
    t = 10.0 + 1 / 36                      # quarter period: sin = 1
    assert np.allclose(d.output(t, [], []), 15.0)
    assert np.allclose(d.output(20.0, [], []), 0)
    assert d.breakpoints == (10.0, 20.0)
    assert math.isclose(d.max_step, 0.1 / 9)
    per_joint = nfb.disturbance(nfb.Constant([1.0, -2.0])
                                + nfb.FunctionSignal(lambda t: [t, t]))
    assert per_joint.output(2.0, [], []).tolist() == [3.0, 0.0]
    assert nfb.disturbance(lambda t: [0.0, t]).output(
        1.5, [], []).tolist() == [0.0, 1.5]
    check_jacobian(d, 12.0, [], [])


def test_disturbance_errors():
    with pytest.raises(ValueError, match='3 values'):
        nfb.disturbance(nfb.Constant([1.0, 2.0]), n=3)
    with pytest.raises(TypeError, match='signal'):
        nfb.disturbance(5.0)
    with pytest.raises(ValueError, match='t_off'):
        nfb.Window(nfb.Constant(1.0), 5.0, 4.0)


# -- robustifying terms -------------------------------------------------------

def test_robust_terms_by_hand():
    lin = nfb.robust_term('linear', 300.0)
    assert lin.input_labels == ['e[0]', 'e[1]']
    assert np.allclose(lin.output(0, [], [0.01, -0.02]), [-3.0, 6.0])
    th = nfb.robust_term('tanh', [2.0, 4.0], width=0.1)
    assert th.input_labels == ['r[0]', 'r[1]']
    assert np.allclose(th.output(0, [], [0.1, -0.05]),
                       [-2 * np.tanh(1.0), 4 * np.tanh(0.5)])
    sg = nfb.robust_term('sign', 3.0)
    assert np.allclose(sg.output(0, [], [0.1, -0.05]), [-3.0, 3.0])
    for block, u in ((lin, [0.3, -0.1]), (th, [0.02, -0.3]),
                     (sg, [0.4, -0.2])):
        check_jacobian(block, 0.0, [], u)


def test_robust_term_is_restoring():
    """tau = ... - v: the term pushes tau in the direction of the error."""
    for kind in ('linear', 'tanh', 'sign'):
        v = nfb.robust_term(kind, 10.0).output(0, [], [0.2, -0.3])
        assert np.all(-v * np.array([0.2, -0.3]) > 0)


def test_robust_term_errors():
    with pytest.raises(ValueError, match='kind'):
        nfb.robust_term('quadratic')
    with pytest.raises(ValueError, match='gain'):
        nfb.robust_term('tanh', -1.0)
    with pytest.raises(ValueError, match='gain'):
        nfb.robust_term('linear', [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='width'):
        nfb.robust_term('tanh', 1.0, width=0.0)


# -- torque sum ----------------------------------------------------------------

def test_torque_sum_by_hand(rng):
    s = nfb.torque_sum(Kv=[20.0, 10.0])
    assert s.input_labels == ['fhat[0]', 'fhat[1]', 'r[0]', 'r[1]', 'v[0]',
                              'v[1]']
    assert np.allclose(s.output(0, [], [1, 2, 0.1, 0.2, -3, 4]),
                       [1 + 2 + 3, 2 + 2 - 4])
    s2 = nfb.torque_sum(Kv=20.0, robust=False)
    assert s2.ninputs == 4
    assert np.allclose(s2.output(0, [], [1, 2, 0.1, 0.2]), [3, 6])
    check_jacobian(s, 0.0, [], rng.normal(size=6))
    with pytest.raises(ValueError, match='Kv'):
        nfb.torque_sum(Kv=-20.0)


# -- CT-PD -----------------------------------------------------------------------

def test_ctpd_by_hand(rng):
    arm = nfb.TwoLinkArm(m1=1.1, m2=0.9)
    ctpd = nfb.ctpd_controller(arm, Kp=100.0, Kv=20.0)
    assert ctpd.output_labels == ['tau[0]', 'tau[1]']
    q, dq, qd, dqd, ddqd = rng.normal(size=(5, 2))
    a = ddqd + 20 * (dqd - dq) + 100 * (qd - q)
    tau = ctpd.output(0, [], np.concatenate((q, dq, qd, dqd, ddqd)))
    assert np.allclose(tau, arm.inertia(q) @ a + arm.coriolis(q, dq) @ dq
                       + arm.gravity(q))
    # with the exact model the closed-loop error obeys dde + Kv de + Kp e = 0
    ddq = arm.forward_dynamics(q, dq, tau)
    e, de, dde = qd - q, dqd - dq, ddqd - ddq
    assert np.allclose(dde + 20 * de + 100 * e, 0, atol=1e-10)
    check_jacobian(ctpd, 0.0, [], np.concatenate((q, dq, qd, dqd, ddqd)))
    # a model without closed-form derivatives uses central differences
    c3 = nfb.ctpd_controller(nfb.ThreeLinkArm())
    check_jacobian(c3, 0.0, [], rng.normal(size=15), rtol=1e-6)


def test_ctpd_errors():
    with pytest.raises(ValueError, match='Kp'):
        nfb.ctpd_controller(nfb.TwoLinkArm(), Kp=[[1, 0], [0, -1]])
    with pytest.raises(ValueError, match='Kv'):
        nfb.ctpd_controller(nfb.TwoLinkArm(), Kv=[1, 2, 3])


def test_custom_signal_names():
    plant = nfb.arm_plant(nfb.TwoLinkArm(), inputs=['u0', 'u1', 'w0', 'w1'])
    assert plant.input_labels == ['u0', 'u1', 'w0', 'w1']
    with pytest.raises(ValueError, match='inputs'):
        nfb.arm_plant(nfb.TwoLinkArm(), inputs=['u0'])


@pytest.mark.parametrize('call, name', [
    (lambda: nfb.filtered_error(Lambda='a'), 'Lambda'),
    (lambda: nfb.torque_sum(Kv='a'), 'Kv'),
    (lambda: nfb.ctpd_controller(nfb.TwoLinkArm(), Kp='a'), 'Kp'),
    (lambda: nfb.robust_term('tanh', 1.0, width='a'), 'width'),
    (lambda: nfb.robust_term('tanh', 'a'), 'gain'),
    (lambda: nfb.Constant('a'), 'value'),
    (lambda: nfb.Sinusoid(1.0, 'fast'), 'omega'),
    (lambda: nfb.Window(nfb.Constant(1.0), 'now'), 't_on'),
    (lambda: nfb.FunctionSignal(lambda t: t, max_step='a'), 'max_step'),
    (lambda: nfb.Friction(viscous='a'), 'viscous'),
    (lambda: nfb.sinusoid_reference(amplitude='a'), 'amplitude'),
    (lambda: nfb.quintic_reference(['a'], [1.0]), 'q0'),
])
def test_non_numeric_arguments_are_named(call, name):
    with pytest.raises((TypeError, ValueError), match=name):
        call()


def test_sinusoid_reference_size_errors_name_n():
    with pytest.raises(ValueError, match='n must'):
        nfb.sinusoid_reference(n=0)
    ref = nfb.sinusoid_reference(n=3)       # default phases follow n
    assert np.allclose(ref.output(0.0, [], [])[:3], [0.0, 1.0, 0.0])
