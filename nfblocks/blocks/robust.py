"""Robustifying terms ``v(t)`` of the control law (eq. 18, 21).

The control law is ``tau = f_hat + Kv r - v``.  **Reading:**
section 6.2 writes ``v(t) = 300 e(t)``; with the minus sign of (18) that
would push against the error, so every term here has the *restoring* sign:
the gain is given positive and the block outputs ``v = -gain * (...)``, so
that ``-v`` adds ``gain * e`` (or ``gain * tanh(r / width)``, ...) to tau.
"""

from __future__ import annotations

import numpy as np

import math

from ._block import Block, param
from .._checks import integer, real, vector
from ._util import (GainConvert, ScalarConvert, VectorConvert, gain_matrix,
                    names, signals)

__all__ = ['robust_term']

_KINDS = ('linear', 'tanh', 'sign')


def robust_term(kind='linear', gain=300.0, n=2, *, width=0.05,
                name='robust', inputs=None, outputs=None):
    """Robustifying term block, output ``v[i]``.

    Parameters
    ----------
    kind : {'linear', 'tanh', 'sign'}, optional
        ``'linear'``: ``v = -gain @ e`` (the paper's ``300 e``, section
        6.2; input ``e[i]``).  ``'tanh'``: ``v = -gain * tanh(r / width)``
        (a smooth sliding-mode term on the filtered error; input ``r[i]``).
        ``'sign'``: ``v = -gain * sign(r)`` (discontinuous; expect small
        solver steps and chattering; input ``r[i]``).
    gain : float, array_like or (n, n) array, optional
        Positive gain (matrix allowed for ``'linear'``, scalar or per joint
        for the others).  Default 300 (section 6.2).
    n : int, optional
        Number of joints (default 2).
    width : float, optional
        Boundary-layer width of ``'tanh'`` (same unit as r), > 0.
    name : str, optional
        System name (default ``'robust'``).
    inputs, outputs : list of str, optional
        Override the signal names.

    Returns
    -------
    sys : nfblocks.Block
        A static block.  For no robustifying term at all, leave it out of
        :func:`~nfblocks.closed_loop` (``robust=None``).

    Notes
    -----
    ======  ===========================  ============================
    kind    input                        output ``v[i]``
    ======  ===========================  ============================
    linear  ``e[i]`` (eq. 12)            ``-(gain @ e)_i``
    tanh    ``r[i]`` (eq. 14)            ``-gain_i tanh(r_i / width)``
    sign    ``r[i]`` (eq. 14)            ``-gain_i sign(r_i)``
    ======  ===========================  ============================

    Examples
    --------
    >>> import nfblocks as nfb
    >>> v = nfb.robust_term('linear', 300.0)
    >>> v.output(0, [], [0.01, -0.02]).tolist()
    [-3.0, 6.0]
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    n = integer('n', n, minimum=1)
    if kind == 'linear':
        K = gain_matrix(gain, n, 'gain')
        if np.any(np.linalg.eigvals(0.5 * (K + K.T)).real < 0):
            raise ValueError(
                f"gain must be positive (semi)definite, got {gain!r}")
        k = None
    else:
        k = vector('gain', gain, n, nonnegative=True)
        K = np.diag(k)
    width = real('width', width, positive=True)

    src = 'e' if kind == 'linear' else 'r'
    if kind == 'linear':
        gain_param = param(K, GainConvert('robust_gain', n),
                           'gain of v = -gain @ e, (n, n), positive '
                           'semidefinite')
    else:
        gain_param = param(k, VectorConvert('robust_gain', n,
                                            nonnegative=True),
                           'per-joint gain k_i >= 0')
    return Block(
        None, _OUTPUTS[_KINDS.index(kind)],
        inputs=names(inputs, signals(src, n), 'input', 'inputs'),
        outputs=names(outputs, signals('v', n), 'output', 'outputs'),
        params={'robust_gain': gain_param,
                'robust_width': param(width, ScalarConvert(
                    'robust_width', positive=True),
                    "boundary layer of 'tanh' (unit of r)")},
        constants={'kind': _KINDS.index(kind)},
        feedthrough=np.eye(n, dtype=bool) if kind != 'linear' else True,
        jacobian=_robust_jacobian, name=name,
        doc={'summary': f'robustifying term, kind {kind!r}',
             'equations': '(18), (21); v = -gain e with the restoring sign'})


def _robust_linear_output(t, x, u, p, y):
    n = y.size                           # v = -K e
    K = p.robust_gain
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += K[i, j] * u[j]
        y[i] = -acc


def _robust_tanh_output(t, x, u, p, y):
    for i in range(y.size):              # v = -k tanh(r / width)
        y[i] = -p.robust_gain[i] * math.tanh(u[i] / p.robust_width)


def _robust_sign_output(t, x, u, p, y):
    for i in range(y.size):              # v = -k sign(r)
        r = u[i]
        y[i] = -p.robust_gain[i] * (1.0 if r > 0 else
                                    (-1.0 if r < 0 else 0.0))


_OUTPUTS = (_robust_linear_output, _robust_tanh_output, _robust_sign_output)


def _robust_jacobian(t, x, u, p):
    n = u.size
    if p.kind == 0:
        D = -np.asarray(p.robust_gain)
    elif p.kind == 1:
        w = p.robust_width
        D = np.diag(-p.robust_gain / w / np.cosh(u / w) ** 2)
    else:
        # derivative of sign is zero away from 0 (undefined at 0)
        D = np.zeros((n, n))
    return (np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), D)
