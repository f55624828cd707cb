"""The plan driver: one compiled program that evaluates any loop's plan.

:mod:`nfblocks.engine.plan` loads a copy of this file from the nfblocks
cache folder (named by a hash of its content and the versions), so that
numba compiles it once for every environment of the same versions; it is
not imported under its package name.

Data
----
``a`` (float64): header, workspace, float data, input grid (see
:mod:`nfblocks.engine.plan`); ``a[5]`` holds the address of the integer
data ``I`` (int64) and ``a[6]`` its length, ``a[7]`` the length of ``a``.
``I`` starts with: rhs program offset, output program offset, number of
states, number of external inputs, offset of the external input in ``a``,
offset of the input grid in ``a``.

A program is ``I[p]`` (its length) followed by operations:

``1, space, dst, n, (src, gain) * n``
    ``target[dst] = sum(gain * source[src])``: ``target`` is ``a``
    (space 0) or the program's output array ``T`` (space 1); a source
    ``src >= 0`` is ``a[src]``, ``src < 0`` is ``x[-src - 1]``; ``gain``
    is an offset into ``a``, or -1 for 1.0.
``2, entry, xs, uoff, space, yoff, d``
    call the block entry at address ``entry`` with ``x + xs``,
    ``a + uoff``, ``target + yoff`` and descriptor ``d``; a nonzero status
    (the kernel raised) ends the program with that status.
"""

import numba as _numba
import numpy as _np
from math import nan as _nan
from numba import carray as _carray

from nfblocks.engine.kernelcode import call_entry as _call, \
    int_array_at as _iat

_RHS_SIG = _numba.types.void(_numba.types.CPointer(_numba.types.float64),
                             _numba.types.float64,
                             _numba.types.CPointer(_numba.types.float64),
                             _numba.types.CPointer(_numba.types.float64))
_opts = dict(cache=True, nogil=True)


@_numba.njit(**_opts)
def ints(a):
    """The integer data ``I`` of the plan whose float data is ``a``."""
    return _iat(int(a[5]), int(a[6]))


@_numba.njit(**_opts)
def run(I, p, t, x, a, T):
    """Execute the program at ``I[p]``; 0, or the status of the entry that
    failed."""
    xa = x.ctypes.data
    aa = a.ctypes.data
    ta = T.ctypes.data
    ia = I.ctypes.data
    k = p + 1
    end = p + 1 + I[p]
    while k < end:
        if I[k] == 1:
            space = I[k + 1]
            dst = I[k + 2]
            n = I[k + 3]
            k += 4
            s = 0.0
            for _ in range(n):
                src = I[k]
                g = I[k + 1]
                k += 2
                v = a[src] if src >= 0 else x[-src - 1]
                s += v if g < 0 else a[g] * v
            if space == 0:
                a[dst] = s
            else:
                T[dst] = s
        else:
            base = aa if I[k + 4] == 0 else ta
            st = _call(I[k + 1], t, xa + 8 * I[k + 2], aa + 8 * I[k + 3],
                       base + 8 * I[k + 5], aa, ia, I[k + 6])
            if st != 0:
                return st
            k += 7
    return 0


@_numba.njit(**_opts)
def interp(t, a, I):
    """The external input at ``t`` into its place in ``a`` (linear in the
    grid, held before and after it)."""
    nu = I[3]
    U = I[4]
    G = I[5]
    nt = int(a[2])
    if nt == 1:
        for i in range(nu):
            a[U + i] = a[G + 1 + i]
        return
    lo, hi = 0, nt
    while lo < hi:
        mid = (lo + hi) // 2
        if a[G + mid] < t:
            lo = mid + 1
        else:
            hi = mid
    idx = min(max(lo, 1), nt - 1)
    t0 = a[G + idx - 1]
    w = (t - t0) / (a[G + idx] - t0)
    for i in range(nu):
        k = G + nt * (1 + i) + idx
        a[U + i] = a[k - 1] * (1 - w) + a[k] * w


@_numba.cfunc(_RHS_SIG, **_opts)
def rhs(dy_p, t, y_p, a_p):
    """CyRK's right-hand side: counts the evaluation, caps ``t`` at
    ``a[1]``, interpolates the inputs and runs the rhs program; a kernel
    that raised sets the flag ``a[3]`` (and its time ``a[4]``) and makes
    the derivative NaN."""
    a = _carray(a_p, (int(a_p[7]),))
    I = ints(a)
    a[0] += 1.0
    if t > a[1]:
        t = a[1]
    nx = I[2]
    dy = _carray(dy_p, (nx,))
    x = _carray(y_p, (nx,))
    if I[3]:
        interp(t, a, I)
    if run(I, I[0], t, x, a, dy) != 0:
        if a[3] == 0.0:
            a[3] = 1.0
            a[4] = t
        for i in range(nx):
            dy[i] = _nan


@_numba.njit(**_opts)
def _set_u(a, I, u):
    for i in range(I[3]):
        a[I[4] + i] = u[i]


@_numba.njit(**_opts)
def rhs_impl(dy, t, x, a, u):
    """The state derivative at ``(t, x, u)`` into ``dy``; the status."""
    I = ints(a)
    _set_u(a, I, u)
    return run(I, I[0], t, x, a, dy)


@_numba.njit(**_opts)
def out_impl(t, x, u, a, y):
    """The system outputs at ``(t, x, u)`` into ``y``; the status."""
    I = ints(a)
    _set_u(a, I, u)
    return run(I, I[1], t, x, a, y)


@_numba.njit(**_opts)
def outputs_all(times, X, U, a, Y):
    """The system outputs at each column of ``X``, ``U``; the status."""
    I = ints(a)
    nx = X.shape[0]
    nu = U.shape[0]
    ny = Y.shape[0]
    xb = _np.empty(nx)
    ub = _np.empty(nu)
    yb = _np.empty(ny)
    for k in range(times.size):
        for i in range(nx):
            xb[i] = X[i, k]
        for i in range(nu):
            ub[i] = U[i, k]
        _set_u(a, I, ub)
        st = run(I, I[1], times[k], xb, a, yb)
        if st != 0:
            return st
        for i in range(ny):
            Y[i, k] = yb[i]
    return 0
