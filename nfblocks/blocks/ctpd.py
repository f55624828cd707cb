"""Computed-torque PD controller, the paper's baseline (SPEC §6, [7])."""

from __future__ import annotations

import numpy as np

from ..models.arm import check_model
from ._util import central_difference, gain_matrix, make_block, names, \
    signals

__all__ = ['ctpd_controller']


def ctpd_controller(model, Kp=100.0, Kv=20.0, *, name='ctpd', inputs=None,
                    outputs=None):
    """Computed-torque PD: ``tau = M^(q) (ddqd + Kv de + Kp e) + N^(q, dq)``.

    Parameters
    ----------
    model : Manipulator
        The controller's *nominal* model (``M^``, ``N^ = Vm^ dq + G^ + F^``).
        It is fixed at construction: a payload change in the plant (see
        :func:`~nfblocks.arm_plant`'s ``schedule``) is not seen, as in the
        paper's scenario 3.
    Kp, Kv : float, array_like or (n, n) array, optional
        Proportional and derivative gains (defaults 100 and 20, section 6.2;
        the paper also runs Kp = 400).  Positive definite.
    name : str, optional
        System name (default ``'ctpd'``).
    inputs, outputs : list of str, optional
        Override the signal names.

    Returns
    -------
    sys : control.NonlinearIOSystem
        A static block.

    Notes
    -----
    =======  =========================================================
    kind     names
    =======  =========================================================
    inputs   ``q[i]``, ``dq[i]``, ``qd[i]``, ``dqd[i]``, ``ddqd[i]``
    outputs  ``tau[i]`` (N m)
    =======  =========================================================

    With the exact model and no disturbance the error obeys
    ``dde + Kv de + Kp e = 0`` (poles the roots of ``s^2 + Kv s + Kp``).

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> ctpd = nfb.ctpd_controller(arm)
    >>> u = np.zeros(10)              # q = dq = qd = dqd = ddqd = 0
    >>> np.allclose(ctpd.output(0, [], u), arm.gravity(np.zeros(2)))
    True
    """
    n = check_model(model)
    Kp_ = gain_matrix(Kp, n, 'Kp', positive_definite=True)
    Kv_ = gain_matrix(Kv, n, 'Kv', positive_definite=True)

    def law(u):
        q, dq = u[:n], u[n:2 * n]
        qd, dqd, ddqd = u[2 * n:3 * n], u[3 * n:4 * n], u[4 * n:]
        a = ddqd + Kv_ @ (dqd - dq) + Kp_ @ (qd - q)
        return model.inverse_dynamics(q, dq, a)

    def outfcn(t, x, u, params=None):
        return law(u)

    analytic = hasattr(model, 'inertia_derivative') and \
        hasattr(model, 'bias_jacobians')

    def jacobian(t, x, u):
        u = np.asarray(u, dtype=float)
        if analytic:
            q, dq = u[:n], u[n:2 * n]
            qd, dqd, ddqd = u[2 * n:3 * n], u[3 * n:4 * n], u[4 * n:]
            a = ddqd + Kv_ @ (dqd - dq) + Kp_ @ (qd - q)
            M = model.inertia(q)
            dNdq, dNddq = model.bias_jacobians(q, dq)
            dMa = np.einsum('kij,j->ik', model.inertia_derivative(q), a)
            D = np.hstack((dMa - M @ Kp_ + dNdq, -M @ Kv_ + dNddq,
                           M @ Kp_, M @ Kv_, M))
        else:
            D = central_difference(law, u)
        return (np.zeros((0, 0)), np.zeros((0, 5 * n)), np.zeros((n, 0)), D)

    default_in = (signals('q', n) + signals('dq', n) + signals('qd', n)
                  + signals('dqd', n) + signals('ddqd', n))
    return make_block(
        None, outfcn, inputs=names(inputs, default_in, 'input', 'inputs'),
        outputs=names(outputs, signals('tau', n), 'output', 'outputs'),
        states=0, name=name, jacobian=jacobian, feedthrough=True,
        model=model, Kp=Kp_, Kv=Kv_)
