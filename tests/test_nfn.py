"""Tests of nfblocks.blocks.nfn: NFN estimate (19), update laws (24), (31), others."""

import doctest
import math

import numpy as np
import pytest
import control as ct
from scipy.optimize import brentq

from nfblocks.blocks import nfn as nfn_module
from nfblocks.blocks.nfn import NFN, nfn_estimator, nfn_model
from nfblocks.blocks.regressors import SigmoidTerms

XF = np.array([[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]], float)
DF = np.array([1.8, 1.5])
A, BETA, GAMMA = 0.5, 0.4, 0.3
N, L, M = 2, 10, 5


def s_loops(x, a=A, beta=BETA, gamma=GAMMA):
    """First-order sigmoid terms, computed independently with math.exp."""
    return [a / (1.0 + math.exp(-beta * xi)) - gamma for xi in x]


def plain_loops(x, r, Xf=XF, Df=DF):
    """Eq. (24) element by element: dW[i,l,k] = Xf[i,k] d_i r_i s_l."""
    s = s_loops(x)
    out = np.zeros((len(Xf), len(s), Xf.shape[1]))
    for i in range(len(Xf)):
        for l in range(len(s)):
            for k in range(Xf.shape[1]):
                out[i, l, k] = Xf[i, k] * Df[i] * r[i] * s[l]
    return out


def proj_loops(W, Xf=XF):
    p = np.zeros(W.shape[:2])
    for i in range(W.shape[0]):
        for l in range(W.shape[1]):
            p[i, l] = sum(Xf[i, k] * W[i, l, k] for k in range(W.shape[2]))
    return p


def fd_jacobian(f, z, h=1e-6):
    z = np.asarray(z, dtype=float)
    cols = []
    for j in range(z.size):
        dz = np.zeros_like(z)
        dz[j] = h * max(1.0, abs(z[j]))
        cols.append((f(z + dz) - f(z - dz)) / (2 * dz[j]))
    return np.stack(cols, axis=-1)


def sample_point(seed=0, scale=0.01):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(N, L, M)) * scale, rng.normal(size=5 * N) * 3,
            rng.normal(size=N))


def drive(T, x_fun, r_fun):
    """Open-loop input array U (rows x[0..9], r[0..1]) on the grid T."""
    return np.vstack([x_fun(T), r_fun(T)])


# ------------------------------------------------------------ eqs. 19, 24
def test_output_eq19_against_loops():
    model = NFN(XF, DF, modification=None)
    W, x, _ = sample_point(1, scale=0.1)
    s = s_loops(x)
    p = proj_loops(W)
    expected = [sum(p[i, l] * s[l] for l in range(L)) for i in range(N)]
    np.testing.assert_allclose(model.output(W, x), expected, rtol=1e-12)
    est = nfn_estimator(XF, DF, modification=None)
    u = np.concatenate([x, [0.3, -0.2]])
    np.testing.assert_allclose(est.output(0, W.ravel(), u), expected,
                               rtol=1e-12)


def test_update_eq24_element_by_element():
    W, x, r = sample_point(2)
    expected = plain_loops(x, r)
    model = NFN(XF, DF, modification=None)
    np.testing.assert_allclose(model.update(W, x, r), expected, rtol=1e-13,
                               atol=1e-15)
    est = nfn_estimator(XF, DF, modification=None)
    dW = est.dynamics(0.0, W.ravel(), np.concatenate([x, r]))
    # the state vector is the C-order flattening of W[i, l, k]
    for i in range(N):
        for l in range(L):
            for k in range(M):
                idx = est.state_index[f'W[{i},{l},{k}]']
                assert dW[idx] == pytest.approx(expected[i, l, k],
                                                rel=1e-13, abs=1e-15)


def test_ports_states_and_initial_weights():
    W0 = np.arange(N * L * M, dtype=float).reshape(N, L, M)
    est = nfn_estimator(XF, 1.0, modification=None, W0=W0, name='est')
    assert est.name == 'est'
    assert est.input_labels == [f'x[{k}]' for k in range(10)] + \
        ['r[0]', 'r[1]']
    assert est.output_labels == ['fhat[0]', 'fhat[1]']
    assert est.state_labels[:2] == ['W[0,0,0]', 'W[0,0,1]']
    assert est.state_labels[M] == 'W[0,1,0]'
    assert est.state_labels[L * M] == 'W[1,0,0]'
    np.testing.assert_array_equal(est.x0, W0.ravel())
    np.testing.assert_array_equal(
        nfn_estimator(XF, 1.0, modification=None, W0=W0.ravel()).x0,
        W0.ravel())
    assert np.all(nfn_estimator(XF, DF, modification=None).x0 == 0)
    assert isinstance(nfn_model(est), NFN) and nfn_model(est).shape == (N, L, M)
    np.testing.assert_array_equal(nfn_model(est).Df, [1.0, 1.0])
    ren = nfn_estimator(XF, DF, modification=None,
                        inputs=[f'u{k}' for k in range(12)],
                        outputs=['y0', 'y1'])
    assert ren.input_labels[0] == 'u0' and ren.output_labels == ['y0', 'y1']


def test_model_pickles():
    import pickle
    model = NFN(XF, DF, modification='hopping', bound=[40.0, 60.0],
                kappa=3.0)
    copy = pickle.loads(pickle.dumps(model))
    W, x, r = sample_point(3, scale=0.5)
    np.testing.assert_array_equal(copy.update(W, x, r),
                                  model.update(W, x, r))
    assert copy.terms == model.terms and copy.kappa == 3.0


def test_model_is_immutable():
    model = NFN(XF, DF, modification=None)
    with pytest.raises(AttributeError):
        model.kappa = 3.0
    with pytest.raises(ValueError):
        model.centres[0, 0] = 1.0
    with pytest.raises(ValueError):
        model.Df[0] = 1.0


def test_higher_order_terms_and_sigmoid_keyword():
    terms = SigmoidTerms.products(10, 2, 0.5, 0.4, 0.3)
    model = NFN(XF, DF, terms, modification=None)
    assert model.L == 65 and model.nstates == 2 * 65 * 5
    W = np.random.default_rng(4).normal(size=model.shape)
    x = np.linspace(-1, 1, 10)
    s = terms(x)
    np.testing.assert_allclose(model.output(W, x),
                               np.einsum('ilk,ik,l->i', W, XF, s))
    m2 = NFN(XF, DF, sigmoid=(0.6, 0.5, 0.4), modification=None)
    assert m2.terms == SigmoidTerms.first_order(10, 0.6, 0.5, 0.4)


# --------------------------------------------------------------- Theorem 1
def test_theorem1_ideal_case_lyapunov_nonincreasing_and_r_to_zero():
    """Synthetic error dynamics (eq. 15 with mu = tau_d = v = 0).

    M dr/dt = -Vm r + f(x(t)) - tau, tau = fhat + Kv r (eq. 21),
    f(x) = Xf W* sf(x) exactly in the NFN's span, x(t) an exogenous
    sum of sinusoids (10 distinct frequencies).  M constant SPD and Vm
    constant skew-symmetric, so Mdot - 2 Vm is skew (Definition 3).  An extra
    state E integrates r^T Kv r, so V(t) + E(t) must stay equal to V(0).
    """
    est = nfn_estimator(XF, DF, modification=None)
    model = nfn_model(est)
    Wstar = 0.1 * np.random.default_rng(1).normal(size=model.shape)
    Mass = np.array([[2.5, 0.5], [0.5, 1.0]])
    Vm = 0.7 * np.array([[0.0, -1.0], [1.0, 0.0]])
    Kv = np.diag([20.0, 20.0])
    Minv = np.linalg.inv(Mass)
    amp, om, ph = (np.linspace(2, 5, 10), np.linspace(0.7, 3.1, 10),
                   np.linspace(0, 2, 10))
    xnames = [f'x[{k}]' for k in range(10)]
    exo = ct.NonlinearIOSystem(
        None, lambda t, z, u, p: amp * np.sin(om * t + ph), inputs=0,
        outputs=xnames, name='exo')

    def plant_rhs(t, z, u, p):
        r, fhat, x = z[:2], u[:2], u[2:]
        f = np.einsum('ilk,ik,l->i', Wstar, XF, s_vec(x))
        tau = fhat + Kv @ r
        return np.concatenate([Minv @ (-Vm @ r + f - tau), [r @ Kv @ r]])

    a, b, g = A, BETA, GAMMA

    def s_vec(x):
        return a / (1 + np.exp(-b * x)) - g

    plant = ct.NonlinearIOSystem(
        plant_rhs, lambda t, z, u, p: z[:2],
        inputs=['fhat[0]', 'fhat[1]'] + xnames, outputs=['r[0]', 'r[1]'],
        states=['r[0]', 'r[1]', 'E'], name='errdyn')
    loop = ct.interconnect([exo, est, plant], inputs=0,
                           outputs=['r[0]', 'r[1]'])
    T = np.linspace(0, 5, 501)
    r0 = np.array([1.0, -0.5])
    X0 = np.concatenate([est.x0, r0, [0.0]])
    resp = ct.input_output_response(
        loop, T, 0, X0, solve_ivp_method='DOP853',
        solve_ivp_kwargs=dict(rtol=1e-9, atol=1e-11))
    Xs = resp.states
    W = Xs[:model.nstates].T.reshape(-1, N, L, M)
    r, E = Xs[model.nstates:model.nstates + 2], Xs[-1]
    # eq. (25) with Df = diag{d_f1 I, d_f2 I}: per-joint weighting
    Wt = W - Wstar
    V = 0.5 * np.einsum('it,ij,jt->t', r, Mass, r) + 0.5 * (
        np.sum(Wt[:, 0] ** 2, axis=(1, 2)) / DF[0]
        + np.sum(Wt[:, 1] ** 2, axis=(1, 2)) / DF[1])
    np.testing.assert_allclose(
        V, [0.5 * r[:, j] @ Mass @ r[:, j] + model.weight_lyapunov(W[j], Wstar)
            for j in range(len(T))], rtol=1e-12)
    tol = 1e-7 * V[0]                     # integration error allowance
    assert np.max(np.diff(V)) <= tol      # V non-increasing (Theorem 1)
    assert np.max(np.abs(V + E - V[0])) <= tol   # dV/dt = -r^T Kv r
    assert V[-1] < 0.5 * V[0]
    rn = np.linalg.norm(r, axis=0)
    assert rn[-1] < 1e-2 * rn[0]          # r -> 0
    assert np.max(rn[T >= 4]) < 0.1 * np.max(rn[T <= 1])


# ----------------------------------------------------------------- hopping
def test_hopping_formula_element_by_element():
    model = NFN(XF, DF, modification='hopping', bound=[40.0, 60.0],
                kappa=7.0)
    rng = np.random.default_rng(5)
    x = rng.normal(size=10) * 3
    r = np.array([0.4, -0.7])
    # choose W_il = c_il Xf_i / |Xf_i|^2 so that p_il = c_il spans inside,
    # on and beyond the bound, with both signs
    c = rng.choice([-90.0, -60.0, -40.0, -10.0, 0.0, 35.0, 40.0, 75.0],
                   size=(N, L))
    W = c[:, :, None] * XF[:, None, :] / (XF ** 2).sum(1)[:, None, None] \
        + rng.normal(size=(N, L, M)) * 1e-3 * np.array([[1, 1, 1, 1, 1]])
    p = proj_loops(W)
    plain = plain_loops(x, r)
    rnorm = math.sqrt(r[0] ** 2 + r[1] ** 2)
    expected = plain.copy()
    nactive = 0
    for i in range(N):
        XX = sum(v * v for v in XF[i])
        for l in range(L):
            dp = sum(XF[i, k] * plain[i, l, k] for k in range(M))
            if abs(p[i, l]) >= model.bound[i] and np.sign(p[i, l]) * dp > 0:
                nactive += 1
                for k in range(M):
                    expected[i, l, k] -= (model.kappa * DF[i] * rnorm
                                          * p[i, l] * XF[i, k] / XX)
    assert 0 < nactive < N * L
    np.testing.assert_allclose(model.update(W, x, r), expected, rtol=1e-12,
                               atol=1e-14)
    active = model.hopping_active(W, x, r)
    assert active.sum() == nactive


def _hop_run(est, T, U):
    resp = ct.input_output_response(
        est, T, U, est.x0, solve_ivp_method='RK45',
        solve_ivp_kwargs=dict(rtol=1e-4, atol=1e-7))
    W = resp.states.T.reshape(-1, N, L, M)
    return np.einsum('tilk,ik->til', W, XF)


def test_hopping_keeps_projections_within_bound():
    """Same drive, with and without hopping.

    Open-loop drive: x(t) sinusoids with an offset, r(t) with a non-zero
    mean, so the ideal law drifts.  The paper's switch is discontinuous, the
    solution slides along |Xf_i . W_il| = M_fi; a moderate solver tolerance
    (rtol 1e-4) keeps the run short.  Tolerance on the bound: 0.5 %.
    """
    bound = np.array([40.0, 60.0])
    T = np.linspace(0, 0.4, 801)
    k = np.arange(10)[:, None]
    U = drive(T, lambda t: 3 * np.sin((0.5 + 0.3 * k) * t + k) + 1.0,
              lambda t: np.vstack([0.05 + 0.02 * np.sin(3 * t),
                                   -0.04 + 0.02 * np.cos(2 * t)]))
    p_ideal = _hop_run(nfn_estimator(XF, DF, modification=None), T, U)
    ratio_ideal = np.abs(p_ideal) / bound[None, :, None]
    assert ratio_ideal.max() > 1.5          # without hopping: crossed

    kmin = NFN(XF, DF, bound=bound).kappa_min
    np.testing.assert_allclose(kmin, (XF ** 2).sum(1) * 0.3 / bound)
    est = nfn_estimator(XF, DF, modification='hopping', bound=bound,
                        kappa=1.5 * kmin.max())
    p_hop = _hop_run(est, T, U)
    ratio = np.abs(p_hop) / bound[None, :, None]
    assert ratio.max() <= 1.005             # with hopping: held
    assert ratio.max() >= 0.99              # and the bound was reached
    # inside the bound the hopping law is the ideal one
    inside = np.all(ratio_ideal < 1.0, axis=(1, 2))
    np.testing.assert_allclose(p_hop[inside], p_ideal[inside], rtol=1e-3,
                               atol=1e-3)


def test_hopping_inward_update_is_not_modified():
    model = NFN(XF, DF, modification='hopping', bound=10.0, kappa=5.0)
    x = np.full(10, 2.0)                         # s_l > 0 for all l
    r = np.array([-0.3, -0.2])                   # plain update: p decreases
    W = 50.0 * XF[:, None, :] / (XF ** 2).sum(1)[:, None, None] * \
        np.ones((N, L, 1))                       # p = 50 > bound
    assert not model.hopping_active(W, x, r).any()
    np.testing.assert_allclose(model.update(W, x, r), plain_loops(x, r))
    assert model.hopping_active(W, x, -r).all()  # outward: hop
    assert not model.hopping_active(W, x, np.zeros(2)).any()


# ---------------------------------------------------- other modifications
CONST_X = np.linspace(-2, 3, 10)
CONST_R = np.array([0.3, -0.2])


def _const_run(est, Tend=2.0, npts=21, r=CONST_R):
    T = np.linspace(0, Tend, npts)
    if Tend > 2.0:               # resolve the first half second as well
        T = np.unique(np.concatenate([np.linspace(0, 0.5, 51), T]))
    U = np.tile(np.concatenate([CONST_X, r])[:, None], (1, len(T)))
    resp = ct.input_output_response(
        est, T, U, est.x0, solve_ivp_kwargs=dict(rtol=1e-9, atol=1e-12))
    return T, resp.states.T.reshape(-1, N, L, M)


def test_sigma_modification_bounded_where_ideal_drifts():
    sigma = 0.5
    P = plain_loops(CONST_X, CONST_R)
    T, W_ideal = _const_run(nfn_estimator(XF, DF, modification=None))
    # ideal law: constant drive -> linear drift W = P t (unbounded)
    np.testing.assert_allclose(W_ideal, T[:, None, None, None] * P,
                               rtol=1e-8, atol=1e-12)
    T, W_sig = _const_run(nfn_estimator(XF, DF, modification='sigma',
                                        sigma=sigma))
    # dW = P - sigma d W  ->  W = P/(sigma d) (1 - exp(-sigma d t))
    sd = sigma * DF[None, :, None, None]
    expected = P / sd * (1 - np.exp(-sd * T[:, None, None, None]))
    np.testing.assert_allclose(W_sig, expected, rtol=1e-7, atol=1e-12)
    limit = np.abs(P) / (sigma * DF[:, None, None])
    assert np.all(np.abs(W_sig) <= limit + 1e-12)
    assert np.any(np.abs(W_ideal[-1]) > limit)


def test_switching_sigma_definition():
    thr = np.array([0.2, 0.3])
    sig0 = 0.8
    model = NFN(XF, DF, modification='switching-sigma', sigma=sig0,
                threshold=thr)
    x, r = CONST_X, CONST_R
    P = plain_loops(x, r)
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(N, L, M))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    norms = np.tile([0.5, 1.0, 1.3, 1.7, 2.0, 2.6, 0.0, 1.5, 3.0, 0.9],
                    (N, 1)) * thr[:, None]
    W = dirs * norms[:, :, None]
    expected = np.zeros_like(P)
    for i in range(N):
        for l in range(L):
            w = norms[i, l] / thr[i]
            ss = 0.0 if w <= 1 else (sig0 * (w - 1) if w <= 2 else sig0)
            expected[i, l] = P[i, l] - ss * DF[i] * W[i, l]
    np.testing.assert_allclose(model.update(W, x, r), expected, rtol=1e-12,
                               atol=1e-15)
    # continuous at both corners
    for corner in (1.0, 2.0):
        lo = model.update(dirs * (corner - 1e-9) * thr[:, None, None], x, r)
        hi = model.update(dirs * (corner + 1e-9) * thr[:, None, None], x, r)
        assert np.max(np.abs(hi - lo)) < 1e-8

    # constant drive: ideal drifts; switching sigma settles at rho* P/|P|
    # with d sigma_s(rho*) rho* = |P| (1-D equation per block)
    Tend = 20.0
    T, Wsw = _const_run(nfn_estimator(XF, DF, modification='switching-sigma',
                                      sigma=sig0, threshold=thr), Tend, 41)
    Pn = np.linalg.norm(P, axis=-1)
    for i in range(N):
        for l in range(L):
            w_t = np.linalg.norm(Wsw[:, i, l], axis=-1)
            # while below the threshold it is the ideal law
            early = T * Pn[i, l] < thr[i] * (1 - 1e-9)
            assert early.sum() >= 2
            np.testing.assert_allclose(w_t[early], T[early] * Pn[i, l],
                                       rtol=1e-7, atol=1e-12)

            def balance(rho):
                q = rho / thr[i]
                return DF[i] * sig0 * np.clip(q - 1, 0, 1) * rho - Pn[i, l]

            rho = brentq(balance, thr[i], 1e6)
            assert w_t[-1] == pytest.approx(rho, rel=1e-5)
            assert np.all(w_t <= rho * (1 + 1e-7))
    assert np.max(np.linalg.norm(Wsw[-1], axis=-1)) < Tend * Pn.max()


def test_e_modification_definition():
    nu = 0.3
    model = NFN(XF, DF, modification='e', nu=nu)
    W, x, r = sample_point(8, scale=0.05)
    P = plain_loops(x, r)
    rnorm = math.hypot(r[0], r[1])
    expected = P.copy()
    for i in range(N):
        expected[i] -= nu * DF[i] * rnorm * W[i]
    np.testing.assert_allclose(model.update(W, x, r), expected, rtol=1e-12,
                               atol=1e-15)
    # no leakage when r = 0 (unlike sigma-modification)
    assert np.all(model.update(W, x, np.zeros(2)) == 0)
    assert np.any(NFN(XF, DF, modification='sigma').update(W, x,
                                                            np.zeros(2)))
    # constant drive: W -> P / (nu d |r|)
    T, We = _const_run(nfn_estimator(XF, DF, modification='e', nu=nu))
    rate = nu * DF[None, :, None, None] * np.linalg.norm(CONST_R)
    P = plain_loops(CONST_X, CONST_R)
    np.testing.assert_allclose(
        We, P / rate * (1 - np.exp(-rate * T[:, None, None, None])),
        rtol=1e-7, atol=1e-12)


def test_deadzone_freezes_weights_for_small_r():
    r0 = 0.1
    model = NFN(XF, DF, modification='deadzone', r0=r0)
    W, x, _ = sample_point(9, scale=0.1)
    for r in ([0.0, 0.0], [0.06, -0.08], [0.05, 0.0], [-0.0999, 0.0]):
        assert np.all(model.update(W, x, np.array(r)) == 0)
    r = np.array([0.3, 0.4])                          # |r| = 0.5
    np.testing.assert_allclose(model.update(W, x, r),
                               (1 - r0 / 0.5) * plain_loops(x, r),
                               rtol=1e-12)
    edge = np.array([0.6, 0.8]) * r0                   # |r| = r0
    above = model.update(W, x, edge * (1 + 1e-9))
    assert np.max(np.abs(above)) < 1e-8                # continuous at r0
    # a run with |r| < r0 leaves W0 untouched; with |r| > r0 it adapts
    W0 = np.random.default_rng(2).normal(size=(N, L, M))
    est = nfn_estimator(XF, DF, modification='deadzone', r0=r0, W0=W0)
    _, Wdz = _const_run(est, r=np.array([0.05, -0.07]))
    assert np.all(Wdz == W0)
    _, Wdz = _const_run(est, r=CONST_R)
    assert np.max(np.abs(Wdz[-1] - W0)) > 0.1


# ---------------------------------------------------------------- Jacobians
def _points(mod):
    rng = np.random.default_rng(11)
    x = rng.normal(size=10) * 2
    r = np.array([0.4, -0.7])
    W = rng.normal(size=(N, L, M)) * 0.01
    kw = {}
    if mod == 'hopping':
        kw = dict(bound=[40.0, 60.0], kappa=3.0)
        c = rng.choice([-90.0, -10.0, 20.0, 75.0], size=(N, L))
        W = W * 0.01 + c[:, :, None] * XF[:, None, :] / \
            (XF ** 2).sum(1)[:, None, None]
    elif mod == 'switching-sigma':
        kw = dict(threshold=[0.1, 0.2], sigma=0.7)
        W = rng.normal(size=(N, L, M))
        W *= (rng.choice([0.5, 1.5, 3.0], size=(N, L))
              * np.array([0.1, 0.2])[:, None]
              / np.linalg.norm(W, axis=-1))[:, :, None]
    elif mod == 'deadzone':
        kw = dict(r0=0.3)
    elif mod == 'sigma':
        kw = dict(sigma=0.4)
    elif mod == 'e':
        kw = dict(nu=0.2)
    return W, x, r, kw


@pytest.mark.parametrize('mod', [None, 'hopping', 'sigma', 'switching-sigma',
                                 'e', 'deadzone'])
def test_block_jacobian_central_differences(mod):
    W, x, r, kw = _points(mod)
    est = nfn_estimator(XF, DF, modification=mod, **kw)
    if mod == 'hopping':
        active = nfn_model(est).hopping_active(W, x, r)
        assert 0 < active.sum() < N * L
    w, u = W.ravel(), np.concatenate([x, r])
    A, B, C, D = est.jacobian(0.0, w, u)
    nw, nu_ = len(w), len(u)
    assert (A.shape, B.shape, C.shape, D.shape) == \
        ((nw, nw), (nw, nu_), (N, nw), (N, nu_))
    for jac, fd in [
            (A, fd_jacobian(lambda z: est.dynamics(0, z, u), w)),
            (B, fd_jacobian(lambda z: est.dynamics(0, w, z), u)),
            (C, fd_jacobian(lambda z: est.output(0, z, u), w)),
            (D, fd_jacobian(lambda z: est.output(0, w, z), u))]:
        scale = max(np.max(np.abs(fd)), 1e-12)
        assert np.max(np.abs(jac - fd)) <= 1e-6 * scale


def test_jacobian_inside_deadzone_and_at_zero_r():
    est = nfn_estimator(XF, DF, modification='deadzone', r0=0.3)
    W, x, _, _ = _points(None)
    A, B, C, D = est.jacobian(0, W.ravel(), np.concatenate([x, [0.1, 0.1]]))
    assert not A.any() and not B.any()
    for mod, kw in [('e', {}), ('hopping', dict(bound=1.0))]:
        est = nfn_estimator(XF, DF, modification=mod, **kw)
        A, B, C, D = est.jacobian(0, W.ravel(), np.concatenate([x, [0, 0]]))
        assert np.all(np.isfinite(B))


# ------------------------------------------------------------ bad arguments
@pytest.mark.parametrize('kwargs, argname', [
    (dict(centres=[1, 2, 3]), 'centres'),
    (dict(centres=[[1, 2], [3]]), 'centres'),
    (dict(centres=[[1, 3, 2], [1, 2, 3]]), 'centres'),
    (dict(centres=[[0.0], [1.0]], Df=1.0), 'centres'),
    (dict(centres=[[1, 2], [np.nan, 3]]), 'centres'),
    (dict(Df=-1.0), 'Df'),
    (dict(Df=[1.0, 2.0, 3.0]), 'Df'),
    (dict(terms=SigmoidTerms.first_order(4)), 'terms'),
    (dict(terms='first'), 'terms'),
    (dict(terms=SigmoidTerms.first_order(10), sigmoid=(1, 1, 1)), 'sigmoid'),
    (dict(sigmoid=(1, 1)), 'sigmoid'),
    (dict(modification='projection'), 'modification'),
    (dict(modification='hopping'), 'bound'),
    (dict(modification='hopping', bound=-1.0), 'bound'),
    (dict(modification='hopping', bound=[1.0, 2.0, 3.0]), 'bound'),
    (dict(modification='sigma', bound=5.0), 'bound'),
    (dict(modification='hopping', bound=5.0, kappa=0.0), 'kappa'),
    (dict(modification='sigma', sigma=-0.1), 'sigma'),
    (dict(modification='switching-sigma'), 'threshold'),
    (dict(modification='e', nu=0), 'nu'),
    (dict(modification='deadzone'), 'r0'),
    (dict(modification='deadzone', r0=-1.0), 'r0'),
    (dict(modification=None, r0=1.0), 'r0'),
    (dict(modification=None, W0=np.zeros(7)), 'W0'),
    (dict(modification=None, inputs=['a', 'b']), 'inputs'),
    (dict(modification=None, outputs='fhat'), 'outputs'),
    (dict(modification=None, name=''), 'name'),
])
def test_bad_arguments(kwargs, argname):
    args = dict(centres=XF, Df=DF)
    args.update(kwargs)
    with pytest.raises(ValueError, match=rf'\b{argname}\b'):
        nfn_estimator(args.pop('centres'), args.pop('Df'), **args)


@pytest.mark.parametrize('kwargs, argname', [
    (dict(Df='big'), 'Df'), (dict(Df='1.8'), 'Df'), (dict(Df=True), 'Df'),
    (dict(modification='hopping', bound='5'), 'bound'),
    (dict(modification='hopping', bound=5.0, kappa='1'), 'kappa'),
])
def test_arguments_of_the_wrong_kind(kwargs, argname):
    # strings, even numeric ones, and bools are refused, not converted
    args = dict(centres=XF, Df=DF)
    args.update(kwargs)
    with pytest.raises(TypeError, match=rf'\b{argname}\b'):
        nfn_estimator(args.pop('centres'), args.pop('Df'), **args)


def test_unknown_keyword_refused():
    with pytest.raises(TypeError):
        nfn_estimator(XF, DF, modification=None, params={})


def test_model_rejects_wrong_weight_shape():
    model = NFN(XF, DF, modification=None)
    with pytest.raises(ValueError, match='W'):
        model.output(np.zeros(3), np.zeros(10))


def test_docstring_examples_run():
    from nfblocks.blocks import _nfn_kernels, _nfn_model
    for module in (nfn_module, _nfn_kernels, _nfn_model):
        result = doctest.testmod(module)
        assert result.attempted > 0 and result.failed == 0, module.__name__


def test_three_joints_and_scalar_gain():
    Xf3 = [[-3, -1, 2, 4], [0.5, 1, 2, 3], [-2, 0, 1, 5]]
    est = nfn_estimator(Xf3, 2.0, modification='hopping', bound=[5, 6, 7],
                        kappa=2.0, name='nfn3')
    assert (est.ninputs, est.noutputs, est.nstates) == (18, 3, 3 * 15 * 4)
    assert est.input_labels[15] == 'r[0]'
    np.testing.assert_array_equal(nfn_model(est).bound, [5.0, 6.0, 7.0])
    rng = np.random.default_rng(3)
    x, r = rng.normal(size=15), rng.normal(size=3)
    expected = plain_loops(x, r, Xf=np.array(Xf3, float), Df=[2.0] * 3)
    np.testing.assert_allclose(nfn_model(est).update(np.zeros((3, 15, 4)), x, r),
                               expected, rtol=1e-13)


# ------------------------------------------------------- the Block contract
import pickle  # noqa: E402

from nfblocks.blocks._block import Block, jit_kernels  # noqa: E402

MODS = [None, 'hopping', 'sigma', 'switching-sigma', 'e', 'deadzone']
XF2 = np.array([[-30.0, -10.0, 25.0, 80.0, 110.0],
                [5.0, 25.0, 70.0, 120.0, 160.0]])
# run-time params changed from the defaults of _points(mod)
CHANGED = {None: {}, 'hopping': dict(kappa=30.0, bound=[45.0, 55.0]),
           'sigma': dict(sigma=0.9), 'e': dict(nu=0.45),
           'switching-sigma': dict(sigma=1.1, threshold=[0.13, 0.17]),
           'deadzone': dict(r0=0.2)}


def ref_update(mod, W, x, r, Xf, Df, kw):
    """Each law as an independent vectorized numpy formula (class Notes)."""
    Xf, Df = np.asarray(Xf, float), np.asarray(Df, float)
    s = np.array(s_loops(x))
    P = np.einsum('i,l,ik->ilk', Df * r, s, Xf)
    rn = np.linalg.norm(r)
    D = Df[:, None, None]
    if mod is None:
        return P
    if mod == 'sigma':
        return P - kw['sigma'] * D * W
    if mod == 'e':
        return P - kw['nu'] * rn * D * W
    if mod == 'deadzone':
        return max(0.0, 1.0 - kw['r0'] / rn) * P if rn > 0 else 0 * P
    if mod == 'switching-sigma':
        ratio = np.linalg.norm(W, axis=-1) / np.asarray(kw['threshold'])[:,
                                                                          None]
        ss = kw['sigma'] * np.clip(ratio - 1.0, 0.0, 1.0)
        return P - ss[:, :, None] * D * W
    # hopping, eq. (31)
    p = np.einsum('ilk,ik->il', W, Xf)
    dp = np.einsum('ilk,ik->il', P, Xf)
    M = np.broadcast_to(np.asarray(kw['bound'], float), (len(Xf),))
    on = (np.abs(p) >= M[:, None]) & (np.sign(p) * dp > 0)
    XX = (Xf ** 2).sum(1)
    hop = np.where(on, kw['kappa'] * rn * p, 0.0) * (Df / XX)[:, None]
    return P - hop[:, :, None] * Xf[:, None, :]


def _mixed_point(mod, Xf, kw, seed=11):
    """W, x, r where the modification acts on some blocks, not all."""
    W, x, r, _ = _points(mod)
    if mod == 'hopping':
        rng = np.random.default_rng(seed)
        c = rng.choice([-90.0, -10.0, 20.0, 75.0], size=(N, L))
        W = rng.normal(size=(N, L, M)) * 1e-4 + c[:, :, None] * \
            Xf[:, None, :] / (Xf ** 2).sum(1)[:, None, None]
    return W, x, r


@pytest.mark.parametrize('mod', MODS)
def test_each_modification_against_numpy_formula(mod):
    W, x, r, kw = _points(mod)
    est = nfn_estimator(XF, DF, modification=mod, **kw)
    kw_all = dict(dict(kappa=1.0), **kw)
    expected = ref_update(mod, W, x, r, XF, DF, kw_all)
    u = np.concatenate([x, r])
    np.testing.assert_allclose(est.dynamics(0, W.ravel(), u),
                               expected.ravel(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(NFN(XF, DF, modification=mod, **kw).update(
        W, x, r), expected, rtol=1e-12, atol=1e-15)
    # and at run-time params, against the formula with those values
    params = dict(CHANGED[mod], Df=[2.2, 0.9], Xf=XF2)
    W, x, r = _mixed_point(mod, XF2, params)
    kw_new = dict(kw_all, **CHANGED[mod])
    expected = ref_update(mod, W, x, r, XF2, [2.2, 0.9], kw_new)
    np.testing.assert_allclose(
        est.dynamics(0, W.ravel(), np.concatenate([x, r]), params=params),
        expected.ravel(), rtol=1e-12, atol=1e-15)
    if mod == 'hopping':
        on = nfn_model(est, params).hopping_active(W, x, r)
        assert 0 < on.sum() < N * L


@pytest.mark.parametrize('mod', MODS)
def test_declared_params_constants_and_doc(mod):
    _, _, _, kw = _points(mod)
    est = nfn_estimator(XF, DF, modification=mod, **kw)
    assert isinstance(est, Block)
    expected = ['Df', 'Xf'] + {None: [], 'hopping': ['bound', 'kappa'],
                               'sigma': ['sigma'],
                               'switching-sigma': ['sigma', 'threshold'],
                               'e': ['nu'], 'deadzone': ['r0']}[mod]
    assert list(est.param_specs) == expected
    assert sorted(est.params) == sorted(expected)
    assert all(est.param_specs[k].doc for k in expected)
    c = est.constants
    assert c['mod'] == MODS.index(mod)
    assert (c['n'], c['L'], c['m'], c['nx']) == (N, L, M, 10)
    for value in c.values():               # numba-typable constants only
        assert isinstance(value, (int, float, np.ndarray))
    assert '(19)' in est.doc['equations'] and '(24)' in est.doc['equations']
    assert est.doc['summary']
    # no model object rides on the block: its kind's model() makes one
    # from the declarations
    assert 'model' not in vars(est) and est.model().params.keys() == \
        set(expected)
    assert not hasattr(est, 'output_and_update')
    assert not hasattr(NFN(XF, DF, modification=None), 'kernels')
    np.testing.assert_array_equal(
        est.feedthrough, np.hstack([np.ones((N, 10), bool),
                                    np.zeros((N, N), bool)]))


def test_params_at_run_time_equal_a_block_built_with_them():
    W, x, r = sample_point(12, scale=0.2)
    w, u = W.ravel(), np.concatenate([x, r])
    est = nfn_estimator(XF, DF, modification=None)
    other = nfn_estimator(XF2, [3.0, 1.0], modification=None)
    params = {'Df': [3, 1], 'Xf': XF2}
    np.testing.assert_array_equal(est.dynamics(0, w, u, params=params),
                                  other.dynamics(0, w, u))
    np.testing.assert_array_equal(est.output(0, w, u, params=params),
                                  other.output(0, w, u))
    # only Df changed: the law scales per joint
    dW = est.dynamics(0, w, u, params={'Df': [3, 1]}).reshape(N, L, M)
    np.testing.assert_allclose(dW, plain_loops(x, r, Df=[3.0, 1.0]),
                               rtol=1e-13, atol=1e-15)
    # defaults are back on the next call
    np.testing.assert_array_equal(est.dynamics(0, w, u).reshape(N, L, M),
                                  NFN(XF, DF, modification=None).update(
                                      W, x, r))
    for a, b in zip(est.jacobian(0, w, u, params=params),
                    other.jacobian(0, w, u)):
        np.testing.assert_array_equal(a, b)
    hop = nfn_estimator(XF, DF, bound=[40.0, 60.0], kappa=3.0)
    hop2 = nfn_estimator(XF2, [2.2, 0.9], bound=[45.0, 55.0], kappa=30.0)
    params = {'Df': [2.2, 0.9], 'Xf': XF2, 'bound': [45, 55], 'kappa': 30}
    W, x, r = _mixed_point('hopping', XF2, params)
    w, u = W.ravel(), np.concatenate([x, r])
    np.testing.assert_array_equal(hop.dynamics(0, w, u, params=params),
                                  hop2.dynamics(0, w, u))
    # a param of another modification is not declared: ignored
    np.testing.assert_array_equal(hop.dynamics(0, w, u, params={'nu': 5.0}),
                                  hop.dynamics(0, w, u))


@pytest.mark.parametrize('params, name', [
    ({'Xf': [[1, 3, 2, 4, 5], [1, 2, 3, 4, 5]]}, 'Xf'),
    ({'Xf': [[0, 0, 0, 0, 0], [1, 2, 3, 4, 5]]}, 'Xf'),
    ({'Xf': [[1, 2, 3], [1, 2, 3]]}, 'Xf'),
    ({'Df': [1.0, -1.0]}, 'Df'),
    ({'kappa': 0.0}, 'kappa'),
    ({'bound': [1.0, 2.0, 3.0]}, 'bound'),
])
def test_bad_run_time_params(params, name):
    est = nfn_estimator(XF, DF, bound=[40.0, 60.0], kappa=3.0)
    W, x, r = sample_point(1)
    with pytest.raises(ValueError, match=rf'\b{name}\b'):
        est.dynamics(0, W.ravel(), np.concatenate([x, r]), params=params)


@pytest.mark.parametrize('mod', MODS)
def test_jacobian_central_differences_with_changed_params(mod):
    _, _, _, kw = _points(mod)
    est = nfn_estimator(XF, DF, modification=mod, **kw)
    params = dict(CHANGED[mod], Df=[2.2, 0.9], Xf=XF2)
    W, x, r = _mixed_point(mod, XF2, params)
    w, u = W.ravel(), np.concatenate([x, r])
    if mod == 'hopping':
        on = nfn_model(est, params).hopping_active(W, x, r)
        assert 0 < on.sum() < N * L
    jacs = est.jacobian(0.0, w, u, params=params)
    fds = [fd_jacobian(lambda z: est.dynamics(0, z, u, params=params), w),
           fd_jacobian(lambda z: est.dynamics(0, w, z, params=params), u),
           fd_jacobian(lambda z: est.output(0, z, u, params=params), w),
           fd_jacobian(lambda z: est.output(0, w, z, params=params), u)]
    for jac, fd in zip(jacs, fds):
        scale = max(np.max(np.abs(fd)), 1e-12)
        assert np.max(np.abs(jac - fd)) <= 1e-6 * scale
    # the params were used: the default-params Jacobian differs
    # params={}: the defaults (None would mean the block's current params,
    # those of its last call)
    B0 = est.jacobian(0.0, w, u, params={})[1]
    assert np.max(np.abs(B0 - jacs[1])) > 1e-3 * np.max(np.abs(jacs[1]))
    # the model's Jacobians, with the same overrides
    model = NFN(XF, DF, modification=mod, **kw)
    A, Bx, Br = model.update_jacobian(W, x, r, params=params)
    C, Dx = model.output_jacobian(W, x, params=params)
    np.testing.assert_array_equal(A, jacs[0])
    np.testing.assert_array_equal(np.hstack([Bx, Br]), jacs[1])
    np.testing.assert_array_equal(C, jacs[2])
    np.testing.assert_array_equal(Dx, jacs[3][:, :10])


@pytest.mark.parametrize('mod', MODS)
def test_block_pickles(mod):
    _, _, _, kw = _points(mod)
    est = nfn_estimator(XF, DF, modification=mod, name='est', **kw)
    copy = pickle.loads(pickle.dumps(est))
    W, x, r = _mixed_point(mod, XF, kw)
    w, u = W.ravel(), np.concatenate([x, r])
    params = dict(CHANGED[mod], Df=[2.2, 0.9])
    for p in (None, params):
        np.testing.assert_array_equal(copy.dynamics(0, w, u, params=p),
                                      est.dynamics(0, w, u, params=p))
        np.testing.assert_array_equal(copy.output(0, w, u, params=p),
                                      est.output(0, w, u, params=p))
    np.testing.assert_array_equal(copy.x0, est.x0)
    assert copy.name == 'est' and list(copy.param_specs) == \
        list(est.param_specs)
    assert nfn_model(copy).terms == nfn_model(est).terms


@pytest.mark.parametrize('terms', [None, SigmoidTerms.products(10, 2)])
@pytest.mark.parametrize('mod', MODS)
def test_jitted_kernels_compile_and_equal_python(mod, terms):
    _, _, _, kw = _points(mod)
    if terms is not None and mod == 'hopping':
        kw = dict(kw, bound=[0.5, 0.8])
    est = nfn_estimator(XF, DF, terms, modification=mod, **kw)
    jit = jit_kernels(est)
    assert jit.compiled, jit.reason
    upd, out = est.kernels
    rng = np.random.default_rng(21)
    nhop = 0
    for params in (None, dict(CHANGED[mod], Df=[2.2, 0.9], Xf=XF2)):
        p = est.param_tuple(params)
        for trial in range(4):
            w = rng.normal(size=est.nstates) * [0.01, 0.3, 3.0, 0.5][trial]
            u = np.concatenate([rng.normal(size=10) * 2,
                                rng.normal(size=N) * 0.5])
            if mod == 'hopping':
                nhop += nfn_model(est, params).hopping_active(
                    w, u[:10], u[10:]).sum()
            for fn, jfn, size in ((upd, jit.update, est.nstates),
                                  (out, jit.output, N)):
                a, b = np.empty(size), np.empty(size)
                fn(0.0, w, u, p, a)
                jfn(0.0, w, u, p, b)
                scale = max(np.max(np.abs(a)), 1e-300)
                assert np.max(np.abs(a - b)) <= 1e-12 * scale
    if mod == 'hopping':
        assert nhop > 0


def test_model_calls_the_kernels_and_nfn_model():
    est = nfn_estimator(XF, DF, bound=[40.0, 60.0], kappa=3.0)
    W, x, r = _mixed_point('hopping', XF, {})
    w, u = W.ravel(), np.concatenate([x, r])
    model = nfn_model(est)
    np.testing.assert_array_equal(model.update(W, x, r).ravel(),
                                  est.dynamics(0, w, u))
    np.testing.assert_array_equal(model.output(W, x), est.output(0, w, u))
    m2 = nfn_model(est, {'Df': [3.0, 1.0], 'kappa': 30.0, 'Xf': XF2,
                         'unrelated': 1})
    np.testing.assert_array_equal(m2.Df, [3.0, 1.0])
    np.testing.assert_array_equal(m2.centres, XF2)
    assert m2.kappa == 30.0 and m2.terms == model.terms
    assert m2.params['kappa'] == 30.0 and model.params['kappa'] == 3.0
    with pytest.raises(TypeError):
        nfn_model(ct.rss(2, 1, 1))
    from nfblocks.blocks.nn import nn_estimator
    with pytest.raises(TypeError):
        nfn_model(nn_estimator())
    assert model.with_params(None) is model
    assert model.with_params({'nu': 3.0}) is model
