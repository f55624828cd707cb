"""Robustifying terms ``v(t)`` of the control law (eq. 18, 21).

The control law is ``tau = f_hat + Kv r - v``.  **Reading (SPEC §3):**
section 6.2 writes ``v(t) = 300 e(t)``; with the minus sign of (18) that
would push against the error, so every term here has the *restoring* sign:
the gain is given positive and the block outputs ``v = -gain * (...)``, so
that ``-v`` adds ``gain * e`` (or ``gain * tanh(r / width)``, ...) to tau.
"""

from __future__ import annotations

import numpy as np

from ._util import _floats, gain_matrix, make_block, names, signals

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
    sys : control.NonlinearIOSystem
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
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if kind == 'linear':
        K = gain_matrix(gain, n, 'gain')
        if np.any(np.linalg.eigvals(0.5 * (K + K.T)).real < 0):
            raise ValueError(
                f"gain must be positive (semi)definite, got {gain!r}")
        k = None
    else:
        k = _floats(gain, 'gain')
        if k.ndim == 0:
            k = np.full(n, float(k))
        if k.shape != (n,) or not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(
                f"gain must be a scalar or {n} non-negative values for kind "
                f"{kind!r}, got {gain!r}")
        K = np.diag(k)
    width = float(_floats(width, 'width')) if np.ndim(width) == 0 else None
    if width is None or not width > 0:
        raise ValueError(f"width must be > 0, got {width!r}")

    if kind == 'linear':
        diag = np.allclose(K, np.diag(np.diag(K)))
        kd = np.diag(K).copy()

        def outfcn(t, x, u, params=None):
            return -(kd * u) if diag else -(K @ u)

        def dvdu(u):
            return -K
    elif kind == 'tanh':
        def outfcn(t, x, u, params=None):
            return -k * np.tanh(u / width)

        def dvdu(u):
            return np.diag(-k / width / np.cosh(u / width) ** 2)
    else:
        def outfcn(t, x, u, params=None):
            return -k * np.sign(u)

        def dvdu(u):
            # derivative of sign is zero away from 0 (and undefined at 0)
            return np.zeros((n, n))

    def jacobian(t, x, u):
        return (np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)),
                dvdu(np.asarray(u, dtype=float)))

    src = 'e' if kind == 'linear' else 'r'
    return make_block(
        None, outfcn, inputs=names(inputs, signals(src, n), 'input', 'inputs'),
        outputs=names(outputs, signals('v', n), 'output', 'outputs'),
        states=0, name=name, jacobian=jacobian, feedthrough=True, kind=kind,
        gain=K, width=width)
