"""Tests of nfblocks.blocks.regressors: sigmoid (eq. 7), high-order terms (Def. 2)."""

import doctest
import itertools
import math
import pickle

import numpy as np
import pytest

from nfblocks.blocks import regressors
from nfblocks.blocks.regressors import SigmoidTerms, sigmoid, sigmoid_derivative


def central_jacobian(f, x, h=1e-5):
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        dx = np.zeros_like(x)
        dx[j] = h
        cols.append((f(x + dx) - f(x - dx)) / (2 * h))
    return np.stack(cols, axis=-1)


def assert_rel_close(A, B, rel):
    scale = max(np.max(np.abs(B)), 1e-300)
    assert np.max(np.abs(A - B)) <= rel * scale


# ---------------------------------------------------------------- sigmoid
def test_sigmoid_hand_values():
    a, beta, gamma = 0.5, 0.4, 0.3
    # x = 0: logistic 1/2;  x = ln(3)/beta: logistic 3/4;  x = -ln(3)/beta: 1/4
    x = np.array([0.0, math.log(3) / beta, -math.log(3) / beta])
    np.testing.assert_allclose(sigmoid(x, a, beta, gamma),
                               [a / 2 - gamma, 0.75 * a - gamma,
                                0.25 * a - gamma], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sigmoid_derivative(x, a, beta, gamma),
                               [a * beta / 4, a * beta * 3 / 16,
                                a * beta * 3 / 16], rtol=1e-14)


def test_sigmoid_matches_formula_and_saturates_without_overflow():
    a, beta, gamma = 0.6, 0.5, 0.4
    x = np.linspace(-30, 30, 61)
    expected = [a / (1 + math.exp(-beta * xi)) - gamma for xi in x]
    np.testing.assert_allclose(sigmoid(x, a, beta, gamma), expected,
                               rtol=0, atol=1e-15)
    with np.errstate(all='raise'):
        big = sigmoid(np.array([-1e6, 1e6]), a, beta, gamma)
        dbig = sigmoid_derivative(np.array([-1e6, 1e6]), a, beta, gamma)
    np.testing.assert_allclose(big, [-gamma, a - gamma])
    np.testing.assert_allclose(dbig, [0.0, 0.0], atol=1e-300)


def test_sigmoid_derivative_central_differences():
    a, beta, gamma = 0.5, 0.4, 0.3
    x = np.linspace(-8, 8, 33)
    h = 1e-5
    fd = (sigmoid(x + h, a, beta, gamma) - sigmoid(x - h, a, beta, gamma)) \
        / (2 * h)
    assert_rel_close(sigmoid_derivative(x, a, beta, gamma), fd, 1e-7)


# ---------------------------------------------------------- SigmoidTerms
def test_first_order_terms():
    t = SigmoidTerms.first_order(10, 0.5, 0.4, 0.3)
    assert (t.nterms, t.ninputs) == (10, 10)
    assert t.is_first_order
    assert t.index_sets == tuple((j,) for j in range(10))
    x = np.linspace(-3, 4, 10)
    np.testing.assert_allclose(t(x), sigmoid(x, 0.5, 0.4, 0.3), rtol=1e-15)
    J = t.jacobian(x)
    np.testing.assert_allclose(J, np.diag(sigmoid_derivative(x, 0.5, 0.4,
                                                             0.3)))


def test_general_terms_hand_computed():
    # a = 2, gamma = 0.5, beta = ln 3: logistic(1) = 3/4, logistic(2) = 9/10,
    # so Phi(2) = 1.3, Phi(0) = 0.5, Phi(1) = 1, Phi(-1) = 0.
    b = math.log(3)
    t = SigmoidTerms(4, [[0], [1], [0, 1], [3, 0], [2], []],
                     [[1], [1], [2, 3], [1, 1], [0], []],
                     a=2.0, beta=b, gamma=0.5)
    x = np.array([2.0, 0.0, 1.0, -1.0])
    np.testing.assert_allclose(
        t(x), [1.3, 0.5, 1.3 ** 2 * 0.5 ** 3, 0.0, 1.0, 1.0], atol=1e-14)
    d0, d1, d3 = 2 * b * 0.09, 2 * b * 0.25, 2 * b * 3 / 16  # a beta s(1-s)
    J = np.zeros((6, 4))
    J[0, 0] = d0
    J[1, 1] = d1
    J[2, 0] = 2 * 1.3 * d0 * 0.5 ** 3
    J[2, 1] = 1.3 ** 2 * 3 * 0.5 ** 2 * d1
    J[3, 3] = 1.3 * d3          # the factor Phi(x3) is zero: no division
    J[3, 0] = 0.0
    np.testing.assert_allclose(t.jacobian(x), J, atol=1e-14)
    assert not t.is_first_order
    np.testing.assert_array_equal(t.degrees, [1, 1, 5, 2, 0, 0])


def test_products_ordering_and_count():
    t = SigmoidTerms.products(3, 2)
    expected_sets = [(0,), (1,), (2,), (0,), (0, 1), (0, 2), (1,), (1, 2),
                     (2,)]
    expected_exps = [(1,), (1,), (1,), (2,), (1, 1), (1, 1), (2,), (1, 1),
                     (2,)]
    assert t.index_sets == tuple(expected_sets)
    assert t.exponents == tuple(expected_exps)
    for n, order in [(10, 2), (4, 3), (5, 1)]:
        assert SigmoidTerms.products(n, order).nterms == \
            math.comb(n + order, order) - 1
    d = SigmoidTerms.products(4, 3, distinct=True)
    assert d.nterms == 4 + 6 + 4
    assert all(set(e) == {1} for e in d.exponents)
    assert SigmoidTerms.products(6, 1) == SigmoidTerms.first_order(6)


def test_products_values_against_loops():
    rng = np.random.default_rng(0)
    t = SigmoidTerms.products(5, 3, 0.7, 0.9, 0.2)
    x = rng.normal(size=5) * 2
    phi = [0.7 / (1 + math.exp(-0.9 * xi)) - 0.2 for xi in x]
    expected = []
    for deg in (1, 2, 3):
        for combo in itertools.combinations_with_replacement(range(5), deg):
            expected.append(math.prod(phi[j] for j in combo))
    np.testing.assert_allclose(t(x), expected, rtol=1e-13)


@pytest.mark.parametrize('terms', [
    SigmoidTerms.first_order(10, 0.5, 0.4, 0.3),
    SigmoidTerms.products(6, 3, 0.6, 0.5, 0.4),
    SigmoidTerms.products(5, 2, 1.0, -0.7, 0.1, distinct=True),
    SigmoidTerms(4, [[0, 1, 2, 3], [2], [1, 3]], [[1, 2, 3, 1], [4], [0, 2]]),
])
def test_jacobian_central_differences(terms):
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = rng.normal(size=terms.ninputs) * 3
        assert_rel_close(terms.jacobian(x), central_jacobian(terms, x), 1e-7)


def test_batched_evaluation_matches_single():
    t = SigmoidTerms.products(4, 2)
    X = np.random.default_rng(1).normal(size=(3, 2, 4))
    S, J = t(X), t.jacobian(X)
    assert S.shape == (3, 2, t.nterms) and J.shape == (3, 2, t.nterms, 4)
    for idx in np.ndindex(3, 2):
        np.testing.assert_allclose(S[idx], t(X[idx]))
        np.testing.assert_allclose(J[idx], t.jacobian(X[idx]))
    f = SigmoidTerms.first_order(4)
    np.testing.assert_allclose(f.jacobian(X)[1, 0], f.jacobian(X[1, 0]))


def test_bound_is_supremum():
    t = SigmoidTerms.products(2, 2, 0.5, 0.4, 0.3)
    # |s| < max(a - gamma, gamma) = 0.3, approached for x -> -inf
    np.testing.assert_allclose(t.bound, 0.3 ** t.degrees)
    x = np.full(2, -200.0)
    np.testing.assert_allclose(np.abs(t(x)), t.bound, rtol=1e-12)


def test_immutable_hashable_picklable():
    t = SigmoidTerms.products(3, 2)
    with pytest.raises(AttributeError):
        t.nterms = 3
    with pytest.raises(AttributeError):
        t._a = 1.0
    with pytest.raises(ValueError):
        t.exponent_matrix[0, 0] = 5
    u = pickle.loads(pickle.dumps(t))
    assert u == t and hash(u) == hash(t)
    assert t != SigmoidTerms.products(3, 2, a=0.6)
    assert len({t, u}) == 1
    assert 'SigmoidTerms' in repr(t)


@pytest.mark.parametrize('call, argname', [
    (lambda: SigmoidTerms.first_order(0), 'ninputs'),
    (lambda: SigmoidTerms.first_order(3, beta=0.0), 'beta'),
    (lambda: SigmoidTerms.first_order(3, gamma=np.inf), 'gamma'),
    (lambda: SigmoidTerms.products(3, 0), 'order'),
    (lambda: SigmoidTerms(3, [[0], [3]]), 'index_sets'),
    (lambda: SigmoidTerms(3, [[0, 0]]), 'index_sets'),
    (lambda: SigmoidTerms(3, []), 'index_sets'),
    (lambda: SigmoidTerms(3, 5), 'index_sets'),
    (lambda: SigmoidTerms(3, [[0], [1]], [[1]]), 'exponents'),
    (lambda: SigmoidTerms(3, [[0, 1]], [[1]]), 'exponents'),
    (lambda: SigmoidTerms(3, [[0]], [[-1]]), 'exponents'),
    (lambda: SigmoidTerms(3, [[0]], [[1.5]]), 'exponents'),
    (lambda: SigmoidTerms.first_order(3)(np.zeros(4)), 'x'),
    (lambda: SigmoidTerms.first_order(3).jacobian(1.0), 'x'),
])
def test_bad_arguments(call, argname):
    with pytest.raises(ValueError, match=rf'\b{argname}\b'):
        call()


@pytest.mark.parametrize('call, argname', [
    (lambda: SigmoidTerms.first_order(2.5), 'ninputs'),
    (lambda: SigmoidTerms.first_order(3, a='x'), 'a'),
    (lambda: SigmoidTerms.first_order(3, a='0.5'), 'a'),
])
def test_arguments_of_the_wrong_kind(call, argname):
    with pytest.raises(TypeError, match=rf'\b{argname}\b'):
        call()


def test_docstring_examples_run():
    result = doctest.testmod(regressors, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


# ------------------------------------------------- the loop-style kernel
KERNEL_TERMS = [
    SigmoidTerms.first_order(10, 0.5, 0.4, 0.3),
    SigmoidTerms(4, [[2], [0], [3], [0]]),                  # a gather
    SigmoidTerms(3, [[0, 2], [1]], [[1, 0], [1]]),          # exponent 0
    SigmoidTerms.products(6, 3, 0.6, 0.5, 0.4),
    SigmoidTerms.products(5, 2, 1.0, -0.7, 0.1, distinct=True),
    SigmoidTerms(4, [[0, 1, 2, 3], [2], [1, 3], [], [3, 0]],
                 [[1, 2, 3, 1], [4], [0, 2], [], [1, 1]]),
]


def _kernel_values(terms, x, fn=regressors.sigmoid_terms):
    c = regressors.terms_constants(terms)
    s = np.empty(terms.nterms)
    fn(np.asarray(x, float), c['terms_first'], c['terms_gather'],
       c['terms_ptr'], c['terms_idx'], c['terms_exp'], c['terms_ninputs'],
       c['terms_a'], c['terms_beta'], c['terms_gamma'], s)
    return s


@pytest.mark.parametrize('terms', KERNEL_TERMS)
def test_kernel_equals_vectorized_evaluation(terms):
    rng = np.random.default_rng(4)
    kern = terms.kernel()
    for scale in (0.1, 2.0, 30.0):
        x = rng.normal(size=terms.ninputs) * scale
        s = _kernel_values(terms, x)
        np.testing.assert_allclose(s, terms(x), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(s, kern(x.copy()), rtol=1e-13, atol=1e-15)
        # the kernel reads only x[:ninputs] (an estimator passes [x, r])
        np.testing.assert_array_equal(
            _kernel_values(terms, np.concatenate([x, [1e3, -7.0]])), s)
    assert terms.is_first_order == bool(
        regressors.terms_constants(terms)['terms_first'])


@pytest.mark.parametrize('terms', KERNEL_TERMS)
def test_kernel_jitted_equals_python(terms):
    numba = pytest.importorskip('numba')

    @numba.njit
    def call(x, first, gather, ptr, idx, exp, ninputs, a, beta, gamma, s):
        regressors.sigmoid_terms(x, first, gather, ptr, idx, exp, ninputs, a,
                                 beta, gamma, s)

    rng = np.random.default_rng(5)
    for _ in range(3):
        x = rng.normal(size=terms.ninputs) * 3
        a, b = _kernel_values(terms, x), _kernel_values(terms, x, call)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)


def test_kernel_saturates_without_overflow():
    t = SigmoidTerms.first_order(2, 0.6, 0.5, 0.4)
    s = _kernel_values(t, [-1e6, 1e6])
    np.testing.assert_allclose(s, [-0.4, 0.2])
    neg = SigmoidTerms.products(2, 2, 0.6, -0.5, 0.4)
    np.testing.assert_allclose(_kernel_values(neg, [-1e6, 1e6]),
                               neg(np.array([-1e6, 1e6])), atol=1e-15)


@pytest.mark.parametrize('terms', KERNEL_TERMS)
def test_constants_round_trip(terms):
    c = regressors.terms_constants(terms)
    for key, value in c.items():
        assert key.startswith('terms_')
        assert isinstance(value, (int, float, np.ndarray))
        if isinstance(value, np.ndarray):
            assert value.dtype == np.int64
    back = regressors.terms_from_constants(c)
    assert back == terms and back.is_first_order == terms.is_first_order
    assert regressors.terms_from_constants(c) is back        # cached
    with pytest.raises(TypeError):
        regressors.terms_constants('first')
