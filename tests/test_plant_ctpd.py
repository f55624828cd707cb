"""The planar-chain kernels, the plant and CT-PD blocks built on them:
closed forms, analytic Jacobians, run-time params, schedules, pickling and
numba."""

import json
import math
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
import scipy.integrate

import nfblocks as nfb
from nfblocks.blocks._block import jit_kernels
from nfblocks.blocks._util import central_difference
from nfblocks.blocks.ctpd import ctpd_model
from nfblocks.blocks.plant import plant_model
from nfblocks.models import kernels as K


# -- an independent closed form of the two-link arm (the docstring's) --------

def closed_form(m1, m2, a1, a2, g, q, dq):
    """M, Vm, G of the two-link arm as printed in TwoLinkArm's docstring."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    M = np.array([
        [(m1 + m2) * a1**2 + m2 * a2**2 + 2 * m2 * a1 * a2 * c2,
         m2 * a2**2 + m2 * a1 * a2 * c2],
        [m2 * a2**2 + m2 * a1 * a2 * c2, m2 * a2**2]])
    Vm = m2 * a1 * a2 * s2 * np.array([[-dq[1], -(dq[0] + dq[1])],
                                       [dq[0], 0.0]])
    G = np.array([(m1 + m2) * g * a1 * c1 + m2 * g * a2 * c12,
                  m2 * g * a2 * c12])
    return M, Vm, G


def random_arms(rng, count=5):
    for _ in range(count):
        m1, m2, a1, a2 = rng.uniform(0.3, 2.5, 4)
        yield dict(m1=m1, m2=m2, a1=a1, a2=a2, g=rng.uniform(0, 10))


def test_two_link_arm_equals_its_closed_form(rng):
    for kw in random_arms(rng):
        arm = nfb.TwoLinkArm(**kw)
        for _ in range(10):
            q, dq, tau = rng.uniform(-3, 3, (3, 2))
            M, Vm, G = closed_form(q=q, dq=dq, **kw)
            np.testing.assert_allclose(arm.inertia(q), M, rtol=1e-12,
                                       atol=1e-12)
            np.testing.assert_allclose(arm.coriolis(q, dq), Vm, rtol=1e-12,
                                       atol=1e-12)
            np.testing.assert_allclose(arm.gravity(q), G, rtol=1e-12,
                                       atol=1e-12)
            np.testing.assert_allclose(arm.bias(q, dq), Vm @ dq + G,
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(
                arm.forward_dynamics(q, dq, tau),
                np.linalg.solve(M, tau - Vm @ dq - G), rtol=1e-12,
                atol=1e-12)
            np.testing.assert_allclose(
                arm.inverse_dynamics(q, dq, tau), M @ tau + Vm @ dq + G,
                rtol=1e-12, atol=1e-12)


def test_planar_two_links_equals_two_link_arm(rng):
    f = nfb.Friction(viscous=[0.3, 0.1], coulomb=0.4, smoothing=0.2)
    for kw in random_arms(rng, 3):
        a = nfb.TwoLinkArm(**kw, friction=f)
        p = nfb.PlanarArm([kw['m1'], kw['m2']], [kw['a1'], kw['a2']],
                          kw['g'], friction=f)
        for key, value in a.kernel_params().items():
            np.testing.assert_array_equal(value, p.kernel_params()[key])
        q, dq, tau, td = rng.normal(size=(4, 2))
        for name, args in (('inertia', (q,)), ('coriolis', (q, dq)),
                           ('gravity', (q,)), ('friction', (dq,)),
                           ('bias', (q, dq)), ('energy', (q, dq)),
                           ('forward_dynamics', (q, dq, tau, td)),
                           ('inverse_dynamics', (q, dq, tau)),
                           ('inertia_derivative', (q,)),
                           ('bias_jacobians', (q, dq)),
                           ('jacobians', (q, dq, tau, td))):
            np.testing.assert_array_equal(getattr(a, name)(*args),
                                          getattr(p, name)(*args))


def kernel_values(fns, model, q, dq, tau, td):
    """Every kernel's result, through ``fns`` (the module or py_funcs)."""
    kp = model.kernel_params()
    n = model.n
    ma = (kp['masses'], kp['lengths'])
    full = ma + (kp['g'], kp['viscous'], kp['coulomb'], kp['smoothing'])
    out = {}
    M = np.empty((n, n))
    fns['inertia'](q, *ma, M)
    out['inertia'] = M
    dM = np.empty((n, n, n))
    fns['inertia_derivative'](q, *ma, dM)
    out['inertia_derivative'] = dM
    Vm = np.empty((n, n))
    fns['coriolis'](q, dq, *ma, Vm)
    out['coriolis'] = Vm
    G = np.empty(n)
    fns['gravity'](q, *ma, kp['g'], G)
    out['gravity'] = G
    F = np.empty(n)
    fns['friction'](dq, kp['viscous'], kp['coulomb'], kp['smoothing'], F)
    out['friction'] = F
    N = np.empty(n)
    fns['bias'](q, dq, *full, N)
    out['bias'] = N
    ddq = np.empty(n)
    fns['forward_dynamics'](q, dq, tau, td, *full, ddq)
    out['forward_dynamics'] = ddq
    t = np.empty(n)
    fns['inverse_dynamics'](q, dq, tau, *full, t)
    out['inverse_dynamics'] = t
    J = np.empty((3, n, n))
    fns['forward_jacobians'](q, dq, tau, td, *full, J[0], J[1], J[2])
    out['jacobians'] = J
    B = np.empty((2, n, n))
    fns['bias_jacobians'](q, dq, *full, B[0], B[1])
    out['bias_jacobians'] = B
    out['energy'] = fns['energy'](q, dq, *ma, kp['g'])
    out['potential'] = fns['potential'](q, *ma, kp['g'])
    return out


def method_values(model, q, dq, tau, td):
    return {'inertia': model.inertia(q),
            'inertia_derivative': model.inertia_derivative(q),
            'coriolis': model.coriolis(q, dq), 'gravity': model.gravity(q),
            'friction': model.friction(dq), 'bias': model.bias(q, dq),
            'forward_dynamics': model.forward_dynamics(q, dq, tau, td),
            'inverse_dynamics': model.inverse_dynamics(q, dq, tau),
            'jacobians': np.array(model.jacobians(q, dq, tau, td)),
            'bias_jacobians': np.array(model.bias_jacobians(q, dq)),
            'energy': model.energy(q, dq), 'potential': model.potential(q)}


MODELS = [
    nfb.TwoLinkArm(m1=1.3, m2=0.6, a1=0.8, a2=1.1),
    nfb.TwoLinkArm(friction=nfb.Friction(viscous=[0.3, 0.2], coulomb=0.5,
                                         smoothing=0.3)),
    nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3)),
    nfb.PlanarArm([1.0, 2.0, 0.5, 0.3], [0.5, 0.4, 0.3, 0.2], g=9.81,
                  friction=nfb.Friction(0.1, 0.2, 0.5)),
]


@pytest.mark.parametrize('model', MODELS)
def test_kernels_python_and_jitted_equal_model_methods(model, rng):
    names = [n for n in K.__all__ if n not in ('JITTED',)]
    jitted = {n: getattr(K, n) for n in names}
    python = {n: getattr(fn, 'py_func', fn) for n, fn in jitted.items()}
    q, dq, tau, td = rng.uniform(-2, 2, (4, model.n))
    want = method_values(model, q, dq, tau, td)
    for fns in (python, jitted):
        got = kernel_values(fns, model, q, dq, tau, td)
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=1e-13,
                                       atol=1e-13, err_msg=key)
    assert K.JITTED and hasattr(K.forward_dynamics, 'py_func')


def test_kernels_without_numba_equal_jitted():
    """With numba's JIT disabled (the no-numba path), the same numbers."""
    code = (
        "import json, numpy as np, nfblocks as nfb\n"
        "arm = nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3),"
        " friction=nfb.Friction(0.2, 0.3, 0.4))\n"
        "q, dq, tau = np.array([[0.3, -0.5, 1.1], [0.7, 0.2, -0.4],"
        " [1.0, 2.0, -1.0]])\n"
        "print(json.dumps([arm.forward_dynamics(q, dq, tau).tolist(),"
        " np.array(arm.jacobians(q, dq, tau)).tolist()]))\n")
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    res = subprocess.run([sys.executable, '-c', code], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    fd, jac = json.loads(res.stdout)
    arm = nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3),
                           friction=nfb.Friction(0.2, 0.3, 0.4))
    q, dq, tau = np.array([[0.3, -0.5, 1.1], [0.7, 0.2, -0.4],
                           [1.0, 2.0, -1.0]])
    np.testing.assert_allclose(fd, arm.forward_dynamics(q, dq, tau),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(jac, arm.jacobians(q, dq, tau), rtol=1e-13,
                               atol=1e-13)


@pytest.mark.parametrize('model', MODELS)
def test_model_jacobians_equal_central_differences(model, rng):
    for _ in range(5):
        q, dq, tau, td = rng.uniform(-2, 2, (4, model.n))
        Ja = model.jacobians(q, dq, tau, td)
        Jn = nfb.numerical_jacobians(model, q, dq, tau, td)
        for a, b in zip(Ja, Jn):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7)
        dNdq, dNddq = model.bias_jacobians(q, dq)
        np.testing.assert_allclose(
            dNdq, central_difference(lambda z: model.bias(z, dq), q),
            rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(
            dNddq, central_difference(lambda z: model.bias(q, z), dq),
            rtol=1e-7, atol=1e-7)
        dM = model.inertia_derivative(q)
        for k in range(model.n):
            e = np.eye(model.n)[k]
            np.testing.assert_allclose(
                dM[k], central_difference(
                    lambda s: model.inertia(q + s[0] * e).ravel(),
                    [0.0]).reshape(model.n, model.n), rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize('n', [2, 3])
def test_inertia_spd_and_mdot_minus_2vm_skew(n, rng):
    for _ in range(5):
        arm = nfb.PlanarArm(rng.uniform(0.2, 3, n), rng.uniform(0.2, 2, n))
        q, dq, x = rng.uniform(-3, 3, (3, n))
        M = arm.inertia(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0
        Mdot = np.einsum('kij,k->ij', arm.inertia_derivative(q), dq)
        S = Mdot - 2 * arm.coriolis(q, dq)
        assert abs(x @ S @ x) < 1e-12 * (1 + np.abs(S).max())
        np.testing.assert_allclose(S, -S.T, atol=1e-12)


@pytest.mark.parametrize('model', [
    nfb.TwoLinkArm(m1=1.3, m2=0.7, friction=nfb.Friction(0.5, 0.5)),
    nfb.ThreeLinkArm(),
    nfb.PlanarArm([1.0, 0.5, 2.0, 0.7], [0.4, 1.0, 0.3, 0.8])])
def test_free_plant_conserves_energy(model):
    """tau = 0, and g and friction switched off through the params."""
    n = model.n
    plant = nfb.arm_plant(model, q0=np.linspace(0.3, -0.5, n),
                          dq0=np.linspace(1.0, 2.0, n))
    free = {'g': 0.0, 'viscous': 0.0, 'coulomb': 0.0}
    u = np.zeros(2 * n)
    sol = scipy.integrate.solve_ivp(
        lambda t, x: plant.dynamics(t, x, u, params=free), (0, 10),
        plant.x0, method='DOP853', rtol=1e-12, atol=1e-12)
    arm = plant_model(plant, free)(0.0)
    assert arm.g == 0.0 and arm.friction_model is None
    E = np.array([arm.energy(x[:n], x[n:]) for x in sol.y.T])
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8


# -- model API ---------------------------------------------------------------

def test_kernel_params_and_value_semantics():
    arm = nfb.TwoLinkArm(m2=0.8)
    kp = arm.kernel_params()
    assert set(kp) == {'masses', 'lengths', 'g', 'viscous', 'coulomb',
                       'smoothing'}
    assert kp['masses'].tolist() == [1.0, 0.8]
    assert kp['viscous'].tolist() == [0.0, 0.0] and kp['smoothing'] == 1e-2
    assert not kp['masses'].flags.writeable
    f = nfb.TwoLinkArm(friction=nfb.Friction(0.5, [1.0, 2.0], 0.1))
    assert f.kernel_params()['viscous'].tolist() == [0.5, 0.5]
    assert f.kernel_params()['coulomb'].tolist() == [1.0, 2.0]
    assert repr(arm) == ('TwoLinkArm(m1=1.0, m2=0.8, a1=1.0, a2=1.0, '
                         'g=9.8, friction=None)')
    assert nfb.TwoLinkArm().replace(m2=0.8) == arm
    assert hash(nfb.TwoLinkArm().replace(m2=0.8)) == hash(arm)
    assert arm != nfb.PlanarArm([1.0, 0.8], [1.0, 1.0])
    assert isinstance(arm, nfb.PlanarArm) and arm.n == 2
    assert (arm.m1, arm.m2, arm.a1, arm.a2) == (1.0, 0.8, 1.0, 1.0)
    assert pickle.loads(pickle.dumps(arm)) == arm
    assert pickle.loads(pickle.dumps(nfb.ThreeLinkArm())) == \
        nfb.ThreeLinkArm()
    with pytest.raises(AttributeError):
        arm.m2 = 2.0
    with pytest.raises(AttributeError):
        arm.masses = (1.0, 1.0)
    p3 = nfb.ThreeLinkArm().replace(masses=(1.0, 2.0, 3.0))
    assert p3.masses == (1.0, 2.0, 3.0) and type(p3) is nfb.PlanarArm


@pytest.mark.parametrize('kw, name', [
    (dict(m1='2.5'), 'm1'), (dict(m1=True), 'm1'), (dict(a2=np.bool_(1)),
                                                     'a2'),
    (dict(g='9.8'), 'g'), (dict(m2=None), 'm2'), (dict(a1=[1.0]), 'a1'),
])
def test_bools_and_strings_are_refused(kw, name):
    with pytest.raises(TypeError, match=name):
        nfb.TwoLinkArm(**kw)


def test_bad_planar_arguments():
    with pytest.raises(TypeError, match=r'masses\[1\]'):
        nfb.PlanarArm([1.0, '2'], [1.0, 1.0])
    with pytest.raises(TypeError, match=r'lengths\[0\]'):
        nfb.PlanarArm([1.0, 2.0], [True, 1.0])
    with pytest.raises(TypeError, match='masses'):
        nfb.PlanarArm('12', [1.0, 1.0])
    with pytest.raises(ValueError, match=r'masses\[0\]'):
        nfb.PlanarArm([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(TypeError, match='viscous'):
        nfb.Friction(viscous='0.5')
    with pytest.raises(TypeError, match='coulomb'):
        nfb.Friction(coulomb=True)
    with pytest.raises(TypeError, match='smoothing'):
        nfb.Friction(smoothing='1')
    with pytest.raises(ValueError, match='tau'):
        nfb.TwoLinkArm().forward_dynamics([0, 0], [0, 0], [0, 0, 0])
    with pytest.raises(TypeError, match='dq'):
        nfb.TwoLinkArm().coriolis([0, 0], ['a', 'b'])
    assert nfb.TwoLinkArm(m1=np.float32(2.0), a1=np.array(1.5)).m1 == 2.0


# -- the plant block ---------------------------------------------------------

PLANT_PARAMS = {'masses': [1.3, 0.7], 'lengths': [0.9, 1.2], 'g': 9.81,
                'viscous': [0.2, 0.4], 'coulomb': [0.3, 0.1],
                'smoothing': 0.2}


def random_params(rng, n, suffix=''):
    """Arm params away from every default (masses [1.3, 0.7] for two
    links), named with ``suffix``."""
    values = {'masses': [1.3, 0.7] if n == 2 else rng.uniform(0.5, 1.5, n),
              'lengths': rng.uniform(0.5, 1.5, n), 'g': 9.7,
              'viscous': rng.uniform(0, 1, n),
              'coulomb': rng.uniform(0, 1, n), 'smoothing': 0.5}
    return {k + suffix: v for k, v in values.items()}


def params_model(values):
    return nfb.TwoLinkArm(*values['masses'], *values['lengths'],
                          values['g'], nfb.Friction(values['viscous'],
                                                    values['coulomb'],
                                                    values['smoothing']))


def test_plant_is_a_block_with_the_models_params():
    arm = nfb.TwoLinkArm(m2=0.9)
    plant = nfb.arm_plant(arm, q0=[0.1, 0.2])
    assert isinstance(plant, nfb.Block)
    assert set(plant.params) == set(PLANT_PARAMS)
    assert plant.params['masses'].tolist() == [1.0, 0.9]
    assert plant.x0.tolist() == [0.1, 0.2, 0.0, 0.0]
    assert not plant.feedthrough.any() and plant.breakpoints == ()
    assert plant.has_jacobian


def test_plant_params_at_run_time_equal_a_rebuilt_plant(rng):
    plant = nfb.arm_plant(nfb.TwoLinkArm())
    rebuilt = nfb.arm_plant(params_model(PLANT_PARAMS))
    for _ in range(5):
        x, u = rng.normal(size=(2, 4))
        np.testing.assert_array_equal(
            plant.dynamics(0.3, x, u, params=PLANT_PARAMS),
            rebuilt.dynamics(0.3, x, u))
        for a, b in zip(plant.jacobian(0.3, x, u, params=PLANT_PARAMS),
                        rebuilt.jacobian(0.3, x, u)):
            np.testing.assert_array_equal(a, b)
    # one param alone; the others stay at their defaults
    light = nfb.arm_plant(nfb.TwoLinkArm(m2=0.8))
    x, u = rng.normal(size=(2, 4))
    np.testing.assert_array_equal(
        plant.dynamics(0.0, x, u, params={'masses': [1.0, 0.8]}),
        light.dynamics(0.0, x, u))
    assert plant_model(plant, {'masses': [1.0, 0.8]})(0.0) == \
        nfb.TwoLinkArm(m2=0.8)
    with pytest.raises(ValueError, match='masses'):
        plant.dynamics(0.0, x, u, params={'masses': [1.0, -1.0]})
    with pytest.raises(ValueError, match='masses'):
        plant.dynamics(0.0, x, u, params={'masses': [1.0, 1.0, 1.0]})


@pytest.mark.parametrize('model', [nfb.TwoLinkArm(), nfb.ThreeLinkArm()])
def test_plant_jacobian_equals_central_differences(model, rng):
    n = model.n
    plant = nfb.arm_plant(model)
    params = random_params(rng, n)
    for _ in range(5):
        x = rng.uniform(-2, 2, 2 * n)
        u = rng.normal(0, 5, 2 * n)
        A, B, C, D = plant.jacobian(0.0, x, u, params=params)
        np.testing.assert_allclose(A, central_difference(
            lambda z: plant.dynamics(0.0, z, u, params=params), x),
            rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(B, central_difference(
            lambda z: plant.dynamics(0.0, x, z, params=params), u),
            rtol=1e-7, atol=1e-7)
        np.testing.assert_array_equal(C, np.eye(2 * n))
        np.testing.assert_array_equal(D, np.zeros((2 * n, 2 * n)))


def test_plant_schedule_switches_at_its_times(rng):
    arm = nfb.TwoLinkArm()
    light, lighter = arm.replace(m2=0.8), arm.replace(m2=0.5, g=9.0)
    plant = nfb.arm_plant(arm, schedule=[(5.0, light), (7.0, lighter)])
    assert plant.breakpoints == (5.0, 7.0)
    assert plant.constants['switch_times'].tolist() == [5.0, 7.0]
    assert plant.constants['seg_masses'].tolist() == [[1.0, 0.8],
                                                      [1.0, 0.5]]
    x, u = rng.normal(size=(2, 4))
    for t, m in ((0.0, arm), (4.999, arm), (5.0, light), (6.9, light),
                 (7.0, lighter), (100.0, lighter)):
        np.testing.assert_array_equal(
            plant.dynamics(t, x, u)[2:],
            m.forward_dynamics(x[:2], x[2:], u[:2], u[2:]))
        np.testing.assert_array_equal(
            plant.jacobian(t, x, u)[0][2:, :2],
            m.jacobians(x[:2], x[2:], u[:2], u[2:])[0])
        assert plant_model(plant)(t) == m
    # params change the segment before the first switch only
    heavy = {'masses': [2.0, 2.0]}
    np.testing.assert_array_equal(
        plant.dynamics(1.0, x, u, params=heavy)[2:],
        nfb.TwoLinkArm(2.0, 2.0).forward_dynamics(x[:2], x[2:], u[:2],
                                                  u[2:]))
    np.testing.assert_array_equal(plant.dynamics(5.0, x, u, params=heavy),
                                  plant.dynamics(5.0, x, u))


class UserArm:
    """A user's own model: meets the Manipulator protocol, no kernels."""

    n = 2

    def __init__(self, arm):
        self.arm = arm

    def inertia(self, q):
        return self.arm.inertia(q)

    def coriolis(self, q, dq):
        return self.arm.coriolis(q, dq)

    def gravity(self, q):
        return self.arm.gravity(q)

    def friction(self, dq):
        return self.arm.friction(dq)

    def forward_dynamics(self, q, dq, tau, tau_d=None):
        return self.arm.forward_dynamics(q, dq, tau, tau_d)

    def inverse_dynamics(self, q, dq, ddq):
        return self.arm.inverse_dynamics(q, dq, ddq)


def test_plant_around_a_user_model(rng):
    arm = nfb.TwoLinkArm(m1=1.2)
    user = UserArm(arm)
    plant = nfb.arm_plant(user, schedule=[(2.0, UserArm(arm.replace(
        m2=0.5)))])
    ref = nfb.arm_plant(arm, schedule=[(2.0, arm.replace(m2=0.5))])
    assert plant.params == {}
    x, u = rng.normal(size=(2, 4))
    for t in (0.0, 3.0):
        np.testing.assert_allclose(plant.dynamics(t, x, u),
                                   ref.dynamics(t, x, u), rtol=1e-14)
        for a, b in zip(plant.jacobian(t, x, u), ref.jacobian(t, x, u)):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7)
    assert plant_model(plant)(0.0) is user
    jit = jit_kernels(plant)
    assert jit.compiled is False and 'numba' in jit.reason
    # a Python-only kernel still pickles when the model does
    again = pickle.loads(pickle.dumps(plant))
    np.testing.assert_array_equal(again.dynamics(0.0, x, u),
                                  plant.dynamics(0.0, x, u))


@pytest.mark.parametrize('model', [nfb.TwoLinkArm(), nfb.ThreeLinkArm(),
                                   nfb.PlanarArm([1, 2, 3, 4], [1, 1, 1, 1])])
def test_planar_blocks_jit(model, rng):
    n = model.n
    plant = nfb.arm_plant(model, schedule=[(1.0, model.replace(g=1.0))])
    ctpd = nfb.ctpd_controller(model)
    for blk in (plant, ctpd):
        jit = jit_kernels(blk)
        assert jit.compiled is True, jit.reason
    x, u = rng.normal(size=(2, 2 * n))
    for t in (0.5, 1.5):
        dx = np.empty(2 * n)
        jit_kernels(plant).update(t, x, u, plant.p, dx)
        np.testing.assert_allclose(dx, plant.dynamics(t, x, u), rtol=1e-13,
                                   atol=1e-13)
    uc = rng.normal(size=5 * n)
    y = np.empty(n)
    jit_kernels(ctpd).output(0.0, np.zeros(0), uc, ctpd.p, y)
    np.testing.assert_allclose(y, ctpd.output(0.0, [], uc), rtol=1e-13,
                               atol=1e-13)


def test_plant_and_ctpd_pickle(rng):
    arm = nfb.TwoLinkArm(friction=nfb.Friction(0.1, 0.2))
    plant = nfb.arm_plant(arm, schedule=[(5.0, arm.replace(m2=0.8))],
                          q0=[0.1, 0.2])
    ctpd = nfb.ctpd_controller(arm, Kp=[250.0, 300.0], Kv=20.0)
    x, u, uc = rng.normal(size=4), rng.normal(size=4), rng.normal(size=10)
    p2, c2 = pickle.loads(pickle.dumps((plant, ctpd)))
    for t in (0.0, 6.0):
        np.testing.assert_array_equal(p2.dynamics(t, x, u),
                                      plant.dynamics(t, x, u))
        np.testing.assert_array_equal(
            p2.dynamics(t, x, u, params={'masses': [2.0, 1.0]}),
            plant.dynamics(t, x, u, params={'masses': [2.0, 1.0]}))
    np.testing.assert_array_equal(p2.x0, plant.x0)
    assert p2.breakpoints == plant.breakpoints
    np.testing.assert_array_equal(c2.output(0.0, [], uc),
                                  ctpd.output(0.0, [], uc))
    np.testing.assert_array_equal(
        c2.output(0.0, [], uc, params={'Kp': 400.0}),
        ctpd.output(0.0, [], uc, params={'Kp': 400.0}))
    assert jit_kernels(p2).compiled and jit_kernels(c2).compiled


# -- CT-PD -------------------------------------------------------------------

def test_ctpd_params():
    arm = nfb.TwoLinkArm(m2=0.8)
    ctpd = nfb.ctpd_controller(arm, Kp=400.0, Kv=[20.0, 15.0])
    assert set(ctpd.params) == {'Kp', 'Kv', 'masses_hat', 'lengths_hat',
                                'g_hat', 'viscous_hat', 'coulomb_hat',
                                'smoothing_hat'}
    np.testing.assert_array_equal(ctpd.params['Kp'], 400 * np.eye(2))
    np.testing.assert_array_equal(ctpd.params['Kv'], np.diag([20.0, 15.0]))
    assert ctpd_model(ctpd) == arm
    # no name is shared with the plant's params
    assert not set(ctpd.params) & set(nfb.arm_plant(arm).params)
    with pytest.raises(ValueError, match='Kp'):
        ctpd.output(0.0, [], np.zeros(10), params={'Kp': -1.0})
    with pytest.raises(TypeError, match='Kv'):
        ctpd.output(0.0, [], np.zeros(10), params={'Kv': 'a'})


def ctpd_law(model, Kp, Kv, u):
    n = model.n
    q, dq, qd, dqd, ddqd = u.reshape(5, n)
    a = ddqd + Kv @ (dqd - dq) + Kp @ (qd - q)
    return model.inertia(q) @ a + model.bias(q, dq)


def test_ctpd_params_at_run_time_equal_a_rebuilt_controller(rng):
    ctpd = nfb.ctpd_controller(nfb.TwoLinkArm())
    hat = {k + '_hat': v for k, v in PLANT_PARAMS.items()}
    params = dict(hat, Kp=250.0, Kv=[[30.0, 1.0], [1.0, 25.0]])
    model = params_model(PLANT_PARAMS)
    rebuilt = nfb.ctpd_controller(model, Kp=250.0, Kv=params['Kv'])
    for _ in range(5):
        u = rng.normal(size=10)
        np.testing.assert_array_equal(ctpd.output(0.0, [], u, params=params),
                                      rebuilt.output(0.0, [], u))
        np.testing.assert_allclose(
            ctpd.output(0.0, [], u, params=params),
            ctpd_law(model, 250 * np.eye(2), np.array(params['Kv']), u),
            rtol=1e-12, atol=1e-12)
        for a, b in zip(ctpd.jacobian(0.0, [], u, params=params),
                        rebuilt.jacobian(0.0, [], u)):
            np.testing.assert_array_equal(a, b)
    # the plant's params do not reach the controller
    u = rng.normal(size=10)
    np.testing.assert_array_equal(
        ctpd.output(0.0, [], u, params=PLANT_PARAMS),
        ctpd.output(0.0, [], u))


@pytest.mark.parametrize('model', [nfb.TwoLinkArm(), nfb.ThreeLinkArm()])
def test_ctpd_jacobian_equals_central_differences(model, rng):
    n = model.n
    ctpd = nfb.ctpd_controller(model)
    params = dict(random_params(rng, n, '_hat'), Kp=250.0,
                  Kv=rng.uniform(10, 30, n))
    for _ in range(5):
        u = rng.normal(0, 1, 5 * n)
        A, B, C, D = ctpd.jacobian(0.0, [], u, params=params)
        assert A.shape == (0, 0) and B.shape == (0, 5 * n) and \
            C.shape == (n, 0)
        np.testing.assert_allclose(D, central_difference(
            lambda z: ctpd.output(0.0, [], z, params=params), u),
            rtol=1e-7, atol=1e-7)


def test_ctpd_with_a_user_model(rng):
    arm = nfb.TwoLinkArm(m1=1.4)
    user = nfb.ctpd_controller(UserArm(arm), Kp=250.0)
    ref = nfb.ctpd_controller(arm, Kp=250.0)
    assert set(user.params) == {'Kp', 'Kv'}
    u = rng.normal(size=10)
    np.testing.assert_allclose(user.output(0.0, [], u),
                               ref.output(0.0, [], u), rtol=1e-14)
    np.testing.assert_allclose(
        user.output(0.0, [], u, params={'Kp': 100.0}),
        ref.output(0.0, [], u, params={'Kp': 100.0}), rtol=1e-14)
    np.testing.assert_allclose(user.jacobian(0.0, [], u)[3],
                               ref.jacobian(0.0, [], u)[3], rtol=1e-6,
                               atol=1e-6)
    assert ctpd_model(user).arm is arm
    jit = jit_kernels(user)
    assert jit.compiled is False and 'numba' in jit.reason


def test_ctpd_exact_model_gives_the_linear_error_dynamics(rng):
    arm = nfb.ThreeLinkArm(m=(1.0, 0.7, 0.4), a=(0.9, 0.6, 0.3))
    ctpd = nfb.ctpd_controller(arm, Kp=[100.0, 200.0, 300.0], Kv=20.0)
    u = rng.normal(size=15)
    q, dq, qd, dqd, ddqd = u.reshape(5, 3)
    ddq = arm.forward_dynamics(q, dq, ctpd.output(0.0, [], u))
    e, de, dde = qd - q, dqd - dq, ddqd - ddq
    np.testing.assert_allclose(dde + 20 * de + np.diag([100, 200, 300]) @ e,
                               0, atol=1e-10)
