"""Tests of nfblocks.blocks.nn: Lewis's one-layer NN (eqs. 2, 38)."""

import doctest
import math

import numpy as np
import pytest
import control as ct

from nfblocks.blocks import nn as nn_module
from nfblocks.blocks.nn import OneLayerNN, nn_estimator, nn_model
from nfblocks.blocks.nfn import nfn_estimator
from nfblocks.blocks.regressors import SigmoidTerms


def phi_loops(x, a=0.6, beta=0.5, gamma=0.4):
    return [a / (1.0 + math.exp(-beta * xi)) - gamma for xi in x]


def fd_jacobian(f, z, h=1e-6):
    z = np.asarray(z, dtype=float)
    cols = []
    for j in range(z.size):
        dz = np.zeros_like(z)
        dz[j] = h * max(1.0, abs(z[j]))
        cols.append((f(z + dz) - f(z - dz)) / (2 * dz[j]))
    return np.stack(cols, axis=-1)


def point(seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(10, 2)), rng.normal(size=10) * 3, \
        rng.normal(size=2)


def test_update_eq38_element_by_element():
    W, x, r = point(1)
    F = np.array([50.0, 30.0])
    phi = phi_loops(x)
    expected = np.zeros((10, 2))
    for l in range(10):
        for i in range(2):
            expected[l, i] = F[i] * phi[l] * r[i]
    model = OneLayerNN(2, F)
    np.testing.assert_allclose(model.update(W, x, r), expected, rtol=1e-13)
    est = nn_estimator(F=F)
    dW = est.dynamics(0, W.ravel(), np.concatenate([x, r]))
    for l in range(10):
        for i in range(2):
            assert dW[est.state_index[f'W[{l},{i}]']] == pytest.approx(
                expected[l, i], rel=1e-13)
    # scalar F = diag{50, 50} of section 6
    np.testing.assert_allclose(nn_estimator().dynamics(
        0, W.ravel(), np.concatenate([x, r])),
        (50.0 * np.outer(phi, r)).ravel(), rtol=1e-13)


def test_output_eq2_against_loops():
    W, x, _ = point(2)
    phi = phi_loops(x)
    expected = [sum(W[l, i] * phi[l] for l in range(10)) for i in range(2)]
    est = nn_estimator()
    np.testing.assert_allclose(est.output(0, W.ravel(),
                                          np.concatenate([x, [0, 0]])),
                               expected, rtol=1e-13)


def test_ports_and_initial_state():
    est = nn_estimator()
    assert est.input_labels == [f'x[{k}]' for k in range(10)] + \
        ['r[0]', 'r[1]']
    assert est.output_labels == ['fhat[0]', 'fhat[1]']
    assert est.nstates == 20 and est.name == 'nn'
    assert np.all(est.x0 == 0)
    W0 = np.arange(20.0).reshape(10, 2)
    np.testing.assert_array_equal(nn_estimator(W0=W0).x0, W0.ravel())
    assert isinstance(nn_model(est), OneLayerNN)
    assert nn_model(est).terms == SigmoidTerms.first_order(10, 0.6, 0.5, 0.4)
    # same ports as the NFN: interchangeable in a loop
    nfn = nfn_estimator([[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]],
                        [1.8, 1.5], modification=None)
    assert est.input_labels == nfn.input_labels
    assert est.output_labels == nfn.output_labels
    three = nn_estimator(3, sigmoid=(1.0, 1.0, 0.5), name='nn3')
    assert three.ninputs == 18 and three.nstates == 45
    with pytest.raises(AttributeError):
        nn_model(est).F = 3.0
    import pickle
    copy = pickle.loads(pickle.dumps(OneLayerNN(2, [5.0, 7.0])))
    np.testing.assert_array_equal(copy.F, [5.0, 7.0])
    assert copy.terms == nn_model(est).terms


def test_constant_drive_integrates_linearly():
    x, r = np.linspace(-2, 2, 10), np.array([0.2, -0.1])
    est = nn_estimator(F=[50.0, 20.0])
    T = np.linspace(0, 1, 11)
    U = np.tile(np.concatenate([x, r])[:, None], (1, len(T)))
    resp = ct.input_output_response(est, T, U, est.x0,
                                    solve_ivp_kwargs=dict(rtol=1e-10))
    dW = nn_model(est).update(np.zeros((10, 2)), x, r).ravel()
    np.testing.assert_allclose(resp.states, np.outer(dW, T), rtol=1e-8,
                               atol=1e-12)


@pytest.mark.parametrize('terms', [None, SigmoidTerms.products(10, 2)])
def test_block_jacobian_central_differences(terms):
    model_terms = terms
    est = nn_estimator(F=[50.0, 20.0], terms=model_terms)
    rng = np.random.default_rng(5)
    w = rng.normal(size=est.nstates)
    u = np.concatenate([rng.normal(size=10) * 2, [0.4, -0.3]])
    A, B, C, D = est.jacobian(0, w, u)
    assert not A.any()
    for jac, fd in [
            (A, fd_jacobian(lambda z: est.dynamics(0, z, u), w)),
            (B, fd_jacobian(lambda z: est.dynamics(0, w, z), u)),
            (C, fd_jacobian(lambda z: est.output(0, z, u), w)),
            (D, fd_jacobian(lambda z: est.output(0, w, z), u))]:
        assert jac.shape == fd.shape
        scale = max(np.max(np.abs(fd)), 1e-12)
        assert np.max(np.abs(jac - fd)) <= 1e-6 * scale


@pytest.mark.parametrize('kwargs, argname', [
    (dict(n=0), 'n'),
    (dict(F=0.0), 'F'),
    (dict(F=[1.0, 2.0, 3.0]), 'F'),
    (dict(terms=SigmoidTerms.first_order(5)), 'terms'),
    (dict(terms=[1, 2]), 'terms'),
    (dict(terms=SigmoidTerms.first_order(10), sigmoid=(1, 1, 1)), 'sigmoid'),
    (dict(sigmoid=0.5), 'sigmoid'),
    (dict(W0=np.zeros((2, 10))), 'W0'),
    (dict(inputs=['x']), 'inputs'),
    (dict(outputs=['a', 'a']), 'outputs'),
])
def test_bad_arguments(kwargs, argname):
    with pytest.raises(ValueError, match=rf'\b{argname}\b'):
        nn_estimator(**kwargs)


def test_a_joint_count_that_is_not_an_integer_is_a_type_error():
    with pytest.raises(TypeError, match=r'n must be an integer >= 1 \(the '
                                        r'number of joints\), got 2.0'):
        nn_estimator(n=2.0)


def test_docstring_examples_run():
    result = doctest.testmod(nn_module)
    assert result.attempted > 0 and result.failed == 0


# ------------------------------------------------------- the Block contract
import pickle  # noqa: E402

from nfblocks.blocks._block import Block, jit_kernels  # noqa: E402


def test_declared_block_and_run_time_F():
    est = nn_estimator(F=[50.0, 20.0])
    assert isinstance(est, Block)
    assert list(est.param_specs) == ['F'] and est.param_specs['F'].doc
    # no model object rides on the block: its kind's model() makes one
    # from the declarations
    assert 'model' not in vars(est) and est.model().F.tolist() == [50, 20]
    assert not hasattr(est, 'output_and_update')
    assert '(38)' in est.doc['equations'] and est.doc['summary']
    for value in est.constants.values():
        assert isinstance(value, (int, float, np.ndarray))
    W, x, r = point(3)
    w, u = W.ravel(), np.concatenate([x, r])
    other = nn_estimator(F=[3.0, 1.0])
    np.testing.assert_array_equal(est.dynamics(0, w, u, params={'F': [3, 1]}),
                                  other.dynamics(0, w, u))
    phi = phi_loops(x)
    np.testing.assert_allclose(
        est.dynamics(0, w, u, params={'F': [3, 1]}).reshape(10, 2),
        np.outer(phi, r) * [3.0, 1.0], rtol=1e-13)
    with pytest.raises(ValueError, match=r'\bF\b'):
        est.dynamics(0, w, u, params={'F': [1.0, 0.0]})
    model = nn_model(est, {'F': [3.0, 1.0]})
    np.testing.assert_array_equal(model.F, [3.0, 1.0])
    np.testing.assert_array_equal(model.update(W, x, r).ravel(),
                                  other.dynamics(0, w, u))
    np.testing.assert_array_equal(model.output(W, x), other.output(0, w, u))
    with pytest.raises(TypeError):
        nn_model(nfn_estimator([[-1.0, 1.0]] * 2, 1.0, modification=None))


@pytest.mark.parametrize('terms', [None, SigmoidTerms.products(10, 2)])
def test_jacobian_with_changed_F(terms):
    est = nn_estimator(F=[50.0, 20.0], terms=terms)
    rng = np.random.default_rng(6)
    w = rng.normal(size=est.nstates)
    u = np.concatenate([rng.normal(size=10) * 2, [0.4, -0.3]])
    params = {'F': [7.0, 90.0]}
    jacs = est.jacobian(0, w, u, params=params)
    fds = [fd_jacobian(lambda z: est.dynamics(0, z, u, params=params), w),
           fd_jacobian(lambda z: est.dynamics(0, w, z, params=params), u),
           fd_jacobian(lambda z: est.output(0, z, u, params=params), w),
           fd_jacobian(lambda z: est.output(0, w, z, params=params), u)]
    for jac, fd in zip(jacs, fds):
        scale = max(np.max(np.abs(fd)), 1e-12)
        assert np.max(np.abs(jac - fd)) <= 1e-6 * scale
    B0 = est.jacobian(0, w, u, params={})[1]  # {}: the defaults
    assert np.max(np.abs(B0 - jacs[1])) > 1e-3 * np.max(np.abs(jacs[1]))
    A, Bx, Br = nn_model(est).update_jacobian(w, u[:10], u[10:],
                                              params=params)
    np.testing.assert_array_equal(np.hstack([Bx, Br]), jacs[1])


@pytest.mark.parametrize('terms', [None, SigmoidTerms.products(10, 2)])
def test_pickle_and_jitted_kernels(terms):
    est = nn_estimator(F=[50.0, 20.0], terms=terms, name='nnx')
    copy = pickle.loads(pickle.dumps(est))
    rng = np.random.default_rng(8)
    w = rng.normal(size=est.nstates)
    u = np.concatenate([rng.normal(size=10) * 2, [0.4, -0.3]])
    for p in (None, {'F': [4.0, 9.0]}):
        np.testing.assert_array_equal(copy.dynamics(0, w, u, params=p),
                                      est.dynamics(0, w, u, params=p))
        np.testing.assert_array_equal(copy.output(0, w, u), est.output(0, w,
                                                                       u))
    assert nn_model(copy).terms == nn_model(est).terms
    jit = jit_kernels(est)
    assert jit.compiled, jit.reason
    upd, out = est.kernels
    for params in (None, {'F': [4.0, 9.0]}):
        p = est.param_tuple(params)
        for fn, jfn, size in ((upd, jit.update, est.nstates),
                              (out, jit.output, 2)):
            a, b = np.empty(size), np.empty(size)
            fn(0.0, w, u, p, a)
            jfn(0.0, w, u, p, b)
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))
