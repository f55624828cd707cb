"""Reference trajectory sources: outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]``.

All three factories return a static block (no states, no inputs) whose
outputs depend on time only.
"""

from __future__ import annotations

import math

import numpy as np

from ._util import _floats, make_block, names, signals

__all__ = ['sinusoid_reference', 'quintic_reference', 'function_reference']


def _outputs(outputs, n):
    return names(outputs, signals('qd', n) + signals('dqd', n)
                 + signals('ddqd', n), 'output', 'outputs')


def _source(fun, n, name, outputs, **attrs):
    def outfcn(t, x, u, params=None):
        return fun(t)

    def jacobian(t, x, u):
        return (np.zeros((0, 0)), np.zeros((0, 0)),
                np.zeros((3 * n, 0)), np.zeros((3 * n, 0)))

    return make_block(None, outfcn, inputs=0, outputs=_outputs(outputs, n),
                      states=0, name=name, jacobian=jacobian,
                      feedthrough=np.zeros((3 * n, 0), bool), **attrs)


def _vec(name, value, n):
    v = _floats(value, name)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"{name} must be a finite scalar or have shape ({n},), got "
            f"{value!r}")
    return v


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
    sys : control.NonlinearIOSystem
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
    A, w, p, c = (_vec(k, v, n) for k, v in (
        ('amplitude', amplitude), ('omega', omega), ('phase', phase),
        ('offset', offset)))

    Aw, mAww = A * w, -A * w * w          # hoisted (same rounding)
    if n <= 8:
        # few joints: Python floats beat numpy's per-call overhead
        Al, wl, pl, cl, Awl, mAwwl = (v.tolist() for v in
                                      (A, w, p, c, Aw, mAww))
        joints, msin, mcos, array = range(n), math.sin, math.cos, np.array

        def fun(t):
            out = [0.0] * (3 * n)
            for j in joints:
                ph = wl[j] * t + pl[j]
                s = msin(ph)
                out[j] = Al[j] * s + cl[j]
                out[n + j] = Awl[j] * mcos(ph)
                out[2 * n + j] = mAwwl[j] * s
            return array(out)
    else:
        sin, cos, concatenate = np.sin, np.cos, np.concatenate

        def fun(t):
            ph = w * t + p
            s = sin(ph)
            return concatenate((A * s + c, Aw * cos(ph), mAww * s))

    return _source(fun, n, name, outputs, trajectory=fun,
                   sinusoid={'amplitude': A, 'omega': w, 'phase': p,
                             'offset': c})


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
    q0 = _vec('q0', q0, n)
    qf = _vec('qf', qf, n)
    t0, tf = float(t0), float(tf)
    if not (np.isfinite(t0) and np.isfinite(tf) and tf > t0):
        raise ValueError(f"tf must be greater than t0, got t0={t0}, tf={tf}")
    T = tf - t0
    d = qf - q0

    def fun(t):
        s = min(max((t - t0) / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return np.concatenate((q0 + d * p, d * dp, d * ddp))

    return _source(fun, n, name, outputs, trajectory=fun,
                   breakpoints=(t0, tf))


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

    def wrapped(t):
        try:
            parts = fun(t)
            qd, dqd, ddqd = parts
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

    return _source(wrapped, int(n), name, outputs, trajectory=wrapped,
                   breakpoints=tuple(float(b) for b in breakpoints))
