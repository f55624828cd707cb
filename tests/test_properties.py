"""Property-based tests (hypothesis) of invariants that follow from the math.

1. ``M(q)`` is symmetric positive definite and equals ``sum_k m_k J_k^T
   J_k`` (tip Jacobians computed here, independently of the kernels).
2. ``Mdot - 2 Vm`` is skew-symmetric, with ``Mdot`` from a central finite
   difference of ``M`` along ``dq`` (error bound derived below); and
   ``Vm dq`` (Christoffel route) equals ``bias - G - F`` (the O(n^2)
   centripetal route the plant uses).
3. Forward/inverse dynamics are inverse maps (both ways), ``tau_d`` enters
   as ``tau - tau_d``.
4. The hopping law of eq. (31) (``NFN`` Notes, "Invariance of the hopping
   bound"): with ``kappa >= kappa_min`` the plain-plus-hop vector field
   satisfies ``sign(p_il) dp_il/dt <= 0`` wherever ``|p_il| >= M_fi``, so
   ``d/dt p_il^2 <= 0`` on and beyond the bound; the hop term is
   ``-h_il kappa d_fi ||r|| p_il Xf_i^T / (Xf_i Xf_i^T)`` (normal to the
   hyperplane) and, for any kappa, only slows the outward motion.  Checked
   on the Python kernel (random terms and sigmoids) and on the jitted
   block kernel (through python-control with run-time params).
5. Every bundled block gives finite outputs and state derivatives for
   finite moderate inputs and states, default params.
6. For every bundled block the numba kernels (``jit_kernels``, also their
   raw entry points) and the plain Python kernels agree with
   ``blk.dynamics`` / ``blk.output``.  (A Block's python-control functions
   themselves call its jitted kernels, so the jit-vs-python-control part
   checks the plumbing -- params tuple, argument conversion; the
   Python-kernel part is the one that compares two compilations.)

Blocks: the catalogue's ``_bundled()`` list (every factory with the
catalogue's default arguments) plus a few extra variants whose kernels the
catalogue does not reach (the other NFN modifications, ``'sign'`` robust
term, a 3-link plant/controller with friction).
"""

import math

import numpy as np
import pytest

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import given, settings, strategies as st, assume  # noqa: E402
from hypothesis.extra import numpy as hnp                       # noqa: E402

import nfblocks as nfb                                          # noqa: E402
from nfblocks.blocks._block import jit_kernels                  # noqa: E402
from nfblocks.blocks.catalogue import _bundled                  # noqa: E402
from nfblocks.blocks.nfn import NFN                             # noqa: E402
from nfblocks.blocks.regressors import SigmoidTerms             # noqa: E402

# Every test has @settings(deadline=None, database=None, ...): numba loads
# or compiles kernels on first use (no deadline), and no example database
# is written into the (shared) checkout.
EPS = np.finfo(float).eps
# absolute floor of every tolerance: the spacing of the subnormals is 5e-324,
# so with (say) g ~ 1e-313 relative tolerances of eps * scale underflow to 0
TINY = np.finfo(float).tiny

# ---------------------------------------------------------------------------
# strategies

def finite(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def planar_arms(draw, ns=(2, 3), friction=False):
    """A PlanarArm with masses in [0.1, 10] kg, lengths in [0.1, 2] m."""
    n = draw(st.sampled_from(ns))
    masses = draw(st.lists(finite(0.1, 10.0), min_size=n, max_size=n))
    lengths = draw(st.lists(finite(0.1, 2.0), min_size=n, max_size=n))
    g = draw(finite(0.0, 20.0))
    fr = None
    if friction and draw(st.booleans()):
        fr = nfb.Friction(
            viscous=draw(st.lists(finite(0.0, 5.0), min_size=n, max_size=n)),
            coulomb=draw(st.lists(finite(0.0, 5.0), min_size=n, max_size=n)),
            smoothing=draw(finite(1e-3, 1.0)))
    return nfb.PlanarArm(masses, lengths, g=g, friction=fr)


def vectors(n, lo, hi):
    return hnp.arrays(float, n, elements=finite(lo, hi))


def tip_jacobians(q, lengths):
    """``J_k = d p_k / dq`` (2 x n each) of the planar chain, straight from
    ``p_k = sum_{j<=k} a_j (cos th_j, sin th_j)``, ``th_j = q_0 + .. + q_j``
    (independent of nfblocks.models.kernels)."""
    n = len(q)
    th = np.cumsum(q)
    J = np.zeros((n, 2, n))
    for k in range(n):
        for j in range(k + 1):          # d th_i / d q_j = 1 for i >= j
            for i in range(j, k + 1):
                J[k, 0, j] -= lengths[i] * math.sin(th[i])
                J[k, 1, j] += lengths[i] * math.cos(th[i])
    return J


# ---------------------------------------------------------------------------
# 1. M(q) symmetric positive definite

@settings(deadline=None, database=None, max_examples=100)
@given(arm=planar_arms(), data=st.data())
def test_inertia_symmetric_positive_definite(arm, data):
    n = arm.n
    q = data.draw(vectors(n, -2 * math.pi, 2 * math.pi), label='q')
    M = arm.inertia(q)
    scale = np.max(np.abs(M))
    # the kernel builds M from 2-D suffix sums whose two triangles add the
    # same numbers in different orders: symmetric to a few ulp of |M|
    assert np.max(np.abs(M - M.T)) <= 8 * n * EPS * scale + TINY
    # M = sum_k m_k J_k^T J_k (kinetic energy of the tip masses)
    J = tip_jacobians(q, arm.lengths)
    M_ref = sum(m * J[k].T @ J[k] for k, m in enumerate(arm.masses))
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12 * scale)
    # positive definite: eigvalsh's absolute error is ~ n eps ||M||, so a
    # smallest eigenvalue above 10 n eps ||M|| is positive, not rounding
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    assert ev[0] > 10 * n * EPS * ev[-1], ev
    np.linalg.cholesky(0.5 * (M + M.T))          # raises if not SPD
    # x^T M x = sum_k m_k |J_k x|^2 > 0 for a random x != 0
    x = data.draw(vectors(n, -10, 10), label='x')
    assume(np.any(x != 0))
    x = x / np.max(np.abs(x))           # (a tiny x would underflow x^T M x)
    assert x @ M @ x > 0


# ---------------------------------------------------------------------------
# 2. Mdot - 2 Vm skew-symmetric

@settings(deadline=None, database=None, max_examples=100)
@given(arm=planar_arms(friction=True), data=st.data())
def test_mdot_minus_2c_skew_symmetric(arm, data):
    n = arm.n
    q = data.draw(vectors(n, -2 * math.pi, 2 * math.pi), label='q')
    dq = data.draw(vectors(n, -10, 10), label='dq')
    Vm = arm.coriolis(q, dq)
    # M_il = sum_{j>=i, j'>=l} w_jj' cos(th_j - th_j') with
    # sum_jj' |w_jj'| <= S = (sum m)(sum a)^2, and along q + s dq each
    # angle difference moves at a rate <= om = sum |dq|, so the k-th
    # s-derivative of every M_il is bounded by S om^k.
    S = sum(arm.masses) * sum(arm.lengths) ** 2
    om = float(np.sum(np.abs(dq)))
    if om == 0.0:
        assert np.all(Vm == 0.0)
        return
    # central difference along dq with step h = eps^(1/3) / om in s (taken
    # as h = eps^(1/3) along the unit-rate direction v = dq / om):
    # truncation <= h^2 S om^3 / 6 = eps^(2/3) S om / 6, rounding <~ eps S /
    # h = eps^(2/3) S om, so the error is below ~2 eps^(2/3) S om ~ 7e-11 S
    # om; tolerance 1e-9 S om (a wrong Vm is off by O(S om); measured
    # errors are ~1e-11 S om).
    h = EPS ** (1 / 3)
    v = dq / om                         # unit-rate direction (no overflow)
    Mdot = (arm.inertia(q + h * v) - arm.inertia(q - h * v)) / (2 * h) * om
    tol = 1e-9 * S * om + TINY
    # the model's exact dM/dq agrees with the finite difference
    Mdot_exact = np.einsum('kij,k->ij', arm.inertia_derivative(q), dq)
    np.testing.assert_allclose(Mdot_exact, Mdot, rtol=0, atol=tol)
    N = Mdot - 2 * Vm
    np.testing.assert_allclose(N + N.T, 0.0, rtol=0, atol=2 * tol)
    # equivalently x^T (Mdot - 2 Vm) x = 0
    x = data.draw(vectors(n, -1, 1), label='x')
    assert abs(x @ N @ x) <= 2 * tol * n * n
    # Vm dq (Christoffel symbols) = bias - G - F (the centripetal route the
    # plant's dynamics use); both are O(S om^2), and G, F are subtracted
    # from bias, so their size enters the rounding
    lhs = Vm @ dq
    rhs = arm.bias(q, dq) - arm.gravity(q) - arm.friction(dq)
    big = S * om * om + np.max(np.abs(arm.gravity(q))) + \
        np.max(np.abs(arm.friction(dq)))
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12 * n * big + TINY)


# ---------------------------------------------------------------------------
# 3. forward / inverse dynamics round trip

@settings(deadline=None, database=None, max_examples=100)
@given(arm=planar_arms(friction=True), data=st.data())
def test_forward_inverse_dynamics_round_trip(arm, data):
    n = arm.n
    q = data.draw(vectors(n, -2 * math.pi, 2 * math.pi), label='q')
    dq = data.draw(vectors(n, -10, 10), label='dq')
    tau = data.draw(vectors(n, -100, 100), label='tau')
    ddq_in = data.draw(vectors(n, -100, 100), label='ddq')
    M = arm.inertia(q)
    Nb = arm.bias(q, dq)
    normM = np.linalg.norm(M, 2)
    cond = np.linalg.cond(M)
    inf = lambda v: float(np.max(np.abs(v)))       # noqa: E731

    # tau -> ddq -> tau: a Cholesky solve is backward stable (residual
    # <~ n eps ||M|| |ddq|), so the torque comes back to eps times the size
    # of the terms of tau = M ddq + N
    ddq = arm.forward_dynamics(q, dq, tau)
    tau2 = arm.inverse_dynamics(q, dq, ddq)
    scale = inf(tau) + normM * inf(ddq) + inf(Nb)
    np.testing.assert_allclose(tau2, tau, rtol=0,
                               atol=100 * n * EPS * scale + TINY)

    # ddq -> tau -> ddq: the rounding of tau (eps (||M|| |ddq| + |N|)) is
    # amplified by ||M^-1||, i.e. relative error ~ cond(M) eps
    tau3 = arm.inverse_dynamics(q, dq, ddq_in)
    ddq3 = arm.forward_dynamics(q, dq, tau3)
    scale = cond * (inf(ddq_in) + (inf(tau3) + inf(Nb)) / normM)
    np.testing.assert_allclose(ddq3, ddq_in, rtol=0,
                               atol=100 * n * EPS * scale + TINY)

    # the disturbance enters on the dynamics side: forward(tau, tau_d) =
    # forward(tau - tau_d), and inverse dynamics then returns tau - tau_d
    tau_d = data.draw(vectors(n, -100, 100), label='tau_d')
    a = arm.forward_dynamics(q, dq, tau, tau_d)
    b = arm.forward_dynamics(q, dq, tau - tau_d)
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * inf(b) + TINY)
    scale = inf(tau) + inf(tau_d) + normM * inf(a) + inf(Nb)
    np.testing.assert_allclose(arm.inverse_dynamics(q, dq, a), tau - tau_d,
                               rtol=0, atol=100 * n * EPS * scale + TINY)


# ---------------------------------------------------------------------------
# 4. weight hopping (eq. 31): the bound |Xf_i . W_il| <= M_fi

@st.composite
def centres(draw, n, m):
    """(n, m) rows strictly increasing (so never all zero)."""
    rows = []
    for _ in range(n):
        start = draw(finite(-200.0, 200.0))
        steps = draw(st.lists(finite(0.5, 100.0), min_size=m - 1,
                              max_size=m - 1))
        rows.append(start + np.concatenate([[0.0], np.cumsum(steps)]))
    return np.array(rows)


@st.composite
def sigmoid_params(draw):
    a = draw(finite(-2.0, 2.0).filter(lambda v: abs(v) > 1e-3))
    beta = draw(finite(0.05, 3.0)) * draw(st.sampled_from([-1.0, 1.0]))
    gamma = draw(finite(-1.0, 1.0))
    return a, beta, gamma


@st.composite
def random_terms(draw, nx):
    """First-order terms, or up to 6 random product terms (index subsets of
    size 0..3, exponents 0..3)."""
    a, beta, gamma = draw(sigmoid_params())
    if draw(st.booleans()):
        return SigmoidTerms.first_order(nx, a, beta, gamma)
    L = draw(st.integers(1, 6))
    sets, exps = [], []
    for _ in range(L):
        idx = draw(st.lists(st.integers(0, nx - 1), max_size=3, unique=True))
        sets.append(idx)
        exps.append(draw(st.lists(st.integers(0, 3), min_size=len(idx),
                                  max_size=len(idx))))
    return SigmoidTerms(nx, sets, exps, a=a, beta=beta, gamma=gamma)


def sup_terms(terms):
    """``sup_x |s_l(x)|`` from the definitions: ``s(x) = a/(1+e^(-beta
    x)) - gamma`` ranges over (-gamma, a - gamma) (or the reverse for a <
    0), and a term is a product of powers of s at distinct inputs."""
    a, _, gamma = terms.sigmoid
    phimax = max(abs(a - gamma), abs(gamma))
    deg = np.array([sum(e) for e in terms.exponents], dtype=float)
    return phimax ** deg


def kernel_projections(W, Xf):
    """``p_il = Xf_i . W_il`` summed in the kernel's order (k = 0, 1, ...)
    so the test sees the same side of ``|p| = M`` as the kernel's switch."""
    p = np.zeros(W.shape[:2])
    for k in range(W.shape[2]):
        p = p + W[:, :, k] * Xf[:, k][:, None]
    return p


@st.composite
def hop_case(draw, n=None, m=None, random_sigmoid=True):
    """Random NFN data with some blocks placed on, and beyond, the bound."""
    n = draw(st.integers(1, 2)) if n is None else n
    m = draw(st.integers(2, 5)) if m is None else m
    nx = 5 * n
    terms = draw(random_terms(nx)) if random_sigmoid else \
        SigmoidTerms.first_order(nx)
    L = terms.nterms
    Xf = draw(centres(n, m))
    Df = draw(vectors(n, 0.01, 10.0))
    bound = draw(vectors(n, 0.1, 1000.0))
    W = draw(hnp.arrays(float, (n, L, m), elements=finite(-50.0, 50.0)))
    mode = draw(hnp.arrays(np.int8, (n, L), elements=st.integers(0, 2)))
    sign = draw(hnp.arrays(float, (n, L), elements=st.sampled_from([-1., 1.])))
    delta = draw(hnp.arrays(float, (n, L), elements=finite(1e-9, 1.0)))
    XX = np.sum(Xf * Xf, axis=1)
    p = np.einsum('ilk,ik->il', W, Xf)
    # mode 0: as drawn; 1: on the bound, p = +-M; 2: beyond, p = +-M(1+d)
    target = np.where(mode == 1, sign * bound[:, None],
                      np.where(mode == 2,
                               sign * bound[:, None] * (1 + delta), p))
    W = W + ((target - p) / XX[:, None])[:, :, None] * Xf[:, None, :]
    x = draw(vectors(nx, -10.0, 10.0))
    # tiny |r_i| included: test_hopping_tiny_r_underflow pins the case
    r = draw(hnp.arrays(float, n, elements=finite(-10.0, 10.0)))
    return dict(n=n, m=m, L=L, terms=terms, Xf=Xf, Df=Df, bound=bound, W=W,
                x=x, r=r, XX=XX)


def kappa_min_of(c):
    """Per joint ``Xf_i Xf_i^T max_l sup|s_l| / M_fi`` (NFN Notes)."""
    return c['XX'] * float(np.max(sup_terms(c['terms']))) / c['bound']


def check_inward(c, kappa, dW):
    """``sign(p_il) dp_il/dt <= 0`` wherever ``|p_il| >= M_fi``."""
    Xf, W = c['Xf'], c['W']
    p = kernel_projections(W, Xf)
    dp = np.einsum('ilk,ik->il', dW, Xf)
    rn = math.hypot(*c['r'])  # scaled: no underflow
    # |dp| terms: the plain law d_i r_i s_l XX_i (<= d rn XX sup s) and the
    # hop kappa d rn |p|; both rounded to a few ulp
    mag = c['Df'][:, None] * rn * (c['XX'][:, None]
                                   * float(np.max(sup_terms(c['terms'])))
                                   + kappa * np.abs(p))
    at = np.abs(p) >= c['bound'][:, None]
    out = np.sign(p) * dp
    bad = at & (out > 1e-12 * mag)
    assert not bad.any(), (
        f"outward rate on the bound at {np.argwhere(bad).tolist()}: "
        f"p={p[bad]}, dp={dp[bad]}, bound={c['bound']}, kappa={kappa}")
    return int(at.sum())


@settings(deadline=None, database=None, max_examples=80)
@given(c=hop_case(), factor=st.one_of(st.just(1.0), finite(1.0, 10.0)))
def test_hopping_bound_forward_invariant(c, factor):
    # the NFN's documented kappa_min is the bound derived from the math
    kmin = kappa_min_of(c)
    kappa = float(np.max(kmin)) * factor
    model = NFN(c['Xf'], c['Df'], c['terms'], modification='hopping',
                bound=c['bound'], kappa=kappa)
    np.testing.assert_allclose(model.kappa_min, kmin, rtol=1e-12)
    dW = model.update(c['W'], c['x'], c['r'])
    assert np.all(np.isfinite(dW))
    check_inward(c, kappa, dW)


@settings(deadline=None, database=None, max_examples=80)
@given(c=hop_case(), kappa=finite(1e-3, 1e3))
def test_hop_is_normal_and_only_slows_crossing(c, kappa):
    """For any kappa: ``dW_hop - dW_ideal = -h_il kappa d_fi ||r|| p_il
    Xf_i^T / XX_i`` with ``h_il`` the switch of Remark 2 (so it is normal to
    the hyperplane ``Xf_i . W = M_fi``), and it never speeds up the motion
    out of the bound."""
    Xf, Df, XX = c['Xf'], c['Df'], c['XX']
    hop = NFN(Xf, Df, c['terms'], modification='hopping', bound=c['bound'],
              kappa=kappa)
    ideal = NFN(Xf, Df, c['terms'], modification=None)
    dWh = hop.update(c['W'], c['x'], c['r'])
    dWi = ideal.update(c['W'], c['x'], c['r'])
    p = kernel_projections(c['W'], Xf)
    dpi = np.einsum('ilk,ik->il', dWi, Xf)
    # Remark 2 switch, recomputed: on/beyond the bound, ideal update outward
    active = (np.abs(p) >= c['bound'][:, None]) & (np.sign(p) * dpi > 0)
    np.testing.assert_array_equal(hop.hopping_active(c['W'], c['x'],
                                                     c['r']), active)
    rn = math.hypot(*c['r'])  # scaled: no underflow
    coef = np.where(active, kappa * Df[:, None] * rn * p / XX[:, None], 0.0)
    expected = dWi - coef[:, :, None] * Xf[:, None, :]
    scale = np.abs(dWi) + np.abs(coef[:, :, None] * Xf[:, None, :])
    assert np.all(np.abs(dWh - expected) <= 1e-12 * scale + TINY)
    # every update of W_il is parallel to Xf_i
    perp = dWh - (np.einsum('ilk,ik->il', dWh, Xf) / XX[:, None])[
        :, :, None] * Xf[:, None, :]
    assert np.all(np.abs(perp) <= 1e-12 * np.abs(dWh).max() + TINY)
    # the hop only slows the crossing: sign(p) dp_hop <= sign(p) dp_ideal
    dph = np.einsum('ilk,ik->il', dWh, Xf)
    at = np.abs(p) >= c['bound'][:, None]
    tol = 1e-12 * (np.abs(dpi) + np.abs(coef) * XX[:, None])
    assert np.all((np.sign(p) * (dph - dpi))[at] <= tol[at])


@pytest.mark.parametrize('route', ['model', 'block'])
def test_hopping_tiny_r_underflow(route):
    """Found by test_hopping_bound_forward_invariant: on the bound, with
    kappa = 100 >= kappa_min = 1.5, a filtered error r = 1e-170 gave an
    outward dp/dt (~1e-170 > 0) while ||r|| was sqrt(sum r_i^2), which
    squares 1e-170 to zero; the kernel's scaled norm keeps the hop."""
    Xf, bound, kappa = np.array([[1.0, 2.0]]), 1.0, 100.0
    x, r = np.full(5, 10.0), np.array([1e-170])
    model = NFN(Xf, 1.0, modification='hopping', bound=bound, kappa=kappa)
    assert model.kappa_min[0] <= kappa
    W = np.zeros(model.shape)
    W[0, :, :] = [0.2, 0.4]                     # p_il = 1.0 = the bound
    if route == 'model':
        dW = model.update(W, x, r)
    else:
        blk = nfb.nfn_estimator(Xf, 1.0, bound=bound, kappa=kappa)
        dW = blk.dynamics(0.0, W.ravel(), np.concatenate([x, r])).reshape(
            model.shape)
    dp = np.einsum('ilk,ik->il', dW, Xf)
    assert np.all(dp <= 0.0), dp


_HOP_BLOCKS = {}


def _hop_block(n, m):
    blk = _HOP_BLOCKS.get((n, m))
    if blk is None:
        Xf = np.arange(1.0, m + 1) * np.ones((n, 1))
        blk = nfb.nfn_estimator(Xf, 1.0, bound=1.0, kappa=1.0,
                                name=f'hop{n}{m}')
        _HOP_BLOCKS[n, m] = blk
    return blk


@settings(deadline=None, database=None, max_examples=80)
@given(c=hop_case(random_sigmoid=False),
       factor=st.one_of(st.just(1.0), finite(1.0, 10.0)))
def test_hopping_bound_forward_invariant_block(c, factor):
    """The same invariance through the jitted block kernel, with Xf, Df,
    bound and kappa given as run-time params to python-control."""
    blk = _hop_block(c['n'], c['m'])
    kappa = float(np.max(kappa_min_of(c))) * factor
    params = {'Xf': c['Xf'], 'Df': c['Df'], 'bound': c['bound'],
              'kappa': kappa}
    u = np.concatenate([c['x'], c['r']])
    dW = blk.dynamics(0.0, c['W'].ravel(), u, params).reshape(c['W'].shape)
    assert np.all(np.isfinite(dW))
    check_inward(c, kappa, dW)


# ---------------------------------------------------------------------------
# the bundled blocks

def _extra_blocks():
    xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    arm3 = nfb.PlanarArm([1.0, 0.8, 0.5], [1.0, 0.7, 0.4],
                         friction=nfb.Friction(viscous=0.5, coulomb=1.0))
    return [
        ('nfn_estimator(Xf, Df, modification=None)',
         nfb.nfn_estimator(xf, [1.8, 1.5], modification=None)),
        ("nfn_estimator(Xf, Df, modification='sigma')",
         nfb.nfn_estimator(xf, [1.8, 1.5], modification='sigma')),
        ("nfn_estimator(Xf, Df, modification='switching-sigma', "
         "threshold=50.0)",
         nfb.nfn_estimator(xf, [1.8, 1.5], modification='switching-sigma',
                           threshold=50.0)),
        ("nfn_estimator(Xf, Df, modification='e')",
         nfb.nfn_estimator(xf, [1.8, 1.5], modification='e')),
        ("nfn_estimator(Xf, Df, modification='deadzone', r0=0.1)",
         nfb.nfn_estimator(xf, [1.8, 1.5], modification='deadzone', r0=0.1)),
        ("robust_term('sign', 50.0)", nfb.robust_term('sign', 50.0)),
        ('arm_plant(3-link with friction)', nfb.arm_plant(arm3)),
        ('ctpd_controller(3-link with friction)', nfb.ctpd_controller(arm3)),
        ('torque_sum(20.0, robust=False)', nfb.torque_sum(20.0, robust=False)),
        ('disturbance(Sinusoid(2.0, 3.0))',
         nfb.disturbance(nfb.Sinusoid(2.0, 3.0))),
    ]


BLOCKS = dict(_bundled())
assert len(BLOCKS) == len(_bundled())           # titles are unique
BLOCKS.update(_extra_blocks())
TITLES = list(BLOCKS)


@st.composite
def block_point(draw, blk):
    t = draw(finite(-10.0, 10.0))
    x = draw(vectors(blk.nstates, -10.0, 10.0))
    u = draw(vectors(blk.ninputs, -10.0, 10.0))
    return t, x, u


def test_catalogue_blocks_are_all_here():
    import nfblocks.blocks.catalogue as cat
    names = {title.split('(')[0] for title, _ in _bundled()}
    assert names == set(cat.BUNDLED)


@pytest.mark.parametrize('title', TITLES)
@settings(deadline=None, database=None, max_examples=25)
@given(data=st.data())
def test_block_outputs_finite(title, data):
    blk = BLOCKS[title]
    t, x, u = data.draw(block_point(blk))
    y = blk.output(t, x, u)
    assert y.shape == (blk.noutputs,)
    assert np.all(np.isfinite(y)), y
    dx = blk.dynamics(t, x, u)
    assert np.shape(dx) == (blk.nstates,)
    assert np.all(np.isfinite(dx)), dx


_JIT = {}


def _jit(title):
    j = _JIT.get(title)
    if j is None:
        j = _JIT[title] = jit_kernels(BLOCKS[title])
    return j


def _close(a, b):
    """~1e-12 relative, against the size of the whole vector (an entry
    that cancels to ~0 still carries rounding of its terms)."""
    scale = max(1.0, float(np.max(np.abs(b)))) if np.size(b) else 1.0
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize('title', TITLES)
@settings(deadline=None, database=None, max_examples=25)
@given(data=st.data())
def test_kernels_equal_python_control(title, data):
    blk = BLOCKS[title]
    jit = _jit(title)
    # without compilation the comparison would be Python against Python
    assert jit.compiled, jit.reason
    t, x, u = data.draw(block_point(blk))
    p = blk.p
    py_update, py_output = blk.kernels
    y_ref = blk.output(t, x, u)
    dx_ref = blk.dynamics(t, x, u)
    for name, jfn, entry, pyfn, ref in (
            ('update', jit.update, jit.update_entry, py_update, dx_ref),
            ('output', jit.output, jit.output_entry, py_output, y_ref)):
        if jfn is None:
            assert pyfn is None
            if name == 'output':        # output=None: the outputs are x
                np.testing.assert_array_equal(ref, x)
            continue
        for fn in (jfn, entry, pyfn):
            out = np.full(ref.size, np.nan)
            fn(float(t), x.copy(), u.copy(), p, out)
            _close(out, ref)
    if py_update is None:
        assert blk.nstates == 0 and np.size(dx_ref) == 0
