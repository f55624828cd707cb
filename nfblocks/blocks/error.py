"""Filtered tracking error and the NFN input vector (SPEC §2, eqs. 12–17)."""

from __future__ import annotations

import numpy as np

from ._util import gain_matrix, make_block, names, signals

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
    sys : control.NonlinearIOSystem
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
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    L = gain_matrix(Lambda, n, 'Lambda', positive_definite=True)

    def outfcn(t, x, u, params=None):
        # every output but sin q, cos q is linear in u: one matmul with the
        # constant D0 (built below; its sin/cos rows are zero), then the
        # two trigonometric rows
        y = D0 @ u
        q = u[:n]
        y[5 * n:6 * n] = np.sin(q)
        y[6 * n:7 * n] = np.cos(q)
        return y

    I = np.eye(n)
    Z = np.zeros((n, n))
    # Constant part of D (everything but the sin/cos rows' q columns)
    D0 = np.block([
        [-I, Z, I, Z, Z],            # e
        [Z, -I, Z, I, Z],            # de
        [-L, -I, L, I, Z],           # r
        [Z, -L, Z, L, I],            # z1
        [-L, Z, L, I, Z],            # z2
        [Z, Z, Z, Z, Z],             # sin q
        [Z, Z, Z, Z, Z],             # cos q
        [Z, I, Z, Z, Z],             # dq
    ])

    def jacobian(t, x, u):
        D = D0.copy()
        q = u[:n]
        D[5 * n:6 * n, :n] = np.diag(np.cos(q))
        D[6 * n:7 * n, :n] = -np.diag(np.sin(q))
        return (np.zeros((0, 0)), np.zeros((0, 5 * n)),
                np.zeros((8 * n, 0)), D)

    default_in = (signals('q', n) + signals('dq', n) + signals('qd', n)
                  + signals('dqd', n) + signals('ddqd', n))
    default_out = (signals('e', n) + signals('de', n) + signals('r', n)
                   + signals('x', 5 * n))
    feedthrough = D0 != 0
    feedthrough[5 * n:7 * n, :n] = np.eye(n, dtype=bool)[[*range(n)] * 2]
    return make_block(
        None, outfcn, inputs=names(inputs, default_in, 'input', 'inputs'),
        outputs=names(outputs, default_out, 'output', 'outputs'), states=0,
        name=name, jacobian=jacobian, feedthrough=feedthrough, Lambda=L)
