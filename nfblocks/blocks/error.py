"""Filtered tracking error and the NFN input vector (eqs. 12–17)."""

from __future__ import annotations

import numpy as np

import math

from ._block import Block, param
from ._util import GainConvert, gain_matrix, names, signals
from .._checks import integer

__all__ = ['filtered_error']


def filtered_error(Lambda=5.0, n=2, *, name='error', inputs=None,
                   outputs=None):
    """Tracking errors, filtered error ``r`` and the estimator input ``x``.

    Parameters
    ----------
    Lambda : float, array_like or (n, n) array, optional
        The filter gain of eq. 14, symmetric positive definite (a scalar
        means ``Lambda * I``, a vector a diagonal).  Default 5 (section 6).
    n : int, optional
        Number of joints (default 2).
    name : str, optional
        System name (default ``'error'``).
    inputs, outputs : list of str, optional
        Override the default signal names.

    Returns
    -------
    sys : nfblocks.Block
        A static block.

    Notes
    -----
    =======  =========================================  =================
    kind     names                                      equation
    =======  =========================================  =================
    inputs   ``q[i]``, ``dq[i]``                        plant outputs
    inputs   ``qd[i]``, ``dqd[i]``, ``ddqd[i]``         reference
    outputs  ``e[i] = qd - q``, ``de[i] = dqd - dq``    (12), (13)
    outputs  ``r[i] = de + Lambda e``                   (14)
    outputs  ``x[k]``, k < 5n:                          (17)
             ``[z1, z2, sin q, cos q, dq]`` with
             ``z1 = ddqd + Lambda de``,
             ``z2 = dqd + Lambda e``
    =======  =========================================  =================

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> err = nfb.filtered_error(Lambda=5.0)
    >>> y = err.output(0, [], [0.1, 0, 0, 0,  0.3, 0, 0, 0,  0, 0])
    >>> y[:6].round(12).tolist()   # e, de, r
    [0.2, 0.0, 0.0, 0.0, 1.0, 0.0]
    """
    n = integer('n', n, minimum=1)
    L = gain_matrix(Lambda, n, 'Lambda', positive_definite=True)
    default_in = (signals('q', n) + signals('dq', n) + signals('qd', n)
                  + signals('dqd', n) + signals('ddqd', n))
    default_out = (signals('e', n) + signals('de', n) + signals('r', n)
                   + signals('x', 5 * n))
    return Block(
        None, _error_output,
        inputs=names(inputs, default_in, 'input', 'inputs'),
        outputs=names(outputs, default_out, 'output', 'outputs'),
        params={'Lambda': param(L, GainConvert('Lambda', n,
                                               positive_definite=True),
                                'filter gain of eq. (14), (n, n)')},
        feedthrough=_error_feedthrough(n), jacobian=_error_jacobian,
        name=name, doc={'summary': 'tracking errors, filtered error r and '
                        'the estimator input x', 'equations': '(12)-(17)'})


def _error_output(t, x, u, p, y):
    n = u.size // 5
    L = p.Lambda
    for i in range(n):
        e = u[2 * n + i] - u[i]
        de = u[3 * n + i] - u[n + i]
        Le = 0.0
        Lde = 0.0
        for j in range(n):
            Le += L[i, j] * (u[2 * n + j] - u[j])
            Lde += L[i, j] * (u[3 * n + j] - u[n + j])
        y[i] = e
        y[n + i] = de
        y[2 * n + i] = de + Le                      # r, eq. (14)
        y[3 * n + i] = u[4 * n + i] + Lde           # z1 = ddqd + L de
        y[4 * n + i] = u[3 * n + i] + Le            # z2 = dqd + L e
        y[5 * n + i] = math.sin(u[i])
        y[6 * n + i] = math.cos(u[i])
        y[7 * n + i] = u[n + i]


def _error_linear_part(n, L):
    """The outputs' derivative except the sin q / cos q rows' q columns.

    Rows e, de, r, z1, z2, sin q, cos q, dq; columns q, dq, qd, dqd, ddqd::

        e  = [-I,  0,  I,  0,  0]       z1 = [ 0, -L,  0,  L,  I]
        de = [ 0, -I,  0,  I,  0]       z2 = [-L,  0,  L,  I,  0]
        r  = [-L, -I,  L,  I,  0]       dq = [ 0,  I,  0,  0,  0]
    """
    D = np.zeros((8 * n, 5 * n))
    I = np.eye(n)

    def put(row, col, value):
        D[row * n:(row + 1) * n, col * n:(col + 1) * n] = value
    put(0, 0, -I), put(0, 2, I)
    put(1, 1, -I), put(1, 3, I)
    put(2, 0, -L), put(2, 1, -I), put(2, 2, L), put(2, 3, I)
    put(3, 1, -L), put(3, 3, L), put(3, 4, I)
    put(4, 0, -L), put(4, 2, L), put(4, 3, I)
    put(7, 1, I)
    return D


def _error_jacobian(t, x, u, p):
    n = u.size // 5
    D = _error_linear_part(n, p.Lambda)
    q = u[:n]
    D[5 * n:6 * n, :n] = np.diag(np.cos(q))
    D[6 * n:7 * n, :n] = -np.diag(np.sin(q))
    return (np.zeros((0, 0)), np.zeros((0, 5 * n)),
            np.zeros((8 * n, 0)), D)


def _error_feedthrough(n):
    # any Lambda (a run-time param) couples every joint: the pattern of a
    # full Lambda, plus sin q and cos q on their own joint
    ft = _error_linear_part(n, np.ones((n, n))) != 0
    ft[5 * n:7 * n, :n] = np.eye(n, dtype=bool)[[*range(n)] * 2]
    return ft
