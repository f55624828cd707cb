"""Small shared helpers for the block factories (not public API)."""

from __future__ import annotations

import numpy as np
import control as ct

from .._checks import floats, real, vector

__all__ = ['signals', 'names', 'gain_matrix', 'make_block', 'kernel_tuple']


def signals(base, n):
    """``['base[0]', ..., 'base[n-1]']``."""
    return [f'{base}[{i}]' for i in range(n)]


def names(given, default, what, argname):
    """Validate a user-given list of signal names against the default's size.

    ``given`` may be None (use ``default``) or a sequence of strings of the
    same length as ``default``.
    """
    if given is None:
        return list(default)
    if isinstance(given, str):
        given = [given]
    given = list(given)
    if len(given) != len(default) or not all(
            isinstance(s, str) for s in given):
        raise ValueError(
            f"{argname} must be a list of {len(default)} {what} names (the "
            f"default is {default}), got {given!r}")
    return given


def gain_matrix(value, n, argname, *, positive_definite=False,
                symmetric=False):
    """Turn a scalar, a vector (diagonal) or a matrix into an (n, n) array.

    Raises ValueError naming ``argname`` for wrong sizes, non-finite
    entries, or (when asked) a matrix that is not symmetric positive
    definite.
    """
    arr = floats(argname, value)
    if arr.ndim == 0:
        mat = float(arr) * np.eye(n)
    elif arr.ndim == 1:
        if arr.shape != (n,):
            raise ValueError(
                f"{argname} must be a scalar, a vector of {n} diagonal "
                f"entries or an ({n}, {n}) matrix, got shape {arr.shape}")
        mat = np.diag(arr)
    elif arr.shape == (n, n):
        mat = arr.copy()
    else:
        raise ValueError(
            f"{argname} must be a scalar, a vector of {n} diagonal entries "
            f"or an ({n}, {n}) matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(mat)):
        raise ValueError(f"{argname} must be finite, got {value!r}")
    if positive_definite or symmetric:
        if not np.allclose(mat, mat.T, rtol=1e-12, atol=1e-12):
            raise ValueError(f"{argname} must be symmetric, got {value!r}")
    if positive_definite:
        eig = np.linalg.eigvalsh(0.5 * (mat + mat.T))
        if eig.min() <= 0:
            raise ValueError(
                f"{argname} must be positive definite, got {value!r} "
                f"(smallest eigenvalue {eig.min():.3g})")
    mat.setflags(write=False)
    return mat


def make_block(updfcn, outfcn, *, inputs, outputs, states, name,
               jacobian=None, feedthrough=None, **attrs):
    """Build a NonlinearIOSystem and attach the nfblocks extras.

    ``jacobian(t, x, u) -> (A, B, C, D)`` is the block's analytic
    linearisation; ``feedthrough`` is a boolean (noutputs, ninputs) matrix
    saying which outputs depend directly on which inputs (used by the fast
    scheduled evaluator to order the blocks).  Other keyword arguments are
    stored as attributes (for instance ``x0`` or ``breakpoints``).
    """
    if updfcn is None:
        states = None       # python-control: a static block has no states
    sys = ct.nlsys(updfcn, outfcn, inputs=inputs, outputs=outputs,
                   states=states, name=name)
    if jacobian is not None:
        sys.jacobian = jacobian
    if feedthrough is not None:
        ft = np.asarray(feedthrough, dtype=bool)
        if ft.ndim == 0:
            ft = np.full((sys.noutputs, sys.ninputs), bool(ft))
        sys.feedthrough = ft
    for key, value in attrs.items():
        setattr(sys, key, value)
    return sys


def kernel_tuple(block, params=None):
    """The named tuple ``p`` the kernels of ``block`` read for ``params``:
    its current one, ``block.p``, when None."""
    return block.p if params is None else block.param_tuple(params)


def central_difference(fun, x, step=None, nrows=None):
    """Central-difference Jacobian of ``fun`` at ``x`` (columns per entry).

    Step ``h_j = step * max(1, |x_j|)`` with ``step = eps**(1/3)`` by
    default (error about ``eps**(2/3)`` relative for smooth ``fun``).
    ``nrows``, the size of ``fun``'s value, saves one evaluation.
    """
    x = np.asarray(x, dtype=float)
    if step is None:
        step = np.finfo(float).eps ** (1 / 3)
    if nrows is None:
        nrows = np.asarray(fun(x), dtype=float).size
    J = np.empty((nrows, x.size))
    for j in range(x.size):
        h = step * max(1.0, abs(x[j]))
        xp = x.copy()
        xm = x.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (np.asarray(fun(xp)) - np.asarray(fun(xm))) / (2 * h)
    return J


class GainConvert:
    """Param conversion for an (n, n) gain: a scalar means ``s I``, a vector
    the diagonal, a matrix itself (see :func:`gain_matrix`).  A class, so
    the blocks that use it pickle."""

    __slots__ = ('name', 'n', 'positive_definite', 'symmetric')

    def __init__(self, name, n, *, positive_definite=False, symmetric=False):
        self.name, self.n = name, int(n)
        self.positive_definite = bool(positive_definite)
        self.symmetric = bool(symmetric)

    def __call__(self, value):
        mat = np.array(gain_matrix(value, self.n, self.name,
                                   positive_definite=self.positive_definite,
                                   symmetric=self.symmetric))
        return np.ascontiguousarray(mat)

    def __getstate__(self):
        return (self.name, self.n, self.positive_definite, self.symmetric)

    def __setstate__(self, state):
        (self.name, self.n, self.positive_definite, self.symmetric) = state


class VectorConvert:
    """Param conversion for a per-joint vector: a scalar is broadcast to
    ``n`` entries; optional lower bound (``positive``: > 0,
    ``nonnegative``: >= 0); ``allow_inf``: ``+inf`` entries accepted (an
    unlimited joint), NaN still refused."""

    __slots__ = ('name', 'n', 'positive', 'nonnegative', 'allow_inf')

    def __init__(self, name, n, *, positive=False, nonnegative=False,
                 allow_inf=False):
        self.name, self.n = name, int(n)
        self.positive, self.nonnegative = bool(positive), bool(nonnegative)
        self.allow_inf = bool(allow_inf)

    def __call__(self, value):
        arr = vector(self.name, value, self.n, positive=self.positive,
                     nonnegative=self.nonnegative, finite=not self.allow_inf,
                     what='numbers (inf: unlimited)' if self.allow_inf
                     else 'numbers')
        return np.ascontiguousarray(arr, dtype=float)

    def __getstate__(self):
        return (self.name, self.n, self.positive, self.nonnegative,
                self.allow_inf)

    def __setstate__(self, state):
        if len(state) == 4:                # pickled before allow_inf
            state = state + (False,)
        (self.name, self.n, self.positive, self.nonnegative,
         self.allow_inf) = state


class ScalarConvert:
    """Param conversion for one real number with an optional bound."""

    __slots__ = ('name', 'positive', 'nonnegative')

    def __init__(self, name, *, positive=False, nonnegative=False):
        self.name = name
        self.positive, self.nonnegative = bool(positive), bool(nonnegative)

    def __call__(self, value):
        return real(self.name, value, positive=self.positive,
                    nonnegative=self.nonnegative)

    def __getstate__(self):
        return (self.name, self.positive, self.nonnegative)

    def __setstate__(self, state):
        (self.name, self.positive, self.nonnegative) = state
