"""The Lyapunov monitor of eq. (25) and Theorem 2, along a run.

:func:`lyapunov_monitor` evaluates ``V = 1/2 r^T M(q) r + 1/2 sum_i
||W~_i||^2 / d_fi`` along a response, with its terms and predicted
derivative, against the ultimate bound ``||r|| <= (tau_B + mu_N) /
lambda_min(Kv)``; :func:`fit_reference_weights` gives reference weights
``W*`` by least squares of the robot function ``f(x)`` of eq. (16)
(:func:`robot_function`) on the estimator's regressor.

The blocks it needs are found by name (defaults: the plant ``'plant'``,
the filtered error ``'error'``, the torque sum ``'torque'``) or, for the
estimator, by kind (the loop's one :class:`~nfblocks.EstimatorBlock`, a
user's included; else the block named ``'nfn'`` or ``'nn'``) and read
through their declarations: the plant's
params give the true arm (pass ``model=`` for a plant that is not
:func:`nfblocks.arm_plant`), the torque sum's ``Kv`` param the gain, the
estimator's params its model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..blocks._block import Block
from ..blocks.estimators import estimator_model
from ..blocks.kinds import EstimatorBlock
from ..blocks.nfn import NFN
from ..blocks.plant import plant_model
from .linearize import (_Assembly, _check_params, _find_leaf,
                        _operating_points, block_trajectory)

__all__ = ['robot_function', 'ReferenceWeights', 'fit_reference_weights',
           'LyapunovMonitor', 'lyapunov_monitor']


def robot_function(model, x):
    """The unknown robot function of eq. (16) at regressor points ``x``.

    ``f(x) = M(q) z1 + Vm(q, dq) z2 + G(q) + F(dq)`` with
    ``x = [z1, z2, sin q, cos q, dq]`` (eq. 17), ``q = atan2(sin q, cos q)``.

    Parameters
    ----------
    model : Manipulator
        The (true) arm.
    x : array_like, shape (5 n,) or (K, 5 n)

    Returns
    -------
    ndarray, shape (n,) or (K, n)

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import robot_function
    >>> arm = nfb.TwoLinkArm()
    >>> x = np.r_[0, 0, 0, 0, np.sin([0.3, 0.2]), np.cos([0.3, 0.2]), 0, 0]
    >>> np.allclose(robot_function(arm, x), arm.gravity([0.3, 0.2]))
    True
    """
    n = model.n
    x = np.asarray(x, dtype=float)
    one = x.ndim == 1
    X = np.atleast_2d(x)
    if X.shape[1] != 5 * n:
        raise ValueError(f"x must have 5 n = {5 * n} entries per point, got "
                         f"shape {x.shape}")
    out = np.empty((X.shape[0], n))
    for k, row in enumerate(X):
        z1, z2 = row[:n], row[n:2 * n]
        q = np.arctan2(row[2 * n:3 * n], row[3 * n:4 * n])
        dq = row[4 * n:]
        out[k] = (model.inertia(q) @ z1 + model.coriolis(q, dq) @ z2
                  + model.gravity(q) + model.friction(dq))
    return out[0] if one else out


def _estimator_leaf(asm, estimator, params):
    """(leaf, model) of the estimator block named ``estimator`` (default:
    the loop's one block of the estimator kind; without one, the leaf named
    'nfn' or 'nn', whose model is then refused if it is of no kind)."""
    if estimator is None:
        found = [lf for lf in asm.leaves if isinstance(lf.sys, EstimatorBlock)]
        if not found:
            found = [lf for lf in asm.leaves
                     if lf.name.split('.')[-1] in ('nfn', 'nn')]
        if len(found) > 1:
            raise ValueError(f"several estimator blocks "
                             f"{[lf.name for lf in found]}; pass estimator=")
        if not found:
            return None, None
        lf = found[0]
    else:
        lf = _find_leaf(asm, estimator)
    return lf, estimator_model(lf.sys, params)


def _model_fn(asm, plant, model, params):
    """``t -> Manipulator``: the true arm, from ``model`` (a model or a
    function of time) or the plant block's declared params."""
    if model is not None:
        if callable(model) and not hasattr(model, 'inertia'):
            return model
        if not hasattr(model, 'inertia'):
            raise TypeError(f"model must be a manipulator model (with "
                            f"inertia, coriolis, gravity, friction) or a "
                            f"function of time giving one, got {model!r}")
        return lambda t: model
    lf = _find_leaf(asm, plant)
    try:
        return plant_model(lf.sys, params)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{exc}; pass model= (the true arm)") from None


def _gains_axis(est_model):
    """(gains, axis of W that indexes the joint)."""
    if isinstance(est_model, NFN):
        return np.asarray(est_model.Df, dtype=float), 0      # NFN (n, L, m)
    return np.asarray(est_model.F, dtype=float), 1           # NN (L, n)


@dataclass
class ReferenceWeights:
    """Least-squares reference weights ``W*`` of an estimator.

    Attributes
    ----------
    W_star : ndarray
        Shape of the estimator's weights (``(n, L, m)`` for the NFN,
        ``(L, n)`` for the NN).
    time : ndarray, shape (K,)
        The fit points.
    f : ndarray, shape (K, n)
        ``f(x(t))`` of eq. (16) with the true model.
    residual : ndarray, shape (K, n)
        ``f - f_hat(x; W*)`` on the fit points.
    mu_N : float
        ``max_t ||residual(t)||``: the approximation error on the
        trajectory (the ``mu_N`` of Theorem 2 restricted to it).
    """
    W_star: np.ndarray
    time: np.ndarray
    f: np.ndarray
    residual: np.ndarray
    mu_N: float


def fit_reference_weights(sys, response, times=None, *, estimator=None,
                          plant='plant', model=None, params=None,
                          trace=None):
    """Reference weights ``W*``: least squares of ``f(x)`` on the regressor.

    ``f(x(t))`` of eq. (16) (true model: the plant block's, following its
    payload schedule, unless `model` is given) is fitted over the
    trajectory's regressor ``s(x(t))``.  For the NFN, per joint,
    ``p_i = argmin sum_t (f_i - sum_l p_il s_l)^2`` and
    ``W*_il = p_il Xf_i / (Xf_i Xf_i^T)``: of all weights giving the same
    estimate this is the one of least norm, the one in the span the update
    law (24) moves in (weights started at zero stay there), so ``W~``
    measures only what the estimate lacks.  For the one-layer NN,
    ``W*[:, i] = argmin ||Phi W_i - f_i||``.

    Parameters
    ----------
    sys, response, times, params, trace
        As in :func:`block_trajectory`.
    estimator : str or block, optional
        The estimator block, by name (default: the loop's one
        :class:`~nfblocks.EstimatorBlock`, else the leaf named ``'nfn'`` or
        ``'nn'``).
    plant : str or block, optional
        The plant block, by name (default ``'plant'``).
    model : Manipulator or callable, optional
        The true arm, or a function of time giving it (default: the plant
        block's, from its declared params and payload schedule).

    Returns
    -------
    ReferenceWeights
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    est, em = _estimator_leaf(asm, estimator, params)
    if est is None:
        raise ValueError("the system has no estimator block (of the "
                         "EstimatorBlock kind, or named 'nfn' or 'nn'); pass "
                         "estimator=")
    model_at = _model_fn(asm, plant, model, params)
    bt = block_trajectory(sys, response, est.name, times, params=params,
                          trace=trace)
    nx = em.nx
    xin = bt.inputs[:, :nx]
    f = np.array([robot_function(model_at(t), x)
                  for t, x in zip(bt.time, xin)]).reshape(-1, em.n)
    S = em.terms(xin)                                     # (K, L)
    P, *_ = np.linalg.lstsq(S, f, rcond=None)             # (L, n)
    if isinstance(em, NFN):
        Xf = np.asarray(em.centres, dtype=float)          # (n, m)
        W = P.T[:, :, None] * Xf[:, None, :] / \
            np.einsum('ik,ik->i', Xf, Xf)[:, None, None]
    else:
        W = P
    W = em.weights(W).copy()
    fhat = np.array([em.output(W, x) for x in xin]).reshape(-1, em.n)
    res = f - fhat
    return ReferenceWeights(W, bt.time, f, res,
                            float(np.sqrt((res ** 2).sum(axis=1)).max()))


@dataclass
class LyapunovMonitor:
    """The Lyapunov function of eq. (25) along a response.

    Attributes
    ----------
    time : ndarray, shape (K,)
    V, V_r, V_w : ndarray, shape (K,)
        ``V = V_r + V_w``, ``V_r = 1/2 r^T M(q) r`` (true M),
        ``V_w = 1/2 sum_i ||W*_i - W_i||^2 / d_fi`` (NN: ``/ F_i``; zero
        without an estimator).
    dV : ndarray, shape (K,)
        Predicted ``dV/dt = r^T (f + tau_d - tau) + sum_i (W_i - W*_i) .
        dW_i/dt / d_fi`` (the first term uses the skew symmetry of
        ``Mdot - 2 Vm``).  With the paper's law (18) and the ideal update
        (24) it equals ``-r^T Kv r + r^T (eps + tau_d + v)``,
        ``eps = f - f_hat(W*)``: compare with ``numpy.gradient(V, time)``.
    r, r_norm : ndarray, shapes (K, n), (K,)
    bound : float or None
        ``(tau_B + mu_N) / lambda_min(Kv)`` (Theorem 2); None without Kv.
    tau_B, mu_N, lambda_min_Kv : float
    W_star : ndarray or None
    reference : ReferenceWeights or None
        The fit, when ``W*`` was fitted here.
    """
    time: np.ndarray
    V: np.ndarray
    V_r: np.ndarray
    V_w: np.ndarray
    dV: np.ndarray
    r: np.ndarray
    r_norm: np.ndarray
    bound: float | None
    tau_B: float
    mu_N: float
    lambda_min_Kv: float | None
    W_star: np.ndarray | None
    reference: ReferenceWeights | None = None
    name: str = ''

    def plot(self, **kwargs):
        """:func:`nfblocks.plotting.plot_lyapunov` of this monitor."""
        from ..plotting import plot_lyapunov
        return plot_lyapunov(self, **kwargs)

    def time_above_bound(self):
        """Fraction of the time points with ``||r|| > bound``."""
        if self.bound is None:
            return None
        return float(np.mean(self.r_norm > self.bound))


def _find_Kv(asm, torque, params):
    """The torque block's declared ``Kv`` (None without such a block)."""
    hits = [lf for lf in asm.leaves if lf.name.split('.')[-1] == torque]
    if len(hits) != 1 or not isinstance(hits[0].sys, Block) or \
            'Kv' not in hits[0].sys.param_specs:
        return None
    return np.asarray(hits[0].sys.param_values(params)['Kv'], dtype=float)


def lyapunov_monitor(sys, response, W_star=None, *, times=None,
                     estimator=None, plant='plant', error='error',
                     torque='torque', model=None, Kv=None, tau_B=None,
                     mu_N=None, params=None, trace=None):
    """Lyapunov function (25), its terms and Theorem 2's bound along a run.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        The loop the response is a run of (with a plant block and, for the
        weight term, an NFN or NN estimator).
    response : control.TimeResponseData
    W_star : array_like or ReferenceWeights, optional
        Reference weights (estimator's shape, or flat).  Default: the fit
        of :func:`fit_reference_weights` on the same response.
    times : array_like, optional
        Default all the response's time points.
    estimator : str or block, optional
        The estimator block, by name (default: the loop's one
        :class:`~nfblocks.EstimatorBlock`, else the leaf named ``'nfn'`` or
        ``'nn'``; none: no weight term).
    plant, error, torque : str or block, optional
        The plant, filtered-error and torque-sum blocks, by name (defaults
        ``'plant'``, ``'error'``, ``'torque'``).
    model : Manipulator or callable, optional
        The true arm, or a function of time giving it (default: the plant
        block's, from its declared params and payload schedule).
    Kv : float or (n, n) array, optional
        The outer gain of eq. (18); default the torque block's ``Kv``
        param.
    tau_B : float, optional
        Disturbance bound; default ``max_t ||tau_d(t)||`` on the run (the
        plant's ``tau_d`` inputs).
    mu_N : float, optional
        Approximation-error bound; default the fit's ``mu_N`` (max residual
        norm on the trajectory) when ``W*`` is fitted or given as
        ReferenceWeights, else 0.

    Returns
    -------
    LyapunovMonitor

    Notes
    -----
    Theorem 2 bounds ``||r||`` ultimately by ``(tau_B + mu_N) /
    lambda_min(Kv)``; here ``mu_N`` is the approximation error on the
    trajectory actually run (a lower estimate of the theorem's sup over a
    compact set), so the bound printed is the tightest the theorem allows
    for this run.
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    pl = _find_leaf(asm, plant)
    err_leaf = _find_leaf(asm, error)
    est, em = _estimator_leaf(asm, estimator, params)
    model_at = _model_fn(asm, plant, model, params)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    asm.update_params(params)
    n = model_at(times[0]).n
    ref = None
    if est is not None:
        if W_star is None:
            ref = fit_reference_weights(sys, response, times,
                                        estimator=est.name, plant=pl.name,
                                        model=model, params=params,
                                        trace=trace)
            W_star = ref.W_star
        elif isinstance(W_star, ReferenceWeights):
            ref = W_star
            W_star = ref.W_star
        Ws = em.weights(W_star)
        gains, axis = _gains_axis(em)
    K = times.size
    V_r, V_w, dV = np.empty(K), np.zeros(K), np.empty(K)
    r_all = np.empty((K, n))
    taud_norm = np.empty(K)
    pin = pl.sys.input_labels
    i_tau = [pin.index(f'tau[{i}]') for i in range(n)]
    i_taud = [pin.index(f'tau_d[{i}]') for i in range(n)]
    for k in range(K):
        t, x, u = times[k], Xs[k], Us[k]
        U, Y = asm.signals(t, x, u)
        up = U[pl.us]
        xp = x[pl.xs]
        q = xp[:n]
        m = model_at(t)
        err = _error_signals(err_leaf, n, U, Y)
        r, xreg = err
        r_all[k] = r
        V_r[k] = 0.5 * r @ m.inertia(q) @ r
        f = robot_function(m, xreg)
        tau, taud = up[i_tau], up[i_taud]
        taud_norm[k] = np.linalg.norm(taud)
        dV[k] = r @ (f + taud - tau)
        if est is not None:
            W = em.weights(x[est.xs])
            Wt = W - Ws
            dW = em.weights(np.asarray(est.sys._rhs(t, x[est.xs], U[est.us])))
            sq = np.sum(Wt * Wt, axis=tuple(a for a in range(W.ndim)
                                             if a != axis))
            V_w[k] = 0.5 * float(np.sum(sq / gains))
            dV[k] += float(np.sum(np.sum(Wt * dW, axis=tuple(
                a for a in range(W.ndim) if a != axis)) / gains))
    if Kv is None:
        Kv = _find_Kv(asm, torque, params)
    lam = None
    if Kv is not None:
        Kv = np.asarray(Kv, dtype=float)
        Kv = Kv * np.eye(n) if Kv.ndim == 0 else (
            np.diag(Kv) if Kv.ndim == 1 else Kv)
        lam = float(np.linalg.eigvalsh(0.5 * (Kv + Kv.T)).min())
    tau_B = float(taud_norm.max()) if tau_B is None else float(tau_B)
    if mu_N is None:
        mu_N = ref.mu_N if ref is not None else 0.0
    mu_N = float(mu_N)
    bound = None if lam is None or lam <= 0 else (tau_B + mu_N) / lam
    rn = np.sqrt((r_all ** 2).sum(axis=1))
    return LyapunovMonitor(times, V_r + V_w, V_r, V_w, dV, r_all, rn, bound,
                           tau_B, mu_N, lam,
                           None if est is None else Ws.copy(), ref,
                           str(sys.name))


def _error_signals(lf, n, U, Y):
    """(r, x) from the error block's declared outputs r[i] and x[k]."""
    labels = lf.sys.output_labels
    y = Y[lf.ys]
    try:
        ir = [labels.index(f'r[{i}]') for i in range(n)]
        ix = [labels.index(f'x[{k}]') for k in range(5 * n)]
    except ValueError:
        raise ValueError(f"block {lf.name!r} does not output r[0..{n - 1}] "
                         f"and x[0..{5 * n - 1}]; pass error= (the "
                         f"filtered-error block's name)") from None
    return y[ir], y[ix]
