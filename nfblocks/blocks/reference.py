"""Reference trajectory sources: outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]``.

All three factories return a static block (no states, no inputs) whose
outputs depend on time only; :func:`sinusoid_reference`'s is a
:class:`SinusoidReference`, which answers its sinusoid.
"""

from __future__ import annotations

import math

import numpy as np

import control as ct

from ._block import Block, param
from .._checks import floats, integer, vector
from ._util import VectorConvert, names, signals

__all__ = ['sinusoid_reference', 'SinusoidReference', 'quintic_reference',
           'function_reference', 'check_reference_limits']


def _outputs(outputs, n):
    return names(outputs, signals('qd', n) + signals('dqd', n)
                 + signals('ddqd', n), 'output', 'outputs')


def _source(output, n, name, outputs, *, params=None, constants=None,
            breakpoints=(), doc=None, kind=Block):
    return kind(None, output, inputs=0, outputs=_outputs(outputs, n),
                params=params, constants=constants, feedthrough=False,
                breakpoints=breakpoints, name=name,
                doc=doc)


class SinusoidReference(Block):
    """The block of a :func:`sinusoid_reference`: ``qd_i = A_i sin(omega_i
    t + phase_i) + c_i`` with the four arrays as the params
    ``qd_amplitude``, ``qd_omega``, ``qd_phase``, ``qd_offset``.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> ref = nfb.sinusoid_reference(2.0, 0.5)
    >>> type(ref).__name__
    'SinusoidReference'
    >>> [a.tolist() for a in ref.sinusoid({'qd_omega': 3.0})]
    [[2.0, 2.0], [3.0, 3.0], [0.0, 1.5707963267948966], [0.0, 0.0]]
    """

    def sinusoid(self, params=None):
        """``(amplitude, omega, phase, offset)``, arrays of shape (n,), for
        ``params`` (default: the block's; unknown names ignored)."""
        v = self.param_values(params)
        return (v['qd_amplitude'], v['qd_omega'], v['qd_phase'],
                v['qd_offset'])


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
    sys : SinusoidReference
        Outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]`` (rad, rad/s, rad/s^2).

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> ref = nfb.sinusoid_reference()
    >>> np.allclose(ref.output(np.pi / 2, [], []), [1, 0, 0, -1, -1, 0])
    True
    """
    if n is not None:
        n = integer('n', n, minimum=1)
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
                        'equations': 'section 6: q_d = [sin t, cos t]'},
                   kind=SinusoidReference)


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
    q0 = np.atleast_1d(floats('q0', q0))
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
    n = integer('n', n, minimum=1)

    return _source(_function_output, int(n), name, outputs,
                   constants={'fun': _RefFunction(fun, int(n))},
                   breakpoints=tuple(float(b) for b in breakpoints),
                   doc={'summary': 'reference from a user function (runs '
                        'in Python only: numba cannot compile it)'})


# ---------------------------------------------------------------------------
# joint-limit check
# ---------------------------------------------------------------------------

def check_reference_limits(reference, lower, upper=None, *, T, t0=0.0,
                           params=None, dt=None, joint_names=None):
    """Check that a reference's ``qd`` stays within joint position limits.

    Parameters
    ----------
    reference : control.InputOutputSystem
        A reference source (no states, no inputs) with outputs ``qd``,
        ``dqd``, ``ddqd`` in this order (as the reference factories build
        them): e.g. :func:`sinusoid_reference`, :func:`quintic_reference`,
        :func:`function_reference` or a user's block.
    lower : float, array_like or model with ``position_limits``
        Lower position limits (rad or m), one for all joints or one per
        joint; or a model such as :class:`~nfblocks.SerialArm`, whose
        ``position_limits`` (and ``joint_names``) are used, with ``upper``
        left out.  ``-inf``: no lower limit.
    upper : float or array_like, optional
        Upper position limits (``inf``: none); required unless ``lower``
        is a model.
    T : float
        End of the checked interval ``[t0, T]`` (s).
    t0 : float, optional
        Its start (default 0).
    params : dict, optional
        Run-time params of the reference (e.g. ``{'qd_amplitude': ...}``),
        as given to :func:`~nfblocks.simulate`; default its own.
    dt : float, optional
        Sampling step for references other than sinusoids (default
        ``min(1e-3, (T - t0) / 1000)`` s).
    joint_names : sequence of str, optional
        Names for the message (default those of the model, if any).

    Returns
    -------
    extremes : ndarray, shape (n, 2)
        The smallest and largest ``qd_i`` over ``[t0, T]``.

    Raises
    ------
    ValueError
        When ``qd`` leaves the limits: for each joint that does, its index
        (and name), the first time it is outside, the farthest value
        outside and the time it reaches it.

    Notes
    -----
    For a :func:`sinusoid_reference` (a :class:`SinusoidReference`, read
    through :meth:`SinusoidReference.sinusoid`) the check is exact: the extremes and the first
    time outside are computed in closed form.  Any other reference is
    evaluated by its output kernel on a grid of step ``dt`` over
    ``[t0, T]``, plus ``t0``, ``T`` and the breakpoints the block declares
    (so a :func:`quintic_reference`, monotone between its breakpoints, is
    checked exactly), and the first time outside is refined by bisection;
    a peak narrower than ``dt`` between two samples can be missed.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.blocks.reference import check_reference_limits
    >>> ref = nfb.sinusoid_reference([1.0, 0.5], 1.0)
    >>> check_reference_limits(ref, -1.2, [1.2, 1.0], T=10.0).round(6)
    array([[-1. ,  1. ],
           [-0.5,  0.5]])
    >>> check_reference_limits(ref, -0.8, 0.8, T=10.0)
    Traceback (most recent call last):
    ...
    ValueError: reference qd leaves the joint limits over [0, 10] s:
      joint 0: qd[0] is above its upper limit 0.8 from t = 0.927295 s, reaching 1 at t = 1.5708 s
      joint 0: qd[0] is below its lower limit -0.8 from t = 4.06889 s, reaching -1 at t = 4.71239 s
    """
    n = _reference_source(reference)
    t0 = float(t0)
    T = float(T)
    if not (math.isfinite(t0) and math.isfinite(T) and T > t0):
        raise ValueError(f"T must be finite and > t0, got t0={t0}, T={T}")
    model_limits = getattr(lower, 'position_limits', None)
    if model_limits is not None:
        if upper is not None:
            raise ValueError("give upper only with numeric lower limits, "
                             "not with a model")
        if joint_names is None:
            joint_names = getattr(lower, 'joint_names', None)
        pl = floats('position_limits', model_limits)
        if pl.shape != (n, 2):
            raise ValueError(
                f"the model's position_limits have shape {pl.shape}, but the "
                f"reference has {n} joints")
        lo, hi = pl[:, 0].copy(), pl[:, 1].copy()
    else:
        if upper is None:
            raise TypeError("upper limits are required (or give a model "
                            "with position_limits as lower)")
        lo, hi = (vector(nm, v, n, finite=False,
                         what=f'numbers (the reference has {n} joints)')
                  for v, nm in ((lower, 'lower'), (upper, 'upper')))
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ValueError(f"the limits must satisfy lower <= upper, got lower"
                         f" {lo.tolist()}, upper {hi.tolist()}")
    if joint_names is not None:
        joint_names = tuple(joint_names)
        if len(joint_names) != n:
            raise ValueError(f"joint_names must be {n} names, got "
                             f"{joint_names!r}")
    if dt is None:
        dt = min(1e-3, (T - t0) / 1000)
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0, got {dt!r}")

    if params is not None:
        if not isinstance(params, dict):
            raise TypeError(f"params must be a dict, got {params!r}")
        known = set(reference.param_specs) if isinstance(reference, Block) \
            else set(getattr(reference, 'params', {}) or {})
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(
                f"params {unknown} are not params of the reference "
                f"{reference.name!r}; it declares {sorted(known)}")
    if isinstance(reference, SinusoidReference):
        extremes, found = _sinusoid_check(*reference.sinusoid(params), lo,
                                          hi, t0, T)
    else:
        extremes, found = _sampled_check(reference, n, lo, hi, t0, T, dt,
                                         params)
    if found:
        lines = []
        for j, side, t_out, t_peak, peak in sorted(found,
                                                   key=lambda f: f[2]):
            label = f"joint {j}" + (f" ({joint_names[j]!r})"
                                    if joint_names is not None else '')
            limit = hi[j] if side == 'upper' else lo[j]
            where = 'above' if side == 'upper' else 'below'
            lines.append(f"  {label}: qd[{j}] is {where} its {side} limit "
                         f"{limit:.6g} from t = {t_out:.6g} s, reaching "
                         f"{peak:.6g} at t = {t_peak:.6g} s")
        raise ValueError(f"reference qd leaves the joint limits over "
                         f"[{t0:g}, {T:g}] s:\n" + '\n'.join(lines))
    return extremes


def _sin_exit(A, w, ph, c, U, t0, T):
    """First ``t`` in ``[t0, T)`` from which ``A sin(w t + ph) + c > U``
    (``A, w > 0``), or None."""
    s = (U - c) / A
    if s >= 1.0:
        return None
    if s < -1.0:
        return t0
    a = math.asin(s)                   # sin th > s on (a, pi - a) + 2 pi k
    th0 = w * t0 + ph
    k = math.floor((th0 - a) / (2 * math.pi))
    if th0 < math.pi - a + 2 * math.pi * k:
        return t0
    t_out = (a + 2 * math.pi * (k + 1) - ph) / w
    return t_out if t_out < T else None


def _sin_peak(A, w, ph, c, t0, T):
    """``(t, value)``: where ``A sin(w t + ph) + c`` (``A, w > 0``) first
    reaches its largest value over ``[t0, T]``."""
    th0 = w * t0 + ph
    m = math.ceil((th0 - math.pi / 2) / (2 * math.pi))
    tp = (math.pi / 2 + 2 * math.pi * m - ph) / w
    if tp <= T:
        return max(tp, t0), A + c
    y0, yT = A * math.sin(th0) + c, A * math.sin(w * T + ph) + c
    return (t0, y0) if y0 >= yT else (T, yT)


def _sinusoid_check(amp, omega, phase, offset, lo, hi, t0, T):
    n = amp.size
    extremes = np.empty((n, 2))
    found = []
    for j in range(n):
        A, w, ph, c = (float(amp[j]), float(omega[j]), float(phase[j]),
                       float(offset[j]))
        if A < 0:                      # A sin(x) = |A| sin(x + pi)
            A, ph = -A, ph + math.pi
        if w < 0:                  # sin(-|w| t + ph) = sin(|w| t + pi - ph)
            w, ph = -w, math.pi - ph
        if A == 0 or w == 0:
            y = A * math.sin(ph) + c
            extremes[j] = y, y
            if y > hi[j]:
                found.append((j, 'upper', t0, t0, y))
            elif y < lo[j]:
                found.append((j, 'lower', t0, t0, y))
            continue
        t_max, y_max = _sin_peak(A, w, ph, c, t0, T)
        t_min, y_min = _sin_peak(A, w, ph + math.pi, -c, t0, T)
        y_min = -y_min
        extremes[j] = y_min, y_max
        if math.isfinite(hi[j]):
            t_out = _sin_exit(A, w, ph, c, hi[j], t0, T)
            if t_out is not None:
                found.append((j, 'upper', t_out, t_max, y_max))
        if math.isfinite(lo[j]):
            t_out = _sin_exit(A, w, ph + math.pi, -c, -lo[j], t0, T)
            if t_out is not None:
                found.append((j, 'lower', t_out, t_min, y_min))
    return extremes, found


def _reference_source(reference, n=None):
    """Check that ``reference`` is a reference source -- no inputs or
    states, outputs ``qd, dqd, ddqd`` (3 n of them; ``n`` joints if given)
    -- and return ``n``."""
    if not isinstance(reference, ct.InputOutputSystem):
        raise TypeError(f"reference must be a control.InputOutputSystem (a "
                        f"reference block), got {reference!r}")
    name = getattr(reference, 'name', None)
    if reference.nstates or reference.ninputs:
        raise ValueError(
            f"reference {name!r} must be a source without inputs or states "
            f"(outputs qd, dqd, ddqd), got {reference.ninputs} inputs and "
            f"{reference.nstates} states")
    if n is not None and reference.noutputs != 3 * n:
        raise ValueError(
            f"reference {name!r} must have 3 n = {3 * n} outputs (qd, dqd, "
            f"ddqd for the model's {n} joints), got {reference.noutputs}")
    if reference.noutputs == 0 or reference.noutputs % 3:
        raise ValueError(
            f"reference {name!r} must have 3 n outputs (qd, dqd, ddqd), got "
            f"{reference.noutputs}")
    return reference.noutputs // 3


def _reference_function(reference, params=None):
    """``y(t)``: all outputs ``[qd, dqd, ddqd]`` of a reference source (a
    new array each call), from the block's output kernel with ``params``
    (or python-control's output for a system that is not a Block)."""
    if isinstance(reference, Block):
        out = reference.kernels[1]
        p = reference.param_tuple(params)
        x, u = np.zeros(0), np.zeros(0)
        y = np.empty(reference.noutputs)

        def ref(t):
            out(float(t), x, u, p, y)
            return y.copy()
    else:
        def ref(t):
            return np.asarray(reference.output(float(t), [], [], params),
                              dtype=float).reshape(-1)
    return ref


def _reference_times(reference, t0, T, dt):
    """Sampling times over ``[t0, T]``: ``t0 + k dt`` before ``T``, ``T``
    and the breakpoints the block declares inside."""
    m = int(math.ceil((T - t0) / dt))
    return np.unique(np.concatenate([t0 + dt * np.arange(m), [T], [
        b for b in getattr(reference, 'breakpoints', ()) if t0 < b < T]]))


def _sampled_check(reference, n, lo, hi, t0, T, dt, params):
    ref = _reference_function(reference, params)

    def qd(t):
        return ref(t)[:n]
    times = _reference_times(reference, t0, T, dt)
    Q = np.array([qd(t) for t in times])           # (len(times), n)
    bad = ~np.isfinite(Q)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise ValueError(
            f"reference {getattr(reference, 'name', None)!r}: qd[{j}] is not "
            f"finite ({Q[k, j]}) at t = {times[k]:.6g} s")
    extremes = np.column_stack([Q.min(axis=0), Q.max(axis=0)])
    found = []
    for j in range(n):
        for side, excess in (('upper', Q[:, j] - hi[j]),
                             ('lower', lo[j] - Q[:, j])):
            out = np.flatnonzero(excess > 0)
            if not out.size:
                continue
            k = out[0]
            t_out = times[k]
            if k > 0:                   # bisect: inside at a, outside at b
                a, b = times[k - 1], times[k]
                sign = 1.0 if side == 'upper' else -1.0
                limit = hi[j] if side == 'upper' else lo[j]
                for _ in range(100):
                    mid = 0.5 * (a + b)
                    if not a < mid < b:
                        break
                    if sign * (qd(mid)[j] - limit) > 0:
                        b = mid
                    else:
                        a = mid
                t_out = b
            worst = int(np.argmax(excess))
            found.append((j, side, float(t_out), float(times[worst]),
                          float(Q[worst, j])))
    return extremes, found
