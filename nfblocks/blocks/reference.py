"""Reference trajectory sources: outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]``.

All three factories return a static block (no states, no inputs) whose
outputs depend on time only.
"""

from __future__ import annotations

import math

import numpy as np

from ._block import Block, param
from ._util import VectorConvert, _floats, names, signals

__all__ = ['sinusoid_reference', 'quintic_reference', 'function_reference']


def _outputs(outputs, n):
    return names(outputs, signals('qd', n) + signals('dqd', n)
                 + signals('ddqd', n), 'output', 'outputs')


def _source(output, n, name, outputs, *, params=None, constants=None,
            breakpoints=(), doc=None):
    return Block(None, output, inputs=0, outputs=_outputs(outputs, n),
                 params=params, constants=constants, feedthrough=False,
                 breakpoints=breakpoints, name=name,
                 doc=doc)


def _sinusoid_output(t, x, u, p, y):
    n = p.qd_amplitude.size
    for j in range(n):
        ph = p.qd_omega[j] * t + p.qd_phase[j]
        s = math.sin(ph)
        A, w = p.qd_amplitude[j], p.qd_omega[j]
        y[j] = A * s + p.qd_offset[j]
        y[n + j] = A * w * math.cos(ph)
        y[2 * n + j] = -A * w * w * s


def _quintic_output(t, x, u, p, y):
    n = p.q0.size
    T = p.tf - p.t0
    s = min(max((t - p.t0) / T, 0.0), 1.0)
    s2 = s * s
    s3 = s2 * s
    pos = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
    vel = (30 * s2 - 60 * s3 + 30 * s3 * s) / T
    acc = (60 * s - 180 * s2 + 120 * s3) / (T * T)
    for j in range(n):
        d = p.qf[j] - p.q0[j]
        y[j] = p.q0[j] + d * pos
        y[n + j] = d * vel
        y[2 * n + j] = d * acc


def _function_output(t, x, u, p, y):
    y[:] = p.fun(t)


def sinusoid_reference(amplitude=1.0, omega=1.0, phase=None,
                       offset=0.0, *, n=None, name='reference',
                       outputs=None):
    """Sinusoidal reference ``qd_i = A_i sin(omega_i t + phase_i) + c_i``.

    The defaults give the paper's ``q_d(t) = [sin t, cos t]`` (section 6).

    Parameters
    ----------
    amplitude, omega, phase, offset : float or array_like
        Amplitudes (rad), angular frequencies (rad/s), phases (rad) and
        offsets (rad), per joint or one for all.  The default phase is 0 on
        even and pi/2 on odd joints (``sin t``, ``cos t``, ``sin t``, ...).
    n : int, optional
        Number of joints; inferred from the array arguments (default 2).
    name : str, optional
        System name (default ``'reference'``).
    outputs : list of str, optional
        Override the output names.

    Returns
    -------
    sys : nfblocks.Block
        Outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]`` (rad, rad/s, rad/s^2).

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> ref = nfb.sinusoid_reference()
    >>> np.allclose(ref.output(np.pi / 2, [], []), [1, 0, 0, -1, -1, 0])
    True
    """
    if n is not None and (not isinstance(n, (int, np.integer)) or n < 1):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if n is None:
        sizes = {np.size(a) for a in (amplitude, omega, phase, offset)
                 if a is not None and np.ndim(a) > 0}
        if len(sizes) > 1:
            raise ValueError(
                f"amplitude, omega, phase and offset have different lengths "
                f"{sorted(sizes)}")
        n = sizes.pop() if sizes else 2
    if phase is None:           # sin t on even joints, cos t on odd ones
        phase = np.pi / 2 * (np.arange(n) % 2)
    A, w, p, c = (VectorConvert(k, n)(v) for k, v in (
        ('amplitude', amplitude), ('omega', omega), ('phase', phase),
        ('offset', offset)))

    params = {
        'qd_amplitude': param(A, VectorConvert('qd_amplitude', n),
                              'amplitudes A_i (rad)'),
        'qd_omega': param(w, VectorConvert('qd_omega', n),
                          'angular frequencies omega_i (rad/s)'),
        'qd_phase': param(p, VectorConvert('qd_phase', n), 'phases (rad)'),
        'qd_offset': param(c, VectorConvert('qd_offset', n),
                           'offsets c_i (rad)')}
    return _source(_sinusoid_output, n, name, outputs, params=params,
                   doc={'summary': 'sinusoidal reference '
                        'qd_i = A_i sin(omega_i t + phase_i) + c_i',
                        'equations': 'section 6: q_d = [sin t, cos t]'})


def quintic_reference(q0, qf, t0=0.0, tf=1.0, *, name='reference',
                      outputs=None):
    """Rest-to-rest quintic from ``q0`` at ``t0`` to ``qf`` at ``tf``.

    ``qd(t) = q0 + (qf - q0) (10 s^3 - 15 s^4 + 6 s^5)`` with
    ``s = (t - t0) / (tf - t0)`` clipped to [0, 1]: zero velocity and
    acceleration at both ends, constant before ``t0`` and after ``tf``.

    Parameters
    ----------
    q0, qf : array_like, shape (n,)
        Start and end joint angles (rad).
    t0, tf : float
        Start and end times (s), ``tf > t0``.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> ref = nfb.quintic_reference([0, 0], [1, 2], 0, 2)
    >>> np.allclose(ref.output(1.0, [], [])[:2], [0.5, 1.0])
    True
    """
    q0 = np.atleast_1d(_floats(q0, 'q0'))
    n = q0.size
    q0 = VectorConvert('q0', n)(q0)
    qf = VectorConvert('qf', n)(qf)
    t0, tf = float(t0), float(tf)
    if not (np.isfinite(t0) and np.isfinite(tf) and tf > t0):
        raise ValueError(f"tf must be greater than t0, got t0={t0}, tf={tf}")
    return _source(_quintic_output, n, name, outputs,
                   constants={'q0': q0, 'qf': qf, 't0': t0, 'tf': tf},
                   breakpoints=(t0, tf),
                   doc={'summary': 'rest-to-rest quintic reference'})


class _RefFunction:
    """``fun(t) -> (qd, dqd, ddqd)`` checked and flattened (a class, so the
    block pickles when ``fun`` does)."""

    def __init__(self, fun, n):
        self.fun, self.n = fun, n

    def __call__(self, t):
        n = self.n
        try:
            qd, dqd, ddqd = self.fun(t)
        except (TypeError, ValueError):
            raise ValueError(
                "fun must return three arrays (qd, dqd, ddqd)") from None
        out = np.concatenate([np.asarray(a, dtype=float).reshape(-1)
                              for a in (qd, dqd, ddqd)])
        if out.shape != (3 * n,):
            raise ValueError(
                f"fun must return three arrays of shape ({n},), got "
                f"{[np.shape(a) for a in (qd, dqd, ddqd)]}")
        return out


def function_reference(fun, n, *, name='reference', outputs=None,
                       breakpoints=()):
    """Reference from a user function ``fun(t) -> (qd, dqd, ddqd)``.

    Parameters
    ----------
    fun : callable
        Returns three arrays of shape (n,) at time ``t``.  It must be
        consistent (``dqd`` the derivative of ``qd``, and so on); this is
        not checked.
    n : int
        Number of joints.
    breakpoints : sequence of float, optional
        Times where ``fun`` is not smooth, for the integrator.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> ref = nfb.function_reference(
    ...     lambda t: (np.full(2, t), np.ones(2), np.zeros(2)), 2)
    >>> ref.output(3.0, [], []).tolist()
    [3.0, 3.0, 1.0, 1.0, 0.0, 0.0]
    """
    if not callable(fun):
        raise TypeError(f"fun must be callable, got {fun!r}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")

    return _source(_function_output, int(n), name, outputs,
                   constants={'fun': _RefFunction(fun, int(n))},
                   breakpoints=tuple(float(b) for b in breakpoints),
                   doc={'summary': 'reference from a user function (runs '
                        'in Python only: numba cannot compile it)'})
