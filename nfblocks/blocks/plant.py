"""The manipulator plant as a python-control block (SPEC §1, eq. 11)."""

from __future__ import annotations

import bisect

import numpy as np

from ..models.arm import check_model
from ._util import make_block, names, signals

__all__ = ['arm_plant']


def _check_schedule(schedule, model):
    if schedule is None:
        return (), ()
    try:
        items = [(float(t), m) for t, m in schedule]
    except (TypeError, ValueError):
        raise TypeError(
            f"schedule must be a sequence of (time, model) pairs, got "
            f"{schedule!r}") from None
    times = [t for t, _ in items]
    if any(not np.isfinite(t) for t in times) or \
            any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(
            f"schedule times must be finite and strictly increasing, got "
            f"{times}")
    for t, m in items:
        if check_model(m, f'schedule model at t={t}') != model.n:
            raise ValueError(
                f"schedule model at t={t} has {m.n} joints, the plant has "
                f"{model.n}")
    return tuple(times), tuple(m for _, m in items)


def arm_plant(model, *, schedule=None, q0=None, dq0=None, name='plant',
              inputs=None, outputs=None, states=None):
    """Manipulator plant block: ``M ddq + Vm dq + G + F + tau_d = tau``.

    Parameters
    ----------
    model : Manipulator
        The true arm (e.g. :class:`~nfblocks.TwoLinkArm`).
    schedule : sequence of (float, Manipulator), optional
        Piecewise-constant parameter schedule: from each time on (s), the
        plant follows that model.  Scenario 3 of the paper (the load is
        dropped at 5 s) is ``schedule=[(5.0, model.replace(m2=0.8))]``.
        Controllers that carry their own nominal model (CT-PD) do not see
        it.  The switch times are exposed as ``sys.breakpoints`` so that
        :func:`~nfblocks.simulate` restarts the integrator there.
    q0, dq0 : array_like, optional
        Initial joint angles and rates (default zero), stored as ``sys.x0``.
    name : str, optional
        System name (default ``'plant'``).
    inputs, outputs, states : list of str, optional
        Override the default signal names.

    Returns
    -------
    sys : control.NonlinearIOSystem

    Notes
    -----
    ========  =====================  ===================================
    kind      names                  meaning
    ========  =====================  ===================================
    states    ``q[i]``, ``dq[i]``    joint angles (rad) and rates (rad/s)
    inputs    ``tau[i]``             applied torque, N m (eq. 11)
    inputs    ``tau_d[i]``           disturbance torque, N m (eq. 11)
    outputs   ``q[i]``, ``dq[i]``    the states
    ========  =====================  ===================================

    Dynamics: ``ddq = M^-1 (tau - Vm dq - G - F - tau_d)`` (SPEC §1: the
    sign printed in the paper is a typo).  The block carries its analytic
    linearisation as ``sys.jacobian(t, x, u)``.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> plant = nfb.arm_plant(nfb.TwoLinkArm())
    >>> plant.input_labels
    ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']
    >>> plant.output_labels
    ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']
    """
    n = check_model(model)
    times, models = _check_schedule(schedule, model)
    x0 = np.zeros(2 * n)
    for arg, value, sl in (('q0', q0, slice(0, n)),
                           ('dq0', dq0, slice(n, 2 * n))):
        if value is not None:
            v = np.asarray(value, dtype=float)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(
                    f"{arg} must be a finite array of shape ({n},), got "
                    f"{value!r}")
            x0[sl] = v

    def model_at(t):
        if not times:
            return model
        k = bisect.bisect_right(times, t)
        return model if k == 0 else models[k - 1]

    kernels = [getattr(m, 'accel_kernel', lambda: None)()
               for m in (model,) + models]
    if n == 2 and all(k is not None for k in kernels):
        # hot path of the two-link arm: scalar closed form, no checks
        def updfcn(t, x, u, params=None):
            accel = kernels[bisect.bisect_right(times, t)] if times \
                else kernels[0]
            q1, q2, dq1, dq2 = x.tolist()
            t1, t2, d1, d2 = u.tolist()
            a1, a2 = accel(q1, q2, dq1, dq2, t1 - d1, t2 - d2)
            return np.array((dq1, dq2, a1, a2))
    else:
        def updfcn(t, x, u, params=None):
            m = model_at(t)
            return np.concatenate(
                (x[n:], m.forward_dynamics(x[:n], x[n:], u[:n], u[n:])))

    def outfcn(t, x, u, params=None):
        return x

    def jacobian(t, x, u):
        m = model_at(t)
        Jq, Jdq, Jtau = m.jacobians(x[:n], x[n:], u[:n], u[n:])
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = Jq
        A[n:, n:] = Jdq
        B = np.zeros((2 * n, 2 * n))
        B[n:, :n] = Jtau
        B[n:, n:] = -Jtau
        return A, B, np.eye(2 * n), np.zeros((2 * n, 2 * n))

    state_names = names(states, signals('q', n) + signals('dq', n),
                        'state', 'states')
    return make_block(
        updfcn, outfcn,
        inputs=names(inputs, signals('tau', n) + signals('tau_d', n),
                     'input', 'inputs'),
        outputs=names(outputs, signals('q', n) + signals('dq', n),
                      'output', 'outputs'),
        states=state_names, name=name, jacobian=jacobian,
        feedthrough=False, x0=x0, breakpoints=times, model=model,
        model_at=model_at)
