"""Sigmoid regressors: the sigmoid of eq. (7) and high-order sigmoid terms.

The neuro-fuzzy network (eq. 19) and Lewis's one-layer network (eq. 2) are
both linear in their weights; what they share is the vector of regressor
functions.  This module provides

* :func:`sigmoid` and :func:`sigmoid_derivative` -- the paper's sigmoid
  ``s(x) = a / (1 + exp(-beta x)) - gamma`` (eq. 7) and its derivative;
* :class:`SigmoidTerms` -- an immutable description of the high-order terms
  ``s_l(x) = prod_{j in I_l} s(x_j)^{d_j(l)}`` of Definition 2 (eqs. 5, 6, 8),
  evaluated (and differentiated) with vectorised numpy, for batches;
* :func:`sigmoid_terms` -- the same terms as a loop-style kernel over
  plain arrays (the one the estimator blocks' kernels call, in Python and
  compiled by numba), with the terms' data from :func:`terms_constants`;
  :func:`terms_from_constants` rebuilds the :class:`SigmoidTerms`.

Indices are 0-based throughout (the paper's are 1-based).

Examples
--------
>>> import numpy as np
>>> from nfblocks.blocks.regressors import (SigmoidTerms, sigmoid_terms,
...                                         terms_constants)
>>> t = SigmoidTerms.products(3, 2)
>>> c = terms_constants(t)
>>> x = np.array([0.5, -1.0, 2.0])
>>> s = np.empty(t.nterms)
>>> sigmoid_terms(x, c['terms_first'], c['terms_gather'], c['terms_ptr'],
...               c['terms_idx'], c['terms_exp'], c['terms_ninputs'],
...               c['terms_a'], c['terms_beta'], c['terms_gamma'], s)
>>> bool(np.allclose(s, t(x), rtol=1e-14, atol=0))
True
"""

import functools
import itertools
import math
import numbers

import numpy as np

from .._checks import integer, real, vector

__all__ = ['sigmoid', 'sigmoid_derivative', 'SigmoidTerms', 'sigmoid_terms',
           'terms_constants', 'terms_from_constants']

try:                                    # numba is a default dependency
    from numba.extending import register_jitable as _register_jitable
except ImportError:                     # pragma: no cover - no numba
    _register_jitable = None


def _jitable(fn=None, *, inline=False):
    """Mark a kernel helper: plain Python when called from Python, compiled
    inside numba-jitted kernels.  ``inline=True`` (for helpers taking
    arrays) inlines it in the caller's numba IR, which saves the reference
    counting of the array arguments at each call (a third of the NFN
    kernels' time) for some compile time."""
    if fn is None:
        return lambda f: _jitable(f, inline=inline)
    if _register_jitable is None:       # pragma: no cover - no numba
        return fn
    if inline:
        return _register_jitable(inline='always')(fn)
    return _register_jitable(fn)


def _logistic(z):
    # 1 / (1 + exp(-z)), written with tanh so it never overflows.
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def sigmoid(x, a, beta, gamma):
    """Sigmoid of eq. (7): ``s(x) = a / (1 + exp(-beta x)) - gamma``.

    Parameters
    ----------
    x : float or array_like
        Argument(s); evaluated element-wise.
    a, beta, gamma : float
        The paper's sigmoid parameters (positive reals in the paper; any
        finite values are accepted here).

    Returns
    -------
    float or ndarray
        ``s(x)``, same shape as `x`.  Its range is ``(-gamma, a - gamma)``.

    Examples
    --------
    >>> from nfblocks.blocks.regressors import sigmoid
    >>> round(float(sigmoid(0.0, 0.5, 0.4, 0.3)), 12)   # a/2 - gamma
    -0.05
    """
    return a * _logistic(beta * np.asarray(x, dtype=float)) - gamma


def sigmoid_derivative(x, a, beta, gamma):
    """Derivative of :func:`sigmoid` with respect to `x`.

    ``ds/dx = a beta sigma (1 - sigma)`` with ``sigma = 1/(1+exp(-beta x))``;
    `gamma` does not enter (it is accepted so the call mirrors
    :func:`sigmoid`).

    Examples
    --------
    >>> from nfblocks.blocks.regressors import sigmoid_derivative
    >>> float(sigmoid_derivative(0.0, 0.5, 0.4, 0.3))  # a beta / 4
    0.05
    """
    sig = _logistic(beta * np.asarray(x, dtype=float))
    return a * beta * sig * (1.0 - sig)


class SigmoidTerms:
    """High-order sigmoid terms of Definition 2 (eqs. 5, 6, 8), immutable.

    With ``Phi_j = s(x_j)`` (eq. 6, `s` the sigmoid of eq. 7), term ``l`` is

    ``s_l(x) = prod_{j in I_l} Phi_j ** d_j(l)``,  l = 0 .. L-1.

    Parameters
    ----------
    ninputs : int
        Dimension of the argument ``x`` (``5 n`` for the robot regressor,
        eq. 17).
    index_sets : sequence of sequences of int
        ``I_l`` for each term: distinct input indices in ``0..ninputs-1``.
        An empty set gives the constant term 1.
    exponents : sequence of sequences of int, optional
        ``d_j(l)``: for each term, one non-negative integer per index of
        ``I_l`` (same order).  Default: all ones (plain products).  An
        exponent 0 makes the factor 1 (allowed, as in Definition 2).
    a, beta, gamma : float, optional
        Sigmoid parameters (eq. 7).  Default ``0.5, 0.4, 0.3`` (the NFN
        values of section 6); ``beta`` must be non-zero.

    Attributes
    ----------
    ninputs : int
        Dimension of ``x``.
    nterms : int
        Number of terms ``L``.
    index_sets, exponents : tuple of tuple of int
        The normalised ``I_l`` and ``d_j(l)``.
    exponent_matrix : ndarray, shape (nterms, ninputs), read-only
        Dense form: ``exponent_matrix[l, j] = d_j(l)`` (0 for ``j`` not in
        ``I_l``).
    degrees : ndarray of int, shape (nterms,), read-only
        Total degree ``sum_j d_j(l)`` of each term.
    sigmoid : tuple of float
        ``(a, beta, gamma)``.
    is_first_order : bool
        True when every term is a single ``Phi_j`` (exponent 1).

    See Also
    --------
    SigmoidTerms.first_order, SigmoidTerms.products

    Notes
    -----
    Evaluation computes ``Phi = s(x)`` once and then the products with
    precomputed index/exponent arrays; first-order terms are a pure
    gather (``Phi[index]``) with no Python loop.  Objects are immutable and
    hashable; two objects are equal when they describe the same terms in
    the same order with the same sigmoid.

    Examples
    --------
    >>> import numpy as np
    >>> from nfblocks.blocks.regressors import SigmoidTerms
    >>> t = SigmoidTerms(3, [[0], [0, 2], [1]], [[1], [2, 1], [3]],
    ...                  a=1.0, beta=2.0, gamma=0.5)
    >>> t.nterms, t.ninputs
    (3, 3)
    >>> t(np.zeros(3))          # s(0) = 0 for this sigmoid
    array([0., 0., 0.])
    >>> t.jacobian(np.zeros(3))[0]   # d s(x_0)/dx = a beta / 4
    array([0.5, 0. , 0. ])
    """

    __slots__ = ('_ninputs', '_index_sets', '_exponents', '_a', '_beta',
                 '_gamma', '_E', '_Em1', '_mask', '_degrees', '_first',
                 '_gather', '_hash')

    def __init__(self, ninputs, index_sets, exponents=None, *, a=0.5,
                 beta=0.4, gamma=0.3):
        ninputs = integer('ninputs', ninputs, minimum=1)
        a = real('a', a)
        beta = real('beta', beta)
        gamma = real('gamma', gamma)
        if beta == 0.0:
            raise ValueError("beta must be non-zero, got 0.0")

        if isinstance(index_sets, (str, bytes)) or not hasattr(
                index_sets, '__iter__'):
            raise ValueError("index_sets must be a sequence of sequences of "
                             f"input indices, got {index_sets!r}")
        sets = []
        for l, Il in enumerate(index_sets):
            if isinstance(Il, (str, bytes)) or not hasattr(Il, '__iter__'):
                raise ValueError(f"index_sets[{l}] must be a sequence of "
                                 f"input indices, got {Il!r}")
            Il = list(Il)
            for j in Il:
                if (isinstance(j, bool) or not isinstance(j, numbers.Integral)
                        or not 0 <= j < ninputs):
                    raise ValueError(
                        f"index_sets[{l}] must hold integers in "
                        f"0..{ninputs - 1} (ninputs={ninputs}), got {Il!r}")
            if len(set(Il)) != len(Il):
                raise ValueError(f"index_sets[{l}] must not repeat an index "
                                 f"(use exponents for powers), got {Il!r}")
            sets.append(tuple(int(j) for j in Il))
        if not sets:
            raise ValueError("index_sets must define at least one term, "
                             "got an empty sequence")

        if exponents is None:
            exps = [tuple(1 for _ in Il) for Il in sets]
        else:
            if isinstance(exponents, (str, bytes)) or not hasattr(
                    exponents, '__iter__'):
                raise ValueError("exponents must be a sequence of sequences "
                                 f"of integers, got {exponents!r}")
            exponents = list(exponents)
            if len(exponents) != len(sets):
                raise ValueError(
                    f"exponents must have one entry per term "
                    f"({len(sets)}), got {len(exponents)}")
            exps = []
            for l, (Il, dl) in enumerate(zip(sets, exponents)):
                if isinstance(dl, (str, bytes)) or not hasattr(
                        dl, '__iter__'):
                    raise ValueError(f"exponents[{l}] must be a sequence of "
                                     f"integers, got {dl!r}")
                dl = list(dl)
                if len(dl) != len(Il):
                    raise ValueError(
                        f"exponents[{l}] must have one exponent per index of "
                        f"index_sets[{l}] ({len(Il)}), got {dl!r}")
                for d in dl:
                    if (isinstance(d, bool)
                            or not isinstance(d, numbers.Integral) or d < 0):
                        raise ValueError(
                            f"exponents[{l}] must hold non-negative integers,"
                            f" got {dl!r}")
                exps.append(tuple(int(d) for d in dl))

        E = np.zeros((len(sets), ninputs), dtype=np.int64)
        for l, (Il, dl) in enumerate(zip(sets, exps)):
            E[l, list(Il)] = dl
        mask = E > 0
        Em1 = np.where(mask, E - 1, 0)
        first = bool(np.all(E.sum(axis=1) == 1) and np.all(E <= 1))
        gather = np.argmax(E, axis=1) if first else None
        for arr in (E, Em1, mask, gather):
            if arr is not None:
                arr.flags.writeable = False
        degrees = E.sum(axis=1)
        degrees.flags.writeable = False

        s = object.__setattr__
        s(self, '_ninputs', ninputs)
        s(self, '_index_sets', tuple(sets))
        s(self, '_exponents', tuple(exps))
        s(self, '_a', a)
        s(self, '_beta', beta)
        s(self, '_gamma', gamma)
        s(self, '_E', E)
        s(self, '_Em1', Em1)
        s(self, '_mask', mask)
        s(self, '_degrees', degrees)
        s(self, '_first', first)
        s(self, '_gather', gather)
        s(self, '_hash', hash((ninputs, tuple(sets), tuple(exps), a, beta,
                               gamma)))

    # ----------------------------------------------------------- constructors
    @classmethod
    def first_order(cls, ninputs, a=0.5, beta=0.4, gamma=0.3):
        """First-order terms: one per input, ``s_l(x) = s(x_l)``.

        ``L = ninputs``; term ``l`` is the sigmoid of input ``l``.  This is
        the regressor used for both networks in section 6.

        Examples
        --------
        >>> from nfblocks.blocks.regressors import SigmoidTerms
        >>> SigmoidTerms.first_order(10).nterms
        10
        """
        ninputs = integer('ninputs', ninputs, minimum=1)
        return cls(ninputs, [(j,) for j in range(ninputs)], a=a, beta=beta,
                   gamma=gamma)

    @classmethod
    def products(cls, ninputs, order, a=0.5, beta=0.4, gamma=0.3, *,
                 distinct=False):
        """All monomials in ``Phi_j = s(x_j)`` of total degree 1..`order`.

        Ordering: by total degree first (all degree-1 terms, then degree 2,
        ...); within one degree, the multisets of indices in the
        lexicographic order of :func:`itertools.combinations_with_replacement`
        (``distinct=False``) or :func:`itertools.combinations`
        (``distinct=True``).  So for ``ninputs=2, order=2``:
        ``Phi_0, Phi_1, Phi_0^2, Phi_0 Phi_1, Phi_1^2``.

        Parameters
        ----------
        ninputs : int
            Dimension of ``x``.
        order : int
            Highest total degree (>= 1); ``order=1`` equals
            :meth:`first_order`.
        a, beta, gamma : float, optional
            Sigmoid parameters (eq. 7).
        distinct : bool, optional
            If True, only products of distinct inputs (all exponents 1,
            ``|I_l| <= order``); otherwise powers are included.

        Examples
        --------
        >>> from nfblocks.blocks.regressors import SigmoidTerms
        >>> t = SigmoidTerms.products(2, 2)
        >>> t.index_sets, t.exponents
        (((0,), (1,), (0,), (0, 1), (1,)), ((1,), (1,), (2,), (1, 1), (2,)))
        >>> SigmoidTerms.products(10, 2).nterms   # 10 + 55
        65
        """
        ninputs = integer('ninputs', ninputs, minimum=1)
        order = integer('order', order, minimum=1)
        sets, exps = [], []
        for deg in range(1, order + 1):
            if distinct:
                combos = itertools.combinations(range(ninputs), deg)
            else:
                combos = itertools.combinations_with_replacement(
                    range(ninputs), deg)
            for c in combos:
                Il = sorted(set(c))
                sets.append(tuple(Il))
                exps.append(tuple(c.count(j) for j in Il))
        if not sets:
            raise ValueError(f"order={order} with distinct=True and "
                             f"ninputs={ninputs} defines no term")
        return cls(ninputs, sets, exps, a=a, beta=beta, gamma=gamma)

    # ------------------------------------------------------------- properties
    ninputs = property(lambda self: self._ninputs, doc="Dimension of x.")
    nterms = property(lambda self: len(self._index_sets),
                      doc="Number of terms L.")
    index_sets = property(lambda self: self._index_sets, doc="I_l per term.")
    exponents = property(lambda self: self._exponents, doc="d_j(l) per term.")
    exponent_matrix = property(lambda self: self._E,
                               doc="Dense exponents, (nterms, ninputs).")
    degrees = property(lambda self: self._degrees,
                       doc="Total degree of each term.")
    sigmoid = property(lambda self: (self._a, self._beta, self._gamma),
                       doc="(a, beta, gamma) of eq. (7).")
    is_first_order = property(lambda self: self._first,
                              doc="True if every term is one s(x_j).")

    @property
    def bound(self):
        """``sup_x |s_l(x)|`` per term, shape (nterms,).

        ``|s| < max(|a - gamma|, |gamma|)`` for ``beta`` of either sign, and
        each factor depends on a different input, so the supremum of a
        product is the product of the suprema (approached, not attained).
        """
        phimax = max(abs(self._a - self._gamma), abs(self._gamma))
        return phimax ** self._degrees.astype(float)

    # -------------------------------------------------------------- evaluation
    def _check_x(self, x):
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self._ninputs:
            raise ValueError(f"x must have last dimension ninputs="
                             f"{self._ninputs}, got shape {x.shape}")
        return x

    def _phi(self, x):
        sig = _logistic(self._beta * x)
        phi = self._a * sig - self._gamma
        dphi = (self._a * self._beta) * sig * (1.0 - sig)
        return phi, dphi

    def __call__(self, x):
        """Evaluate the terms.

        Parameters
        ----------
        x : array_like, shape (..., ninputs)

        Returns
        -------
        ndarray, shape (..., nterms)
        """
        x = self._check_x(x)
        sig = _logistic(self._beta * x)
        phi = self._a * sig - self._gamma
        if self._first:
            return phi[..., self._gather]
        return np.prod(phi[..., None, :] ** self._E, axis=-1)

    def kernel(self):
        """A check-free evaluator ``s(x)`` for one 1-D float ``x``.

        Vectorised numpy, the same arithmetic as :meth:`__call__` (bitwise
        equal results) without argument conversion, and without the gather
        when the terms are the inputs in order.  The estimator blocks'
        kernels use the loop-style :func:`sigmoid_terms` instead (same
        values to round-off).
        """
        hb, ha, gamma = 0.5 * self._beta, 0.5 * self._a, self._gamma
        tanh = np.tanh
        if self._first:
            gather = self._gather
            identity = bool(np.array_equal(gather,
                                           np.arange(self._ninputs)))

            def terms(x):
                s = hb * x                 # 0.5 (beta x), exact scaling
                tanh(s, out=s)
                s += 1.0
                s *= ha                    # a * (0.5 (1 + tanh))
                s -= gamma
                return s if identity else s[gather]
            return terms
        E = self._E

        def terms(x):
            s = hb * x
            tanh(s, out=s)
            s += 1.0
            s *= ha
            s -= gamma
            return np.prod(s[None, :] ** E, axis=-1)
        return terms

    def jacobian(self, x):
        """Analytic Jacobian ``d s_l / d x_j``.

        Parameters
        ----------
        x : array_like, shape (..., ninputs)

        Returns
        -------
        ndarray, shape (..., nterms, ninputs)

        Notes
        -----
        ``d s_l/d x_j = d_j(l) Phi_j^(d_j(l)-1) Phi_j' prod_{k != j}
        Phi_k^(d_k(l))``.  The product over ``k != j`` is formed from
        prefix and suffix cumulative products, so nothing is divided by a
        ``Phi_k`` that may be zero.
        """
        x = self._check_x(x)
        phi, dphi = self._phi(x)
        L, N = self._E.shape
        if self._first:
            out = np.zeros(x.shape[:-1] + (L, N))
            out[..., np.arange(L), self._gather] = dphi[..., self._gather]
            return out
        P = phi[..., None, :] ** self._E               # (..., L, N)
        ones = np.ones(P.shape[:-1] + (1,))
        left = np.cumprod(np.concatenate([ones, P[..., :-1]], axis=-1),
                          axis=-1)
        right = np.cumprod(np.concatenate([ones, P[..., :0:-1]], axis=-1),
                           axis=-1)[..., ::-1]
        own = self._E * phi[..., None, :] ** self._Em1 * dphi[..., None, :]
        return np.where(self._mask, own * left * right, 0.0)

    # ---------------------------------------------------------- immutability
    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __delattr__(self, name):
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __eq__(self, other):
        if not isinstance(other, SigmoidTerms):
            return NotImplemented
        return (self._ninputs == other._ninputs
                and self._index_sets == other._index_sets
                and self._exponents == other._exponents
                and self.sigmoid == other.sigmoid)

    def __hash__(self):
        return self._hash

    def __reduce__(self):
        return (_rebuild_terms, (self._ninputs, self._index_sets,
                                 self._exponents, self._a, self._beta,
                                 self._gamma))

    def __repr__(self):
        kind = 'first order' if self._first else \
            f'max degree {int(self._degrees.max())}'
        return (f"<SigmoidTerms ninputs={self._ninputs} "
                f"nterms={self.nterms} ({kind}), a={self._a}, "
                f"beta={self._beta}, gamma={self._gamma}>")


def _rebuild_terms(ninputs, sets, exps, a, beta, gamma):
    return SigmoidTerms(ninputs, sets, exps, a=a, beta=beta, gamma=gamma)


# --------------------------------------------------------------------------
# The loop-style kernel (numba-compatible) and its constants.

@_jitable(inline=True)
def sigmoid_terms(x, first, gather, ptr, idx, exp, ninputs, a, beta, gamma,
                  s):
    """Write the sigmoid terms ``s_l(x)`` (eqs. 6-8) into ``s``.

    The kernel behind every estimator block: loops over plain arrays, no
    Python objects, so numba compiles it inside the blocks' kernels (it is
    registered with ``numba.extending.register_jitable``: plain Python when
    called from Python).  Same values as :meth:`SigmoidTerms.__call__` to
    round-off.

    Parameters
    ----------
    x : ndarray of float, shape (>= ninputs,)
        The argument; only ``x[:ninputs]`` is read (so an estimator passes
        its whole input vector ``[x, r]``).
    first : int
        1 for first-order terms (``s_l = s(x[gather[l]])``, a gather), 0
        for products.
    gather : ndarray of int64, shape (nterms,)
        First order: the input of each term.
    ptr, idx, exp : ndarray of int64
        Products: term ``l`` is ``prod_q s(x[idx[q]]) ** exp[q]`` over
        ``q`` in ``ptr[l] .. ptr[l+1]-1`` (the index sets ``I_l`` and
        exponents ``d_j(l)`` of Definition 2, concatenated).
    ninputs : int
        Dimension of the terms' argument.
    a, beta, gamma : float
        The sigmoid of eq. (7).
    s : ndarray of float, shape (nterms,)
        Output.

    Notes
    -----
    ``s(x) = a / (1 + exp(-beta x)) - gamma`` is evaluated as written
    (``exp`` is faster than the ``tanh`` form of :func:`sigmoid`; the two
    agree to round-off), with ``a / (1 + exp(z))`` taken as 0 for ``z >=
    700`` (below ``a 1e-304``; no overflow).  Products compute each
    ``s(x_j)`` once (one scratch array of ``ninputs``); an exponent 0
    gives the factor 1.
    """
    nterms = s.shape[0]
    if first:
        for l in range(nterms):
            z = -beta * x[gather[l]]
            s[l] = (a / (1.0 + math.exp(z)) if z < 700.0 else 0.0) - gamma
        return
    phi = np.empty(ninputs)
    for j in range(ninputs):
        z = -beta * x[j]
        phi[j] = (a / (1.0 + math.exp(z)) if z < 700.0 else 0.0) - gamma
    for l in range(nterms):
        acc = 1.0
        for q in range(ptr[l], ptr[l + 1]):
            e = exp[q]
            if e == 1:
                acc *= phi[idx[q]]
            elif e > 1:
                acc *= phi[idx[q]] ** e
        s[l] = acc


def terms_constants(terms):
    """The data of :func:`sigmoid_terms` for ``terms``, as block constants.

    Returns
    -------
    dict
        ``terms_first`` (int 0/1), ``terms_gather``, ``terms_ptr``,
        ``terms_idx``, ``terms_exp`` (int64 arrays), ``terms_ninputs``
        (int), ``terms_a``, ``terms_beta``, ``terms_gamma`` (float): every
        value numba-typable.  :func:`terms_from_constants` inverts it.

    Examples
    --------
    >>> from nfblocks.blocks.regressors import SigmoidTerms, terms_constants
    >>> c = terms_constants(SigmoidTerms(3, [[0], [0, 2]], [[1], [2, 1]]))
    >>> c['terms_first'], c['terms_ptr'].tolist(), c['terms_idx'].tolist()
    (0, [0, 1, 3], [0, 0, 2])
    >>> c['terms_exp'].tolist()
    [1, 2, 1]
    """
    if not isinstance(terms, SigmoidTerms):
        raise TypeError(f"terms must be a SigmoidTerms, got {terms!r}")
    sets, exps = terms.index_sets, terms.exponents
    ptr = np.zeros(len(sets) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(Il) for Il in sets])
    idx = np.array([j for Il in sets for j in Il], dtype=np.int64)
    exp = np.array([d for dl in exps for d in dl], dtype=np.int64)
    if terms.is_first_order:
        gather = np.argmax(terms.exponent_matrix, axis=1).astype(np.int64)
    else:
        gather = np.zeros(len(sets), dtype=np.int64)
    a, beta, gamma = terms.sigmoid
    return {'terms_first': int(terms.is_first_order),
            'terms_gather': gather, 'terms_ptr': ptr, 'terms_idx': idx,
            'terms_exp': exp, 'terms_ninputs': int(terms.ninputs),
            'terms_a': float(a), 'terms_beta': float(beta),
            'terms_gamma': float(gamma)}


def terms_from_constants(constants):
    """The :class:`SigmoidTerms` described by :func:`terms_constants` data.

    Parameters
    ----------
    constants : mapping or named tuple
        With the ``terms_*`` entries (a block's ``constants`` dict or its
        kernel tuple ``p``).

    Returns
    -------
    SigmoidTerms
        Equal to the one the data was made from (cached: the same object
        for the same data).

    Examples
    --------
    >>> from nfblocks.blocks.regressors import (SigmoidTerms,
    ...     terms_constants, terms_from_constants)
    >>> t = SigmoidTerms.products(4, 2, a=0.6)
    >>> terms_from_constants(terms_constants(t)) == t
    True
    """
    get = constants.__getitem__ if hasattr(constants, 'keys') else \
        functools.partial(getattr, constants)
    ptr = np.asarray(get('terms_ptr'), dtype=np.int64)
    idx = np.asarray(get('terms_idx'), dtype=np.int64)
    exp = np.asarray(get('terms_exp'), dtype=np.int64)
    return _terms_cached(int(get('terms_ninputs')), ptr.tobytes(),
                         idx.tobytes(), exp.tobytes(),
                         float(get('terms_a')), float(get('terms_beta')),
                         float(get('terms_gamma')))


@functools.lru_cache(maxsize=64)
def _terms_cached(ninputs, ptr, idx, exp, a, beta, gamma):
    ptr = np.frombuffer(ptr, dtype=np.int64)
    idx = np.frombuffer(idx, dtype=np.int64).tolist()
    exp = np.frombuffer(exp, dtype=np.int64).tolist()
    sets = [idx[ptr[l]:ptr[l + 1]] for l in range(len(ptr) - 1)]
    exps = [exp[ptr[l]:ptr[l + 1]] for l in range(len(ptr) - 1)]
    return SigmoidTerms(ninputs, sets, exps, a=a, beta=beta, gamma=gamma)


def _terms_values(x, p):
    """``s(x)`` via :func:`sigmoid_terms` with the ``terms_*`` fields of a
    kernel tuple ``p`` (a fresh array; for the Python-side helpers)."""
    s = np.empty(p.terms_gather.shape[0])
    sigmoid_terms(x, p.terms_first, p.terms_gather, p.terms_ptr, p.terms_idx,
                  p.terms_exp, p.terms_ninputs, p.terms_a, p.terms_beta,
                  p.terms_gamma, s)
    return s


# --------------------------------------------------------------------------
# Private helpers shared by the estimator factories (nfn.py, nn.py).

def _estimator_ports(model, name, inputs, outputs, W0):
    """(input names, output names, initial weights) of an estimator block
    over ``model`` (the NFN and NN share their ports: x[k], r[i] -> fhat[i]).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    n, nx = model.n, model.nx
    in_names = _signal_names(
        'inputs', inputs,
        [f'x[{k}]' for k in range(nx)] + [f'r[{i}]' for i in range(n)])
    out_names = _signal_names('outputs', outputs,
                              [f'fhat[{i}]' for i in range(n)])
    return in_names, out_names, _initial_weights(W0, model.shape)


def _signal_names(kind, value, default):
    """Validate a user override of a block's port names."""
    if value is None:
        return list(default)
    if isinstance(value, str) or not hasattr(value, '__iter__'):
        raise ValueError(f"{kind} must be a list of {len(default)} signal "
                         f"names, got {value!r}")
    value = list(value)
    if len(value) != len(default) or not all(
            isinstance(v, str) for v in value):
        raise ValueError(f"{kind} must be a list of {len(default)} signal "
                         f"names (strings), got {value!r}")
    if len(set(value)) != len(value):
        raise ValueError(f"{kind} must not repeat a name, got {value!r}")
    return value


def _gains(name, value, n):
    """A positive gain given as a scalar or one value per joint -> (n,),
    read-only."""
    arr = vector(name, value, n, positive=True)
    arr.flags.writeable = False
    return arr


def _initial_weights(value, shape, name='W0'):
    """Validate initial weights (given shaped or flat) -> flat float copy."""
    size = int(np.prod(shape))
    if value is None:
        return np.zeros(size)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of shape {shape} or "
                         f"({size},), got {value!r}") from None
    if arr.shape not in (tuple(shape), (size,)):
        raise ValueError(f"{name} must be an array of shape {shape} or "
                         f"({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr.reshape(size)


def _default_terms(terms, sigmoid, ninputs, default_sigmoid):
    """The estimators' ``terms``/``sigmoid`` arguments -> a SigmoidTerms.

    ``terms=None`` means first-order terms over ``ninputs`` inputs with
    ``sigmoid`` (a, beta, gamma), default ``default_sigmoid``; an explicit
    ``terms`` excludes ``sigmoid``.
    """
    if terms is None:
        if sigmoid is None:
            sigmoid = default_sigmoid
        if (isinstance(sigmoid, (str, bytes))
                or not hasattr(sigmoid, '__len__') or len(sigmoid) != 3):
            raise ValueError("sigmoid must be a tuple (a, beta, gamma), "
                             f"got {sigmoid!r}")
        return SigmoidTerms.first_order(ninputs, *sigmoid)
    if sigmoid is not None:
        raise ValueError("sigmoid applies to the default terms only; "
                         f"got both terms and sigmoid={sigmoid!r}")
    if not isinstance(terms, SigmoidTerms):
        raise ValueError(f"terms must be a SigmoidTerms, got {terms!r}")
    if terms.ninputs != ninputs:
        raise ValueError(f"terms must act on the 5n = {ninputs} inputs of "
                         f"eq. (17), got terms.ninputs={terms.ninputs}")
    return terms
