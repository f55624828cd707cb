"""The NFN model, :class:`NFN` (immutable), and the block declaration it
makes: the params with their conversions (:class:`CentresConvert` for
``Xf``) and the constants.

The names are public through :mod:`nfblocks.blocks.nfn`.
"""

import numpy as np

from ._block import param, _tuple_type
from ._util import ScalarConvert, VectorConvert
from .._checks import real
from ._nfn_kernels import (MODIFICATIONS, _CODES, _UPDATES, _hop_mask,
                           _output_jac, _update_jac, nfn_output)
from .regressors import _default_terms, _gains, terms_constants

__all__ = ['NFN', 'CentresConvert']

# The run-time params each modification uses (besides Df and Xf).
_MOD_PARAMS = {None: (), 'hopping': ('bound', 'kappa'), 'sigma': ('sigma',),
               'switching-sigma': ('sigma', 'threshold'), 'e': ('nu',),
               'deadzone': ('r0',)}

# Parameters whose value sets a scale of the problem: required by the
# modification that uses them, refused by the others.
_SCALE_PARAMS = {'hopping': 'bound', 'switching-sigma': 'threshold',
                 'deadzone': 'r0'}

_PARAM_DOCS = {
    'Df': 'adaptation gains d_fi > 0 per joint, eqs. (24), (25)',
    'Xf': 'output-partition centres Xf_i (rows strictly increasing, '
          'non-zero), eq. (19)',
    'bound': 'hopping bound M_fi > 0 per joint on |Xf_i . W_il|, eq. (31)',
    'kappa': 'hopping gain kappa > 0, eq. (31)',
    'sigma': 'leakage sigma > 0 (sigma_0 of switching sigma) [29]',
    'threshold': 'switching-sigma threshold M_0 > 0 per joint on ||W_il||',
    'nu': 'e-modification gain nu > 0 [29]',
    'r0': 'dead-zone width r0 > 0 on ||r|| [29]',
}


def _check_centres(centres, name='centres'):
    try:
        Xf = np.array(centres, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an n x m array of output-partition "
                         f"centres (one row per joint), got {centres!r}"
                         ) from None
    if Xf.ndim != 2 or Xf.shape[0] < 1 or Xf.shape[1] < 1:
        raise ValueError(f"{name} must be an n x m array of output-partition "
                         f"centres (one row per joint), got shape {Xf.shape}")
    if not np.all(np.isfinite(Xf)):
        raise ValueError(f"{name} must be finite, got {centres!r}")
    if np.any(np.diff(Xf, axis=1) <= 0):
        raise ValueError(f"{name} must be strictly increasing along each row "
                         f"(the output partitions of one joint), got "
                         f"{Xf.tolist()!r}")
    if np.any(np.all(Xf == 0, axis=1)):
        raise ValueError(f"{name} must have a non-zero row for every joint "
                         f"(Xf_i Xf_i^T > 0), got {Xf.tolist()!r}")
    Xf = np.ascontiguousarray(Xf)
    Xf.flags.writeable = False
    return Xf


class CentresConvert:
    """Param conversion for the NFN centres ``Xf`` (shape (n, m)): finite,
    strictly increasing along each row, no zero row.  A class, so blocks
    pickle.

    Examples
    --------
    >>> from nfblocks.blocks.nfn import CentresConvert
    >>> CentresConvert('Xf', 1, 3)([[1, 2, 3]]).tolist()
    [[1.0, 2.0, 3.0]]
    >>> CentresConvert('Xf', 1, 3)([[1, 3, 2]])
    Traceback (most recent call last):
    ...
    ValueError: Xf must be strictly increasing along each row (the output partitions of one joint), got [[1.0, 3.0, 2.0]]
    """

    __slots__ = ('name', 'n', 'm')

    def __init__(self, name, n, m):
        self.name, self.n, self.m = name, int(n), int(m)

    def __call__(self, value):
        if isinstance(value, (bool, np.bool_, str, bytes)):
            raise TypeError(f"{self.name} must be an ({self.n}, {self.m}) "
                            f"array of numbers, got {value!r}")
        Xf = _check_centres(value, self.name)
        if Xf.shape != (self.n, self.m):
            raise ValueError(f"{self.name} must have shape ({self.n}, "
                             f"{self.m}), got shape {Xf.shape}")
        return Xf

    def __getstate__(self):
        return (self.name, self.n, self.m)

    def __setstate__(self, state):
        self.name, self.n, self.m = state


def _specs_and_constants(Xf, Df, terms, modification, values):
    """The block declaration of an NFN: ``({name: ParamSpec}, constants)``.
    ``values`` holds the modification's params (bound, kappa, ...)."""
    n, m = Xf.shape
    conv = {'Df': VectorConvert('Df', n, positive=True),
            'Xf': CentresConvert('Xf', n, m),
            'bound': VectorConvert('bound', n, positive=True),
            'kappa': ScalarConvert('kappa', positive=True),
            'sigma': ScalarConvert('sigma', positive=True),
            'threshold': VectorConvert('threshold', n, positive=True),
            'nu': ScalarConvert('nu', positive=True),
            'r0': ScalarConvert('r0', positive=True)}
    data = dict(values, Df=Df, Xf=Xf)
    names = ('Df', 'Xf') + _MOD_PARAMS[modification]
    specs = {k: param(data[k], conv[k], _PARAM_DOCS[k]) for k in names}
    constants = dict(terms_constants(terms), mod=_CODES[modification],
                     n=int(n), L=int(terms.nterms), m=int(m),
                     nx=int(terms.ninputs))
    return specs, constants


def _freeze(value):
    if isinstance(value, np.ndarray):
        value = np.ascontiguousarray(value)
        value.flags.writeable = False
    return value


class NFN:
    r"""Neuro-fuzzy network model: eq. (19), update laws (24)/(31), immutable.

    Parameters
    ----------
    centres : array_like, shape (n, m)
        Row ``i`` is ``Xf_i``, the ``m`` strictly increasing centres of the
        output fuzzy partitions of ``f_i`` (the diagonal blocks of ``Xf``,
        eq. 19).  Section 6: ``[[-35, -15, 30, 75, 100],
        [10, 20, 75, 110, 170]]``.  The block param ``Xf``.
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
        (``Xf`` is an alias of ``centres``.)
    terms : SigmoidTerms
    modification : str or None
    kappa, sigma, nu, r0 : float or None
    params : dict
        The run-time params of the block this model describes:
        ``Df``, ``Xf`` and those of the modification.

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

    with the hopping switch (Remark 2, "elegant version",
    :func:`hop_switch`) ``h_il = 1`` iff ``|p_il| >= M_fi`` and
    ``sign(p_il) (Xf_i . P_il) > 0`` (the plain update points out of
    ``P_f``), else 0; and the continuous switching sigma of Ioannou & Fidan
    (:func:`switching_sigma`)

        ``sigma_s(w) = 0`` for ``w <= M_0``,
        ``sigma (w/M_0 - 1)`` for ``M_0 < w <= 2 M_0``,
        ``sigma`` for ``w > 2 M_0``.

    :meth:`output` and :meth:`update` call the block's kernels
    (:func:`nfn_output` and the update law), so the model and the block
    cannot disagree.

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
    Choices where the paper leaves room:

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
    * Initial weights default to zero (the paper gives none).
    * `bound`, `threshold` and `r0` have no defaults: the paper gives no
      values and they set the problem's scale.

    Examples
    --------
    >>> import numpy as np
    >>> from nfblocks.blocks.nfn import NFN
    >>> model = NFN([[-1.0, 1.0, 2.0]], 2.0, modification=None)
    >>> model.shape, sorted(model.params)
    ((1, 5, 3), ['Df', 'Xf'])
    >>> x, r = np.zeros(5), np.array([0.5])
    >>> model.update(np.zeros(model.shape), x, r)[0, 0].round(12).tolist()
    ... # Xf_i d r s(0), s(0) = 0.5/2 - 0.3
    [0.05, -0.05, -0.1]
    >>> model.with_params({'Df': 4.0}).Df.tolist()
    [4.0]
    """

    __slots__ = ('_centres', '_Df', '_terms', '_modification', '_bound',
                 '_kappa', '_sigma', '_threshold', '_nu', '_r0', '_n', '_m',
                 '_L', '_kmin', '_specs', '_constants', '_p', '_update')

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
        kappa = real('kappa', kappa, positive=True)
        sigma = real('sigma', sigma, positive=True)
        nu = real('nu', nu, positive=True)
        if bound is not None:
            bound = _gains('bound', bound, n)
        if threshold is not None:
            threshold = _gains('threshold', threshold, n)
        if r0 is not None:
            r0 = real('r0', r0, positive=True)
        kmin = None
        if bound is not None:
            XX = np.einsum('ik,ik->i', Xf, Xf)
            kmin = XX * float(np.max(terms.bound)) / bound
            kmin.flags.writeable = False

        values = {'bound': bound, 'kappa': kappa, 'sigma': sigma,
                  'threshold': threshold, 'nu': nu, 'r0': r0}
        specs, constants = _specs_and_constants(Xf, Df, terms, modification,
                                                values)
        fields = tuple(specs) + tuple(constants)
        p = _tuple_type(fields)(
            *[_freeze(s.convert(s.default)) for s in specs.values()],
            *[_freeze(c) for c in constants.values()])

        s = object.__setattr__
        for key, val in (('_centres', Xf), ('_Df', Df), ('_terms', terms),
                         ('_modification', modification), ('_bound', bound),
                         ('_kappa', kappa), ('_sigma', sigma),
                         ('_threshold', threshold), ('_nu', nu), ('_r0', r0),
                         ('_n', n), ('_m', m), ('_L', terms.nterms),
                         ('_kmin', kmin), ('_specs', specs),
                         ('_constants', constants), ('_p', p),
                         ('_update', _UPDATES[modification])):
            s(self, key, val)

    # --------------------------------------------------------------- basics
    centres = property(lambda self: self._centres,
                       doc="Xf_i rows, shape (n, m).")
    Xf = property(lambda self: self._centres,
                  doc="Alias of centres (the block param's name).")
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
    def params(self):
        """``{name: value}``: the block params (``Df``, ``Xf`` and the
        modification's ``bound``/``kappa``, ``sigma``/``threshold``,
        ``nu`` or ``r0``)."""
        return {k: getattr(self._p, k) for k in self._specs}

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

    def with_params(self, params=None):
        """This model with some block params replaced: ``params`` maps
        ``Df``, ``Xf`` (or ``centres``), ``bound``, ``kappa``, ``sigma``,
        ``threshold``, ``nu``, ``r0`` to new values (unknown names are
        ignored, as in a loop's params dict).  Returns ``self`` when
        nothing applies."""
        if not params:
            return self
        kw = self._kwargs()
        changed = False
        for key, value in params.items():
            key = 'centres' if key == 'Xf' else key
            if key == 'centres' or key == 'Df' or (
                    key in _MOD_PARAMS[self._modification]):
                kw[key] = value
                changed = True
        return NFN(**kw) if changed else self

    def _kwargs(self):
        return dict(centres=np.array(self._centres), Df=np.array(self._Df),
                    terms=self._terms, modification=self._modification,
                    bound=self._bound, kappa=self._kappa,
                    sigma=self._sigma, threshold=self._threshold,
                    nu=self._nu, r0=self._r0)

    def __setattr__(self, name, value):
        raise AttributeError("NFN is immutable")

    def __delattr__(self, name):
        raise AttributeError("NFN is immutable")

    def __reduce__(self):
        return (_rebuild_nfn, (self._kwargs(),))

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
        return np.einsum('ilk,ik->il', self.weights(W), self._centres)

    def weight_lyapunov(self, W, W_star):
        """Weight part of eq. (25): ``1/2 tr(W~^T Df^-1 W~)``, ``W~ = W -
        W*``; with per-joint gains this is ``1/2 sum_i ||W_i - W*_i||^2 /
        d_fi``."""
        Wt = self.weights(W) - self.weights(W_star)
        return 0.5 * float(np.sum(np.sum(Wt * Wt, axis=(1, 2)) / self._Df))

    def _vec(self, v, size, name):
        v = np.ascontiguousarray(v, dtype=float).reshape(-1)
        if v.size != size:
            raise ValueError(f"{name} must have {size} entries, got "
                             f"{v.size}")
        return v

    def _u(self, x, r):
        return np.concatenate([self._vec(x, self.nx, 'x'),
                               self._vec(r, self._n, 'r')])

    def _w(self, W):
        return np.ascontiguousarray(self.weights(W)).reshape(-1)

    # ----------------------------------------------------------- the model
    def output(self, W, x):
        """``f_hat`` of eq. (19), shape (n,) (calls :func:`nfn_output`)."""
        y = np.empty(self._n)
        nfn_output(0.0, self._w(W), self._vec(x, self.nx, 'x'), self._p, y)
        return y

    def update(self, W, x, r):
        """Right-hand side ``dW/dt``, shape (n, L, m), for the configured
        modification (see class Notes; calls the block's update kernel)."""
        dw = np.empty(self.nstates)
        self._update(0.0, self._w(W), self._u(x, r), self._p, dw)
        return dw.reshape(self.shape)

    def hopping_active(self, W, x, r):
        """Boolean (n, L): where the hop of eq. (31) is switched on
        (:func:`hop_switch`; all False without hopping)."""
        if self._modification != 'hopping':
            return np.zeros((self._n, self._L), dtype=bool)
        return _hop_mask(self._w(W), self._u(x, r), self._p)

    # ------------------------------------------------------------ Jacobians
    def output_jacobian(self, W, x, params=None):
        """Analytic Jacobians of :meth:`output`.

        Parameters
        ----------
        W, x : array_like
            Weights and regressor input.
        params : dict, optional
            Block params to override (``Xf``, ...; see :meth:`with_params`).

        Returns
        -------
        C : ndarray, shape (n, nstates)
            ``d f_hat_i / d W[i', l, k] = delta_ii' Xf_ik s_l``.
        Dx : ndarray, shape (n, nx)
            ``d f_hat / d x = p J_s`` (``J_s`` = ``terms.jacobian(x)``).
        """
        model = self.with_params(params)
        return _output_jac(model._w(W), model._vec(x, model.nx, 'x'),
                           model._p, model._terms)

    def update_jacobian(self, W, x, r, params=None):
        """Analytic Jacobians of :meth:`update` (of the active branch).

        Parameters
        ----------
        W, x, r : array_like
            Weights, regressor input, filtered error.
        params : dict, optional
            Block params to override (``Df``, ``Xf``, ``kappa``, ...; see
            :meth:`with_params`).

        Returns
        -------
        A : ndarray, shape (nstates, nstates)
            ``d (dW/dt) / d W``.
        Bx : ndarray, shape (nstates, nx)
            ``d (dW/dt) / d x``.
        Br : ndarray, shape (nstates, n)
            ``d (dW/dt) / d r``.
        """
        model = self.with_params(params)
        return _update_jac(model._w(W), model._u(x, r), model._p,
                           model._terms)


def _rebuild_nfn(kwargs):
    return NFN(**kwargs)

