"""Block kinds: the factories return blocks of a kind, the model functions
and the analysis read a block's model through its kind (a user's block of
a kind included), and copies and pickles keep the class."""

import copy
import math
import pickle

import numpy as np
import pytest

import nfblocks as nfb
import nfblocks.analysis as an
from nfblocks.blocks._block import Block
from nfblocks.blocks.ctpd import (ManipulatorCTPD, PlanarCTPD, SerialCTPD,
                                  ctpd_model)
from nfblocks.blocks.estimators import estimator_model
from nfblocks.blocks.nfn import NFN, NFNEstimator, nfn_model
from nfblocks.blocks.nn import NNEstimator, OneLayerNN, nn_model
from nfblocks.blocks.plant import (ManipulatorPlant, PlanarArmPlant,
                                   SerialArmPlant, plant_model)
from nfblocks.blocks.reference import SinusoidReference
from nfblocks.models.kernels import forward_dynamics

XF = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]


def _one_link_serial():
    return nfb.SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
                         rotations=[np.eye(3)], translations=[[0, 0, 0]],
                         masses=[1.0], coms=[[0.5, 0, 0]],
                         inertias=[np.eye(3) * 0.01])


class _Wrapped:
    """A user's model: a TwoLinkArm behind an object that is not one."""

    n = 2

    def __init__(self, arm):
        self.arm = arm

    def __getattr__(self, name):
        if name == 'arm':
            raise AttributeError(name)
        return getattr(self.arm, name)


# ---------------------------------------------------------------------------
# the bundled factories
# ---------------------------------------------------------------------------

def test_the_factories_return_blocks_of_their_kind():
    arm = nfb.TwoLinkArm()
    kinds = [
        (nfb.arm_plant(arm), PlanarArmPlant, nfb.ArmPlantBlock),
        (nfb.arm_plant(_one_link_serial()), SerialArmPlant,
         nfb.ArmPlantBlock),
        (nfb.arm_plant(_Wrapped(arm)), ManipulatorPlant, nfb.ArmPlantBlock),
        (nfb.nfn_estimator(XF, [1.8, 1.5], modification=None), NFNEstimator,
         nfb.EstimatorBlock),
        (nfb.nn_estimator(), NNEstimator, nfb.EstimatorBlock),
        (nfb.ctpd_controller(arm), PlanarCTPD, nfb.ModelBasedControllerBlock),
        (nfb.ctpd_controller(_one_link_serial()), SerialCTPD,
         nfb.ModelBasedControllerBlock),
        (nfb.ctpd_controller(_Wrapped(arm)), ManipulatorCTPD,
         nfb.ModelBasedControllerBlock),
        (nfb.sinusoid_reference(), SinusoidReference, Block),
    ]
    for block, cls, kind in kinds:
        assert type(block) is cls and isinstance(block, kind), block
    for block in (nfb.torque_sum(), nfb.filtered_error(),
                  nfb.quintic_reference([0, 0], [1, 1])):
        assert not isinstance(block, (nfb.ArmPlantBlock, nfb.EstimatorBlock,
                                      nfb.ModelBasedControllerBlock))


def test_the_model_functions_are_the_kinds_methods():
    arm = nfb.TwoLinkArm()
    sched = nfb.arm_plant(arm, schedule=[(2.0, arm.replace(m2=0.5))])
    pm = {'masses': [1.2, 0.9]}
    for t in (0.0, 1.9, 2.0, 5.0):
        assert plant_model(sched)(t) == sched.model_at(t)
        assert plant_model(sched, pm)(t) == sched.model_at(t, pm)
    assert sched.model_at(0.0, pm) == arm.replace(m1=1.2, m2=0.9)
    assert sched.model_at(3.0, pm) == arm.replace(m2=0.5)
    serial = _one_link_serial()
    assert nfb.arm_plant(serial).model_function()(7.0) is serial
    user = _Wrapped(arm)
    assert nfb.arm_plant(user).model_at(1.0) is user
    ctpd = nfb.ctpd_controller(arm)
    hat = {'masses_hat': [1.0, 0.7]}
    assert ctpd_model(ctpd, hat) == ctpd.model(hat) == arm.replace(m2=0.7)
    assert nfb.ctpd_controller(user).model() is user
    nfn = nfb.nfn_estimator(XF, [1.8, 1.5], bound=50.0, kappa=200.0)
    assert nfn_model(nfn, {'kappa': 30.0}).kappa == \
        nfn.model({'kappa': 30.0}).kappa == 30.0
    assert isinstance(estimator_model(nfn), NFN)
    nn = nfb.nn_estimator()
    assert nn_model(nn, {'F': 3.0}).F.tolist() == [3.0, 3.0]
    assert isinstance(estimator_model(nn), OneLayerNN)
    ref = nfb.sinusoid_reference([1.0, 2.0], 3.0)
    amp, omega, phase, offset = ref.sinusoid({'qd_offset': 0.5})
    assert amp.tolist() == [1.0, 2.0] and omega.tolist() == [3.0, 3.0]
    assert offset.tolist() == [0.5, 0.5]


def test_a_block_of_no_kind_is_refused_with_a_type_error():
    plain = nfb.torque_sum()
    for fn, what in ((estimator_model, 'estimator block'),
                     (plant_model, 'plant block'),
                     (ctpd_model, 'model-based controller block'),
                     (nfn_model, 'nfn_estimator'),
                     (nn_model, 'nn_estimator')):
        with pytest.raises(TypeError, match=what):
            fn(plain)
    with pytest.raises(TypeError, match='nfn_estimator'):
        nfn_model(nfb.nn_estimator())
    with pytest.raises(TypeError, match='nn_estimator'):
        nn_model(nfb.nfn_estimator(XF, 1.0, modification=None))
    with pytest.raises(TypeError, match='plant block'):
        plant_model(nfb.nn_estimator())


def test_copies_and_pickles_keep_the_class():
    arm = nfb.TwoLinkArm()
    blocks = [nfb.arm_plant(arm, schedule=[(1.0, arm.replace(m2=0.5))]),
              nfb.arm_plant(_one_link_serial()),
              nfb.nfn_estimator(XF, [1.8, 1.5], modification=None),
              nfb.nn_estimator(), nfb.ctpd_controller(arm),
              nfb.ctpd_controller(_one_link_serial()),
              nfb.sinusoid_reference()]
    for block in blocks:
        for again in (copy.copy(block), copy.deepcopy(block),
                      pickle.loads(pickle.dumps(block)),
                      block.copy(name='other')):
            assert type(again) is type(block)
            rng = np.random.default_rng(1)
            x = rng.uniform(-1, 1, block.nstates)
            u = rng.uniform(-1, 1, block.ninputs)
            np.testing.assert_array_equal(again.output(0.3, x, u),
                                          block.output(0.3, x, u))
        if isinstance(block, nfb.ArmPlantBlock):
            assert again.model_at(2.0) == block.model_at(2.0)
        elif hasattr(block, 'model'):
            same = again.model()
            assert type(same) is type(block.model())
    # closed_loop renames a controller's outputs on a copy (saturation)
    ctpd = nfb.ctpd_controller(arm)
    loop = nfb.closed_loop(nfb.arm_plant(arm), ctpd, saturation=30.0)
    inner = next(s for s in loop.syslist if s.name == 'ctpd')
    assert inner is not ctpd and type(inner) is PlanarCTPD
    assert inner.output_labels == ['tau_c[0]', 'tau_c[1]']
    assert ctpd_model(inner) == arm


def test_a_kind_without_its_method_cannot_be_made():
    class Half(nfb.EstimatorBlock):
        pass
    with pytest.raises(TypeError, match='abstract'):
        Half(None, _gain_output, inputs=['u'], outputs=['y'],
             params={'k': 1.0})


def _gain_output(t, x, u, p, y):
    y[0] = p.k * u[0]


# ---------------------------------------------------------------------------
# a user's blocks of a kind: a plant and an estimator
# ---------------------------------------------------------------------------

def _user_plant_update(t, x, u, p, dx):
    n = x.size // 2
    for i in range(n):
        dx[i] = x[n + i]
    forward_dynamics(x[:n], x[n:], u[:n], u[n:], p.link_masses,
                     p.link_lengths, p.gravity, p.no_friction,
                     p.no_friction, 1e-2, dx[n:])


def _states(t, x, u, p, y):
    for i in range(x.size):
        y[i] = x[i]


class UserPlant(nfb.ArmPlantBlock):
    """A two-link plant with its own params and kernel."""

    def model_at(self, t, params=None):
        p = self.p if params is None else self.param_tuple(params)
        (m1, m2), (a1, a2) = p.link_masses, p.link_lengths
        return nfb.TwoLinkArm(m1, m2, a1, a2)


def _plant(cls=UserPlant):
    sig = lambda b: [f'{b}[{i}]' for i in range(2)]      # noqa: E731
    return cls(_user_plant_update, _states, inputs=sig('tau') + sig('tau_d'),
               outputs=sig('q') + sig('dq'), states=sig('q') + sig('dq'),
               params={'link_masses': np.ones(2), 'link_lengths': np.ones(2)},
               constants={'gravity': 9.8, 'no_friction': np.zeros(2)},
               feedthrough=False, name='plant')


A, BETA, GAMMA = 0.6, 0.5, 0.4                     # nn_estimator's sigmoid


def _user_nn_output(t, x, u, p, y):
    n, L = y.size, p.L
    for i in range(n):
        y[i] = 0.0
    for l in range(L):
        s = A * 0.5 * (1.0 + math.tanh(0.5 * BETA * u[l])) - GAMMA
        for i in range(n):
            y[i] += x[l * n + i] * s


def _user_nn_update(t, x, u, p, dx):
    n, L = p.n, p.L
    for l in range(L):
        s = A * 0.5 * (1.0 + math.tanh(0.5 * BETA * u[l])) - GAMMA
        for i in range(n):
            dx[l * n + i] = s * p.gain[i] * u[L + i]


class UserNN(nfb.EstimatorBlock):
    """Lewis's one-layer NN, with its gain named ``gain``."""

    def model(self, params=None):
        return OneLayerNN(2, self.param_values(params)['gain'],
                          sigmoid=(A, BETA, GAMMA))


def _estimator(cls=UserNN, name='nn'):
    L = 10
    return cls(_user_nn_update, _user_nn_output,
               inputs=[f'x[{k}]' for k in range(L)] + ['r[0]', 'r[1]'],
               outputs=['fhat[0]', 'fhat[1]'],
               states=[f'W[{l},{i}]' for l in range(L) for i in range(2)],
               params={'gain': np.full(2, 50.0)},
               constants={'n': 2, 'L': L},
               feedthrough=np.hstack([np.ones((2, L), bool),
                                      np.zeros((2, 2), bool)]), name=name)


def test_a_users_blocks_of_a_kind_answer_the_model_functions():
    plant, est = _plant(), _estimator()
    assert plant_model(plant, {'link_masses': [1.0, 0.5]})(3.0) == \
        nfb.TwoLinkArm(m2=0.5)
    rng = np.random.default_rng(3)
    x, u = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    np.testing.assert_allclose(
        plant.dynamics(0.0, x, u),
        nfb.arm_plant(nfb.TwoLinkArm()).dynamics(0.0, x, u), rtol=1e-13)
    model = estimator_model(est, {'gain': [3.0, 1.0]})
    assert model.F.tolist() == [3.0, 1.0]
    W, xin, r = rng.normal(size=(10, 2)), rng.normal(size=10), \
        rng.normal(size=2)
    w, uin = W.ravel(), np.concatenate([xin, r])
    np.testing.assert_allclose(
        model.update(W, xin, r).ravel(),
        est.dynamics(0.0, w, uin, params={'gain': [3.0, 1.0]}), rtol=1e-13)
    np.testing.assert_allclose(model.output(W, xin), est.output(0, w, uin),
                               rtol=1e-13)
    assert type(pickle.loads(pickle.dumps(plant))) is UserPlant


@pytest.fixture(scope='module')
def runs():
    t = np.linspace(0.0, 1.0, 201)
    user = nfb.closed_loop(_plant(), _estimator(), name='user')
    ref = nfb.closed_loop(nfb.arm_plant(nfb.TwoLinkArm()),
                          nfb.nn_estimator(), name='bundled')
    kw = dict(backend='scheduled', rtol=1e-10, atol=1e-12)
    return ((user, nfb.simulate(user, t, **kw)),
            (ref, nfb.simulate(ref, t, **kw)))


def test_the_lyapunov_monitor_reads_a_users_blocks_through_their_kinds(runs):
    (user, ru), (ref, rr) = runs
    np.testing.assert_allclose(ru.states, rr.states, rtol=1e-7, atol=1e-9)
    mu, mr = an.lyapunov_monitor(user, ru), an.lyapunov_monitor(ref, rr)
    for key in ('V', 'V_r', 'V_w', 'dV', 'r_norm'):
        np.testing.assert_allclose(getattr(mu, key), getattr(mr, key),
                                   rtol=1e-6, atol=1e-9, err_msg=key)
    assert mu.V_w.max() > 0 and np.isclose(mu.mu_N, mr.mu_N, rtol=1e-6)
    fit = an.fit_reference_weights(user, ru)
    np.testing.assert_allclose(fit.W_star, mu.W_star, rtol=1e-12)


def test_the_analysis_refuses_blocks_of_no_kind_clearly(runs):
    (user, ru), _ = runs
    plain_plant = nfb.closed_loop(_plant(Block), _estimator(), name='plain')
    with pytest.raises(ValueError, match='plant block.*pass model='):
        an.lyapunov_monitor(plain_plant, ru)
    given = an.lyapunov_monitor(plain_plant, ru, model=nfb.TwoLinkArm())
    np.testing.assert_allclose(given.V, an.lyapunov_monitor(user, ru).V,
                               rtol=1e-12)
    plain_nn = nfb.closed_loop(_plant(), _estimator(Block), name='plain')
    with pytest.raises(TypeError, match="'nn' is not an estimator block"):
        an.lyapunov_monitor(plain_nn, ru)


def test_the_estimator_is_found_by_its_kind_whatever_its_name(runs):
    """A user's estimator named neither 'nfn' nor 'nn' is the loop's
    estimator because of its kind: the same V as under the name 'nn'."""
    (user, ru), _ = runs
    renamed = nfb.closed_loop(_plant(), _estimator(name='learned'),
                              name='renamed')
    rr = nfb.simulate(renamed, ru.time, backend='scheduled', rtol=1e-10,
                      atol=1e-12)
    mu, mr = an.lyapunov_monitor(user, ru), an.lyapunov_monitor(renamed, rr)
    assert mr.V_w.max() > 0
    np.testing.assert_allclose(mr.V, mu.V, rtol=1e-9, atol=1e-12)
