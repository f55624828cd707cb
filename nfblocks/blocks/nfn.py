"""The neuro-fuzzy network (NFN) estimator of the robot function f(x).

Implements eq. (19) ``f_hat = Xf Wf sf(x)``, its ideal adaptation law
(eqs. 24, 28), the weight hopping of eq. (31) with the direction-aware
switch of Remark 2, and the alternative weight modifications the paper names
(sigma, switching sigma, e-modification, dead zone; its reference [29],
Ioannou & Fidan, *Adaptive Control Tutorial*, SIAM 2006).

Two layers:

* :class:`NFN` -- the immutable model: pure functions of ``(W, x, r)``
  (output, update law, their analytic Jacobians).  A compiled path or the
  linearization along trajectories can reuse it directly.
* :func:`nfn_estimator` -- a factory wrapping an :class:`NFN` as a
  ``control.NonlinearIOSystem`` with the package's signal names.

Indices are 0-based: joint ``i`` in ``0..n-1``, term ``l`` in ``0..L-1``,
output partition ``k`` in ``0..m-1``.
"""

import numpy as np
import control as ct

from .regressors import (_check_real, _default_terms, _gains,
                         _initial_weights, _signal_names)

__all__ = ['NFN', 'nfn_estimator', 'MODIFICATIONS']

#: Accepted values of the ``modification`` argument.
MODIFICATIONS = (None, 'hopping', 'sigma', 'switching-sigma', 'e',
                 'deadzone')

# Parameters whose value sets a scale of the problem: required by the
# modification that uses them, refused by the others.
_SCALE_PARAMS = {'hopping': 'bound', 'switching-sigma': 'threshold',
                 'deadzone': 'r0'}


def _check_centres(centres):
    try:
        Xf = np.array(centres, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("centres must be an n x m array of output-partition "
                         f"centres (one row per joint), got {centres!r}"
                         ) from None
    if Xf.ndim != 2 or Xf.shape[0] < 1 or Xf.shape[1] < 1:
        raise ValueError("centres must be an n x m array of output-partition "
                         f"centres (one row per joint), got shape {Xf.shape}")
    if not np.all(np.isfinite(Xf)):
        raise ValueError(f"centres must be finite, got {centres!r}")
    if np.any(np.diff(Xf, axis=1) <= 0):
        raise ValueError("centres must be strictly increasing along each row "
                         f"(the output partitions of one joint), got "
                         f"{Xf.tolist()!r}")
    if np.any(np.all(Xf == 0, axis=1)):
        raise ValueError("centres must have a non-zero row for every joint "
                         f"(Xf_i Xf_i^T > 0), got {Xf.tolist()!r}")
    Xf.flags.writeable = False
    return Xf


class NFN:
    r"""Neuro-fuzzy network model: eq. (19), update laws (24)/(31), immutable.

    Parameters
    ----------
    centres : array_like, shape (n, m)
        Row ``i`` is ``Xf_i``, the ``m`` strictly increasing centres of the
        output fuzzy partitions of ``f_i`` (the diagonal blocks of ``Xf``,
        eq. 19).  Section 6: ``[[-35, -15, 30, 75, 100],
        [10, 20, 75, 110, 170]]``.
    Df : float or array_like, shape (n,)
        Adaptation gains ``d_fi > 0`` (``Df = diag{d_f1, ..., d_fn}``,
        eqs. 24, 25).  Section 6: ``[1.8, 1.5]``.
    terms : SigmoidTerms, optional
        The high-order sigmoid terms ``sf`` over the ``5 n`` inputs of
        eq. (17).  Default: first order,
        ``SigmoidTerms.first_order(5 n, *sigmoid)`` (``L = 5 n``).
    sigmoid : (a, beta, gamma), optional
        Sigmoid of the default terms (eq. 7); default ``(0.5, 0.4, 0.3)``
        (section 6).  Refused together with `terms`.
    modification : str or None
        One of ``'hopping'`` (default), ``None``, ``'sigma'``,
        ``'switching-sigma'``, ``'e'``, ``'deadzone'``; ``'none'`` is
        accepted for None.
        The modification of the ideal law (24).  See Notes.
    bound : float or array_like, shape (n,)
        ``M_fi`` of eq. (31): hopping keeps ``|Xf_i . W_il| <= M_fi``.
        Required by ``'hopping'``, refused by the others.
    kappa : float
        Hopping gain ``kappa > 0`` of eq. (31).  See :attr:`kappa_min`.
    sigma : float
        Leakage ``sigma > 0`` (``sigma_0`` for ``'switching-sigma'``).
    threshold : float or array_like, shape (n,)
        ``M_0`` of the switching sigma (per joint): leakage starts when
        ``||W_il|| > M_0``.  Required by ``'switching-sigma'``.
    nu : float
        e-modification gain ``nu > 0``.
    r0 : float
        Dead-zone width on ``||r||``.  Required by ``'deadzone'``.

    Attributes
    ----------
    n, m, L : int
        Joints, output partitions per joint, regressor terms.
    nx : int
        Dimension of ``x`` (``5 n``).
    nstates : int
        ``n * L * m``.
    shape : tuple
        ``(n, L, m)``, the shape of the weight array ``W``.
    centres, Df, bound, threshold : ndarray (read-only) or None
    terms : SigmoidTerms
    modification : str or None
    kappa, sigma, nu, r0 : float or None

    Notes
    -----
    Weights are held as an array ``W`` of shape ``(n, L, m)``; ``W[i, l]``
    is the paper's column ``W_f,il`` (block ``(i, l)`` of ``Wf``).  With
    ``p_il = Xf_i . W_il`` the estimate is (eq. 19)

        ``f_hat_i = sum_l p_il s_l(x)``.

    The ideal law (eq. 24, equivalently 28, ``dWf/dt = Df Xf^T r sf^T``) is

        ``P_il = Xf_i^T d_fi r_i s_l(x)``

    and the modifications, with ``||r||`` the Euclidean norm of ``r``:

    ============================  =====================================
    ``modification``              ``dW_il/dt``
    ============================  =====================================
    ``None``                      ``P_il``  (eq. 24)
    ``'hopping'``                 ``P_il - h_il kappa d_fi ||r|| p_il
                                  Xf_i^T / (Xf_i Xf_i^T)`` (eq. 31)
    ``'sigma'``                   ``P_il - sigma d_fi W_il``
    ``'switching-sigma'``         ``P_il - sigma_s(||W_il||) d_fi W_il``
    ``'e'``                       ``P_il - nu d_fi ||r|| W_il``
    ``'deadzone'``                ``c(||r||) P_il``,
                                  ``c = max(0, 1 - r0/||r||)``
    ============================  =====================================

    with the hopping switch (Remark 2, "elegant version")
    ``h_il = 1`` iff ``|p_il| >= M_fi`` and
    ``sign(p_il) (Xf_i . P_il) > 0`` (the plain update points out of
    ``P_f``), else 0; and the continuous switching sigma of Ioannou & Fidan

        ``sigma_s(w) = 0`` for ``w <= M_0``,
        ``sigma (w/M_0 - 1)`` for ``M_0 < w <= 2 M_0``,
        ``sigma`` for ``w > 2 M_0``.

    **Invariance of the hopping bound.**  On the hyperplane
    ``p_il = M_fi`` with the hop active,
    ``dp_il/dt = d_fi (Xf_i Xf_i^T r_i s_l - kappa ||r|| M_fi)
    <= d_fi ||r|| (Xf_i Xf_i^T sup|s_l| - kappa M_fi)``, so the bound is
    forward invariant when ``kappa >= kappa_min_i = Xf_i Xf_i^T
    max_l sup|s_l| / M_fi`` (:attr:`kappa_min`).  For smaller ``kappa`` the
    hop only slows the crossing.  The paper gives no values for ``M_fi``
    and ``kappa``.

    Readings
    --------
    Choices beyond the paper and SPEC.md:

    * ``d_fi`` is a positive scalar per joint: the paper allows an
      ``m x m`` matrix and suggests "diagonal with equal elements".
    * ``||r||`` (hopping, e-modification, dead zone) is the Euclidean
      2-norm of the whole filtered error ``r`` in R^n, not ``|r_i|``.
    * The hop is part of the continuous-time vector field (a rate, not a
      jump of the state).  The switch uses ``|p_il| >= M_fi`` (closed) and
      a strictly outward plain update; where ``r = 0`` nothing switches.
    * The hop term printed ``kappa d_fi ||r|| (Xf_i W_fil (Xf_i)^T) /
      tr{(Xf_i)^T Xf_i}`` is read as the scalar ``p_il`` times the vector
      ``Xf_i^T``, divided by ``tr{Xf_i^T Xf_i} = Xf_i Xf_i^T``; it is
      normal to the forbidden hyperplane (Remark 3, Figure 1).
    * sigma-modification is ``-sigma d_fi W_il`` (leakage scaled by the
      adaptation gain, as ``Gamma (eps phi - sigma theta)`` in [29]).
    * switching sigma acts per block ``W_il`` (norm of the m-vector), with
      the continuous (piecewise-linear) switching of [29], ``sigma_0 =
      sigma``, threshold ``M_0`` per joint.
    * e-modification is ``-nu d_fi ||r|| W_il``.
    * dead zone is the continuous (radial) dead zone: ``r`` in the law is
      replaced by ``D(r) = max(0, ||r|| - r0) r / ||r||``, so weights are
      frozen while ``||r|| <= r0`` and the law is continuous in ``r``
      (a Lipschitz right-hand side for the solver; ``r^T D(r) >= 0`` keeps
      the ideal Lyapunov argument outside the zone).  The discontinuous
      version ``[||r|| > r0] P_il`` differs only by this continuity.
    * Jacobians (:meth:`update_jacobian`) are those of the branch active at
      the evaluation point: the hopping switch, the switching-sigma corners
      and the dead-zone edge are not differentiable; at ``r = 0`` the
      derivative of ``||r||`` is taken as 0.
    """

    __slots__ = ('_centres', '_Df', '_terms', '_modification', '_bound',
                 '_kappa', '_sigma', '_threshold', '_nu', '_r0', '_n', '_m',
                 '_L', '_XX', '_Xf3', '_Xcol', '_Dfw', '_kmin')

    def __init__(self, centres, Df, terms=None, *, sigmoid=None,
                 modification='hopping', bound=None, kappa=1.0, sigma=0.1,
                 threshold=None, nu=0.1, r0=None):
        Xf = _check_centres(centres)
        n, m = Xf.shape
        Df = _gains('Df', Df, n)
        terms = _default_terms(terms, sigmoid, 5 * n, (0.5, 0.4, 0.3))
        if modification == 'none':
            modification = None
        if modification not in MODIFICATIONS:
            raise ValueError(f"modification must be one of {MODIFICATIONS}, "
                             f"got {modification!r}")
        given = {'bound': bound, 'threshold': threshold, 'r0': r0}
        needed = _SCALE_PARAMS.get(modification)
        for key, val in given.items():
            if key == needed and val is None:
                raise ValueError(f"modification={modification!r} requires "
                                 f"{key} (no default: it sets the scale of "
                                 f"the problem)")
            if key != needed and val is not None:
                raise ValueError(f"{key}={val!r} is not used by "
                                 f"modification={modification!r}")
        kappa = _check_real('kappa', kappa, positive=True)
        sigma = _check_real('sigma', sigma, positive=True)
        nu = _check_real('nu', nu, positive=True)
        if bound is not None:
            bound = _gains('bound', bound, n)
        if threshold is not None:
            threshold = _gains('threshold', threshold, n)
        if r0 is not None:
            r0 = _check_real('r0', r0, positive=True)

        XX = np.einsum('ik,ik->i', Xf, Xf)
        Xf3 = Xf[:, None, :]
        Xcol = np.ascontiguousarray(Xf[:, :, None])
        Xcol.flags.writeable = False
        Dfw = np.repeat(Df, terms.nterms * m)
        kmin = None
        if bound is not None:
            kmin = XX * float(np.max(terms.bound)) / bound
            kmin.flags.writeable = False
        for arr in (XX, Dfw):
            arr.flags.writeable = False

        s = object.__setattr__
        for key, val in (('_centres', Xf), ('_Df', Df), ('_terms', terms),
                         ('_modification', modification), ('_bound', bound),
                         ('_kappa', kappa), ('_sigma', sigma),
                         ('_threshold', threshold), ('_nu', nu), ('_r0', r0),
                         ('_n', n), ('_m', m), ('_L', terms.nterms),
                         ('_XX', XX), ('_Xf3', Xf3), ('_Xcol', Xcol),
                         ('_Dfw', Dfw), ('_kmin', kmin)):
            s(self, key, val)

    # --------------------------------------------------------------- basics
    centres = property(lambda self: self._centres,
                       doc="Xf_i rows, shape (n, m).")
    Df = property(lambda self: self._Df, doc="Adaptation gains d_fi, (n,).")
    terms = property(lambda self: self._terms, doc="The SigmoidTerms sf.")
    modification = property(lambda self: self._modification)
    bound = property(lambda self: self._bound, doc="M_fi, (n,) or None.")
    kappa = property(lambda self: self._kappa)
    sigma = property(lambda self: self._sigma)
    threshold = property(lambda self: self._threshold)
    nu = property(lambda self: self._nu)
    r0 = property(lambda self: self._r0)
    n = property(lambda self: self._n)
    m = property(lambda self: self._m)
    L = property(lambda self: self._L)
    nx = property(lambda self: 5 * self._n)
    nstates = property(lambda self: self._n * self._L * self._m)
    shape = property(lambda self: (self._n, self._L, self._m))

    @property
    def kappa_min(self):
        """Per joint, the smallest ``kappa`` making ``|p_il| <= M_fi``
        forward invariant (see Notes); None without a bound."""
        return self._kmin

    @property
    def state_names(self):
        """``['W[0,0,0]', 'W[0,0,1]', ...]`` in C order of ``shape``."""
        return [f'W[{i},{l},{k}]' for i in range(self._n)
                for l in range(self._L) for k in range(self._m)]

    def __setattr__(self, name, value):
        raise AttributeError("NFN is immutable")

    def __delattr__(self, name):
        raise AttributeError("NFN is immutable")

    def __reduce__(self):
        kwargs = dict(centres=np.array(self._centres), Df=np.array(self._Df),
                      terms=self._terms, modification=self._modification,
                      bound=self._bound, kappa=self._kappa,
                      sigma=self._sigma, threshold=self._threshold,
                      nu=self._nu, r0=self._r0)
        return (_rebuild_nfn, (kwargs,))

    def __repr__(self):
        return (f"<NFN n={self._n} m={self._m} L={self._L} "
                f"modification={self._modification!r}>")

    def weights(self, W):
        """``W`` (flat or shaped) as an ``(n, L, m)`` float array (a view
        when possible); ValueError on a wrong size."""
        W = np.asarray(W, dtype=float)
        if W.shape != self.shape:
            if W.size != self.nstates:
                raise ValueError(f"W must have shape {self.shape} or "
                                 f"({self.nstates},), got {W.shape}")
            W = W.reshape(self.shape)
        return W

    def projections(self, W):
        """``p_il = Xf_i . W_il``, shape (n, L)."""
        return (self.weights(W) @ self._Xcol)[..., 0]

    def weight_lyapunov(self, W, W_star):
        """Weight part of eq. (25): ``1/2 tr(W~^T Df^-1 W~)``, ``W~ = W -
        W*``; with per-joint gains this is ``1/2 sum_i ||W_i - W*_i||^2 /
        d_fi``."""
        Wt = self.weights(W) - self.weights(W_star)
        return 0.5 * float(np.sum(np.sum(Wt * Wt, axis=(1, 2)) / self._Df))

    # ----------------------------------------------------------- the model
    def output(self, W, x):
        """``f_hat`` of eq. (19), shape (n,)."""
        s = self._terms(x)
        return self.projections(W) @ s

    def _plain(self, s, r):
        # eq. (24): P[i, l, :] = Xf_i^T d_fi r_i s_l, one broadcast product.
        return (self._Df * r)[:, None, None] * s[None, :, None] * self._Xf3

    def hopping_active(self, W, x, r):
        """Boolean (n, L): where the hop of eq. (31) is switched on."""
        r = np.asarray(r, dtype=float)
        if self._bound is None:
            return np.zeros((self._n, self._L), dtype=bool)
        p = self.projections(W)
        s = self._terms(x)
        dp = (self._XX * self._Df * r)[:, None] * s[None, :]
        return (np.abs(p) >= self._bound[:, None]) & (np.sign(p) * dp > 0)

    def _switching_sigma(self, W):
        wn = np.sqrt(np.einsum('ilk,ilk->il', W, W))
        ratio = wn / self._threshold[:, None]
        return self._sigma * np.clip(ratio - 1.0, 0.0, 1.0), wn, ratio

    def update(self, W, x, r):
        """Right-hand side ``dW/dt``, shape (n, L, m), for the configured
        modification (see class Notes)."""
        W = self.weights(W)
        r = np.asarray(r, dtype=float)
        s = self._terms(x)
        P = self._plain(s, r)
        mod = self._modification
        if mod is None:
            return P
        D3 = self._Df[:, None, None]
        if mod == 'sigma':
            return P - self._sigma * D3 * W
        if mod == 'switching-sigma':
            sig, _, _ = self._switching_sigma(W)
            return P - D3 * sig[:, :, None] * W
        rn = float(np.sqrt(r @ r))
        if mod == 'e':
            return P - (self._nu * rn) * D3 * W
        if mod == 'deadzone':
            if rn > self._r0:
                return P * (1.0 - self._r0 / rn)
            return np.zeros_like(P)
        # hopping, eq. (31)
        p = (W @ self._Xcol)[..., 0]
        dp = (self._XX * self._Df * r)[:, None] * s[None, :]
        active = (np.abs(p) >= self._bound[:, None]) & (np.sign(p) * dp > 0)
        hop = np.where(active, (self._kappa * rn) * p, 0.0) * \
            (self._Df / self._XX)[:, None]
        return P - hop[:, :, None] * self._Xf3

    # ------------------------------------------------------- hot path
    def kernels(self):
        """Check-free ``(output(w, x), update(w, x, r), both(w, x, r))``
        for the block.

        ``w`` is the flat weight vector (C order of :attr:`shape`), ``x``
        and ``r`` 1-D float arrays; ``update`` returns the flat ``dW/dt``
        and ``both`` the pair ``(output, update)`` with the regressor and
        the projections formed once.  Same values as :meth:`output` and
        :meth:`update`; the ideal law and hopping are specialised,
        the other modifications call :meth:`update`.
        """
        n, L, m = self._n, self._L, self._m
        shape, nL = (n, L, m), (n, L)
        terms = self._terms.kernel()
        XfT = self._Xcol                                        # (n, m, 1)
        Xf3, Df, XXDf = self._Xf3, self._Df, self._XX * self._Df
        mod, kappa = self._modification, self._kappa
        matmul, outer = np.matmul, np.multiply.outer

        def output(w, x):
            return matmul(w.reshape(shape), XfT).reshape(nL) @ terms(x)

        if mod is None:
            def update(w, x, r):
                return (outer(Df * r, terms(x))[:, :, None] * Xf3).reshape(-1)

            def both(w, x, r):
                s = terms(x)
                y = matmul(w.reshape(shape), XfT).reshape(nL) @ s
                return y, (outer(Df * r, s)[:, :, None] * Xf3).reshape(-1)
        elif mod == 'hopping':
            bound = self._bound[:, None]
            bmin = float(self._bound.min())
            scale = (self._Df / self._XX)[:, None]

            def law(p, s, r):
                P = outer(Df * r, s)[:, :, None] * Xf3
                if np.abs(p).max() < bmin:          # no hop possible
                    return P.reshape(-1)
                dp = (XXDf * r)[:, None] * s[None, :]
                active = (np.abs(p) >= bound) & (np.sign(p) * dp > 0)
                if not active.any():
                    return P.reshape(-1)
                rn = float(np.sqrt(r @ r))
                hop = np.where(active, (kappa * rn) * p, 0.0) * scale
                return (P - hop[:, :, None] * Xf3).reshape(-1)

            def update(w, x, r):
                return law(matmul(w.reshape(shape), XfT).reshape(nL),
                           terms(x), r)

            def both(w, x, r):
                s = terms(x)
                p = matmul(w.reshape(shape), XfT).reshape(nL)
                return p @ s, law(p, s, r)
        else:
            slow = self.update

            def update(w, x, r):
                return slow(w.reshape(shape), x, r).reshape(-1)

            def both(w, x, r):
                return output(w, x), update(w, x, r)
        return output, update, both

    # ------------------------------------------------------------ Jacobians
    def output_jacobian(self, W, x):
        """Analytic Jacobians of :meth:`output`.

        Returns
        -------
        C : ndarray, shape (n, nstates)
            ``d f_hat_i / d W[i', l, k] = delta_ii' Xf_ik s_l``.
        Dx : ndarray, shape (n, nx)
            ``d f_hat / d x = p J_s`` (``J_s`` = ``terms.jacobian(x)``).
        """
        W = self.weights(W)
        s = self._terms(x)
        n = self._n
        C = np.eye(n)[:, :, None, None] * (s[None, :, None] * self._Xf3)[None]
        Dx = (W @ self._Xcol)[..., 0] @ \
            self._terms.jacobian(x)
        return C.reshape(n, self.nstates), Dx

    def _block_diag(self, blocks):
        # blocks (n, L, m, m) -> dense (N, N) block-diagonal matrix
        nL, m = self._n * self._L, self._m
        A = np.zeros((nL, m, nL, m))
        idx = np.arange(nL)
        A[idx, :, idx, :] = blocks.reshape(nL, m, m)
        return A.reshape(self.nstates, self.nstates)

    def update_jacobian(self, W, x, r):
        """Analytic Jacobians of :meth:`update` (of the active branch).

        Returns
        -------
        A : ndarray, shape (nstates, nstates)
            ``d (dW/dt) / d W``.
        Bx : ndarray, shape (nstates, nx)
            ``d (dW/dt) / d x``.
        Br : ndarray, shape (nstates, n)
            ``d (dW/dt) / d r``.
        """
        W = self.weights(W)
        r = np.asarray(r, dtype=float)
        n, m, N = self._n, self._m, self.nstates
        s = self._terms(x)
        J = self._terms.jacobian(x)                        # (L, nx)
        g = self._Df * r
        Bx = (g[:, None, None, None] * self._Xf3[..., None]
              * J[None, :, None, :]).reshape(N, self.nx)
        base = self._Df[:, None, None] * s[None, :, None] * self._Xf3
        Br = (base[..., None] * np.eye(n)[:, None, None, :]).reshape(N, n)
        A = np.zeros((N, N))
        mod = self._modification
        rn = float(np.sqrt(r @ r))
        rhat = r / rn if rn > 0 else np.zeros(n)
        if mod == 'sigma':
            A = np.diag(-self._sigma * self._Dfw)
        elif mod == 'switching-sigma':
            sig, wn, ratio = self._switching_sigma(W)
            slope = np.where((ratio > 1.0) & (ratio < 2.0),
                             self._sigma / self._threshold[:, None], 0.0)
            safe = np.where(wn > 0, wn, 1.0)
            blocks = (sig[:, :, None, None] * np.eye(m)
                      + (slope / safe)[:, :, None, None]
                      * W[..., :, None] * W[..., None, :])
            A = self._block_diag(-self._Df[:, None, None, None] * blocks)
        elif mod == 'e':
            A = np.diag(-self._nu * rn * self._Dfw)
            Br = Br - self._nu * np.outer(self._Dfw * W.ravel(), rhat)
        elif mod == 'deadzone':
            if rn > self._r0:
                c = 1.0 - self._r0 / rn
                P = self._plain(s, r).ravel()
                Br = c * Br + np.outer(P, (self._r0 / rn) * rhat / rn)
                Bx = c * Bx
            else:
                Bx = np.zeros_like(Bx)
                Br = np.zeros_like(Br)
        elif mod == 'hopping':
            p = (W @ self._Xcol)[..., 0]
            dp = (self._XX * g)[:, None] * s[None, :]
            active = (np.abs(p) >= self._bound[:, None]) & \
                (np.sign(p) * dp > 0)
            if np.any(active):
                coef = np.where(active, self._kappa, 0.0) * \
                    (self._Df / self._XX)[:, None]          # (n, L)
                outer = self._centres[:, :, None] * self._centres[:, None, :]
                blocks = (coef * rn)[:, :, None, None] * outer[:, None]
                A = self._block_diag(-blocks)
                H = (coef * p)[:, :, None] * self._Xf3      # (n, L, m)
                Br = Br - np.outer(H.ravel(), rhat)
        return A, Bx, Br


def _rebuild_nfn(kwargs):
    return NFN(**kwargs)


def nfn_estimator(centres, Df, terms=None, *, sigmoid=None,
                  modification='hopping', bound=None, kappa=1.0, sigma=0.1,
                  threshold=None, nu=0.1, r0=None, W0=None, name='nfn',
                  inputs=None, outputs=None):
    r"""Neuro-fuzzy estimator block (eqs. 19, 24, 31) as a NonlinearIOSystem.

    ``f_hat_i = sum_l (Xf_i . W_il) s_l(x)`` with the weights ``W`` as
    states, adapted by the ideal law (24) or one of its modifications.  The
    mathematics lives in :class:`NFN` (``sys.model``); this factory only
    wires it to python-control.

    Parameters
    ----------
    centres, Df, terms, sigmoid, modification, bound, kappa, sigma
        As in :class:`NFN` (see its Notes and Readings).
    threshold, nu, r0
        As in :class:`NFN` (see its Notes and Readings).  Note that the
        default ``modification='hopping'`` requires `bound`; pass
        ``modification=None`` for the ideal law of Theorem 1.
    W0 : array_like, shape (n, L, m) or (n*L*m,), optional
        Initial weights; default zeros (SPEC section 7).  Available as
        ``sys.x0`` (flat, state order) for building ``X0``.
    name : str, optional
        System name, default ``'nfn'``.
    inputs, outputs : list of str, optional
        Override the port names (same count and order as below).

    Returns
    -------
    sys : control.NonlinearIOSystem
        With extra attributes ``sys.model`` (the :class:`NFN`),
        ``sys.x0`` (flat initial state) and
        ``sys.jacobian(t, x, u) -> (A, B, C, D)``.

    Notes
    -----
    ==========  ====================  =====================================
    kind        name                  meaning (paper eq.)
    ==========  ====================  =====================================
    input       ``x[k]``, k < 5n      regressor input, eq. (17):
                                      ``[z1, z2, sin q, cos q, dq]``
    input       ``r[i]``              filtered error, eq. (14)
    output      ``fhat[i]``           ``sum_l (Xf_i . W_il) s_l(x)``,
                                      eq. (19)
    state       ``W[i,l,k]``          ``W_f,il`` entry k, C order of
                                      ``(n, L, m)``; ``dW/dt`` eq. (24) /
                                      (31) / modification
    parameter   `centres`             ``Xf_i`` rows, eq. (19)
    parameter   `Df`                  ``d_fi``, eqs. (24), (25)
    parameter   `terms`               ``sf``, eqs. (5)-(8)
    parameter   `bound`, `kappa`      ``M_fi``, ``kappa``, eq. (31)
    parameter   `sigma`, `threshold`  sigma / switching-sigma [29]
    parameter   `nu`, `r0`            e-modification, dead zone [29]
    ==========  ====================  =====================================

    ``sys.jacobian(t, x, u)`` returns the analytic Jacobians of the update
    and output functions with respect to state and input
    (``A: N x N, B: N x 6n, C: n x N, D: n x 6n``, ``N = n L m``).  Where
    the law switches (hopping, switching sigma, dead zone) it is the
    Jacobian of the branch active at ``(x, u)``.  The block has no
    ``params``: all design data is fixed at construction.

    Readings
    --------
    Choices beyond the paper and SPEC.md (details in :class:`NFN`):
    ``d_fi`` scalar per joint; ``||r||`` is the 2-norm of the whole ``r``;
    the hop is a rate term of the vector field, switched on for
    ``|p_il| >= M_fi`` with a strictly outward plain update, and is read as
    ``kappa d_fi ||r|| p_il Xf_i^T / (Xf_i Xf_i^T)``; sigma-modification
    ``-sigma d_fi W_il``; continuous switching sigma of [29] on
    ``||W_il||`` with ``sigma_0 = sigma`` and a per-joint threshold;
    e-modification ``-nu d_fi ||r|| W_il``; continuous radial dead zone on
    ``||r||``; Jacobians of the active branch, ``d||r||/dr = 0`` at
    ``r = 0``.  `bound`, `threshold` and `r0` have no defaults (the paper
    gives no values; they set the problem's scale).

    The hopping switch is discontinuous: once a block reaches its bound
    while the plain law keeps pushing outward, the solution slides along
    ``|p_il| = M_fi`` (its Filippov solution freezes ``W_il``, since every
    update of ``W_il`` is parallel to ``Xf_i``) and an adaptive solver
    chatters there; tight tolerances make such runs very slow.

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> from nfblocks.blocks.nfn import nfn_estimator
    >>> Xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    >>> est = nfn_estimator(Xf, [1.8, 1.5], bound=50.0, kappa=200.0)
    >>> est.nstates, est.ninputs, est.noutputs
    (100, 12, 2)
    >>> est.input_labels[10], est.output_labels
    ('r[0]', ['fhat[0]', 'fhat[1]'])
    >>> u = np.concatenate([np.ones(10), [0.1, -0.2]])
    >>> est.output(0, est.x0, u)          # zero weights: zero estimate
    array([0., 0.])
    >>> A, B, C, D = est.jacobian(0, est.x0, u)
    >>> A.shape, B.shape, C.shape, D.shape
    ((100, 100), (100, 12), (2, 100), (2, 12))
    """
    model = NFN(centres, Df, terms, sigmoid=sigmoid,
                modification=modification, bound=bound, kappa=kappa,
                sigma=sigma, threshold=threshold, nu=nu, r0=r0)
    return _wrap(model, W0, name, inputs, outputs,
                 model.state_names)


def _wrap(model, W0, name, inputs, outputs, state_names):
    """Wrap a model with output/update/jacobian methods as an IO system.

    Shared by the NFN and NN factories: `model` has ``n``, ``nx``,
    ``shape``, ``output(W, x)``, ``update(W, x, r)``,
    ``output_jacobian(W, x)`` and ``update_jacobian(W, x, r)``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    n, nx, shape = model.n, model.nx, model.shape
    in_names = _signal_names(
        'inputs', inputs,
        [f'x[{k}]' for k in range(nx)] + [f'r[{i}]' for i in range(n)])
    out_names = _signal_names('outputs', outputs,
                              [f'fhat[{i}]' for i in range(n)])
    x0 = _initial_weights(W0, shape)
    x0.flags.writeable = False
    output, update, both = model.kernels()

    def updfcn(t, w, u, params=None):
        return update(w, u[:nx], u[nx:])

    def outfcn(t, w, u, params=None):
        return output(w, u[:nx])

    def output_and_update(t, w, u, params=None):
        return both(w, u[:nx], u[nx:])

    sys = ct.NonlinearIOSystem(updfcn, outfcn, inputs=in_names,
                               outputs=out_names, states=list(state_names),
                               name=name)
    # (outfcn, updfcn) in one call, for nfblocks.engine.scheduled's evaluator
    sys.output_and_update = output_and_update

    def jacobian(t, x, u):
        W = np.asarray(x, dtype=float).reshape(shape)
        u = np.asarray(u, dtype=float)
        xin, r = u[:nx], u[nx:]
        A, Bx, Br = model.update_jacobian(W, xin, r)
        C, Dx = model.output_jacobian(W, xin)
        B = np.hstack([Bx, Br])
        D = np.hstack([Dx, np.zeros((n, n))])
        return A, B, C, D

    jacobian.__doc__ = (
        "Analytic (A, B, C, D) of this block at (t, x, u): A = d updfcn/d "
        "state, B = d updfcn/d input, C = d outfcn/d state, D = d outfcn/d "
        "input (active branch where the law switches).")
    sys.jacobian = jacobian
    # fhat depends directly on x (through s(x)) but not on r
    sys.feedthrough = np.hstack([np.ones((n, nx), bool),
                                 np.zeros((n, n), bool)])
    sys.model = model
    sys.x0 = x0
    return sys
