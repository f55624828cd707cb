"""Computed-torque PD controller, the paper's baseline (section 6, [7])."""

from __future__ import annotations

import numpy as np

from ..models.arm import PlanarArm, check_model
from ..models import kernels as _k
from ..models import serial_kernels as _sk
from ..models.kernels import inverse_dynamics
from ..models._jit import jit
from ..models.serial import SerialArm, KERNEL_PARAMS as SERIAL_PARAMS
from ._block import param
from ._util import (GainConvert, central_difference, kernel_tuple, names,
                    signals)
from .kinds import ModelBasedControllerBlock
from .plant import (Frozen, SERIAL_FLOATS, _model_from, planar_params,
                    serial_model, serial_params)

__all__ = ['ctpd_controller', 'PlanarCTPD', 'SerialCTPD', 'ManipulatorCTPD',
           'ctpd_model']


@jit
def _command(u, Kp, Kv, a):
    """The commanded acceleration ``a = ddqd + Kv de + Kp e`` (``e = qd -
    q``) from the CT-PD inputs ``u = (q, dq, qd, dqd, ddqd)``."""
    n = a.size
    for i in range(n):
        s = u[4 * n + i]
        for j in range(n):
            s += Kv[i, j] * (u[3 * n + j] - u[n + j]) \
                + Kp[i, j] * (u[2 * n + j] - u[j])
        a[i] = s


def _planar_output(t, x, u, p, y):
    n = y.size
    a = np.empty(n)
    _command(u, p.Kp, p.Kv, a)
    inverse_dynamics(u[:n], u[n:2 * n], a, p.masses_hat, p.lengths_hat,
                     p.g_hat, p.viscous_hat, p.coulomb_hat, p.smoothing_hat,
                     y)


def _serial_output(t, x, u, p, y):
    """CT-PD on a :class:`~nfblocks.SerialArm`: ``tau = M a + C dq + G +
    F``, the serial chain's inverse dynamics (recursive Newton-Euler) at
    the commanded acceleration ``a``; the chain's structure is the
    block's constants, its link data the ``*_hat`` params."""
    n = y.size
    a = np.empty(n)
    _command(u, p.Kp, p.Kv, a)
    _sk.inverse_dynamics(u[:n], u[n:2 * n], a, p.parents, p.joint_types,
                         p.axes, p.rotations, p.translations, p.masses_hat,
                         p.coms_hat, p.inertias_hat, p.armature_hat, p.g_hat,
                         p.viscous_hat, p.coulomb_hat, p.smoothing_hat, y)


class _SerialJacobian:
    """The analytic Jacobian of CT-PD on a :class:`~nfblocks.SerialArm`,
    from the model's inertia, its derivative and the bias Jacobians
    (Python; a class, so the block pickles)."""

    __slots__ = ('model',)

    def __init__(self, model):
        self.model = model

    def __call__(self, t, x, u, p):
        return _terms_jacobian(serial_model(self.model, p, '_hat'), u, p.Kp,
                               p.Kv)

    def __getstate__(self):
        return self.model

    def __setstate__(self, state):
        self.model = state


def _jacobian_from(n, u, Kp, Kv, M, dM, dNdq, dNddq):
    """``D = d tau/d(q, dq, qd, dqd, ddqd)`` from the nominal model's terms
    at ``q, dq`` (``dM`` index k first)."""
    q, dq = u[:n], u[n:2 * n]
    qd, dqd, ddqd = u[2 * n:3 * n], u[3 * n:4 * n], u[4 * n:]
    a = ddqd + Kv @ (dqd - dq) + Kp @ (qd - q)
    dMa = np.einsum('kij,j->ik', dM, a)
    D = np.hstack((dMa - M @ Kp + dNdq, -M @ Kv + dNddq, M @ Kp, M @ Kv, M))
    return (np.zeros((0, 0)), np.zeros((0, 5 * n)), np.zeros((n, 0)), D)


def _planar_jacobian(t, x, u, p):
    n = p.masses_hat.size
    q, dq = u[:n], u[n:2 * n]
    M, dNdq, dNddq = np.empty((3, n, n))
    dM = np.empty((n, n, n))
    _k.inertia(q, p.masses_hat, p.lengths_hat, M)
    _k.inertia_derivative(q, p.masses_hat, p.lengths_hat, dM)
    _k.bias_jacobians(q, dq, p.masses_hat, p.lengths_hat, p.g_hat,
                      p.viscous_hat, p.coulomb_hat, p.smoothing_hat, dNdq,
                      dNddq)
    return _jacobian_from(n, u, p.Kp, p.Kv, M, dM, dNdq, dNddq)


def _model_law(u, p):
    n = p.model.n
    a = np.empty(n)
    _command(u, p.Kp, p.Kv, a)
    return p.model.inverse_dynamics(u[:n], u[n:2 * n], a)


def _model_output(t, x, u, p, y):
    """Python-only: calls the model object's ``inverse_dynamics``."""
    y[:] = _model_law(u, p)


def _terms_jacobian(m, u, Kp, Kv):
    """The Jacobian from a model's ``inertia``, ``inertia_derivative`` and
    ``bias_jacobians``."""
    n = m.n
    q, dq = u[:n], u[n:2 * n]
    return _jacobian_from(n, u, Kp, Kv, m.inertia(q), m.inertia_derivative(q),
                          *m.bias_jacobians(q, dq))


def _model_jacobian(t, x, u, p):
    m, n = p.model, p.model.n
    if hasattr(m, 'inertia_derivative') and hasattr(m, 'bias_jacobians'):
        return _terms_jacobian(m, u, p.Kp, p.Kv)
    D = central_difference(lambda z: _model_law(z, p), u)
    return (np.zeros((0, 0)), np.zeros((0, 5 * n)), np.zeros((n, 0)), D)


class PlanarCTPD(ModelBasedControllerBlock):
    """The CT-PD block :func:`ctpd_controller` makes of a
    :class:`~nfblocks.PlanarArm`: the planar inverse-dynamics kernel, the
    nominal model's numbers as the ``*_hat`` params.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> ctpd = nfb.ctpd_controller(nfb.TwoLinkArm())
    >>> type(ctpd).__name__, ctpd.model({'masses_hat': [1.0, 0.8]}).m2
    ('PlanarCTPD', 0.8)
    """

    def model(self, params=None):
        """A new :class:`~nfblocks.PlanarArm` (a
        :class:`~nfblocks.TwoLinkArm` for two links) from the ``*_hat``
        params."""
        p = kernel_tuple(self, params)
        return _model_from(p._asdict(), p.masses_hat.size, '_hat')


class SerialCTPD(ModelBasedControllerBlock):
    """The CT-PD block :func:`ctpd_controller` makes of a
    :class:`~nfblocks.SerialArm`: the serial-chain inverse dynamics, the
    chain's structure as constants, its link data as the ``*_hat`` params.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> arm = nfb.SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
    ...                     rotations=[np.eye(3)], translations=[[0, 0, 0]],
    ...                     masses=[1.0], coms=[[0.5, 0, 0]],
    ...                     inertias=[np.eye(3) * 0.01])
    >>> ctpd = nfb.ctpd_controller(arm)
    >>> ctpd.model() is arm
    True
    >>> ctpd.model({'masses_hat': 2.0}) == arm.replace(masses=[2.0])
    True
    """

    def model(self, params=None):
        """The arm with the link data of the ``*_hat`` params
        (:func:`~nfblocks.blocks.plant.serial_model`)."""
        return serial_model(self._kernel_jacobian.model,
                            kernel_tuple(self, params), '_hat')


class ManipulatorCTPD(ModelBasedControllerBlock):
    """The CT-PD block :func:`ctpd_controller` makes of any other
    :class:`~nfblocks.Manipulator`: a Python kernel calling the model's
    ``inverse_dynamics``; the gains are its only params.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> class Wrapped:                  # a user's model, not a PlanarArm
    ...     n = 2
    ...     def __init__(self, arm):
    ...         self.arm = arm
    ...     def __getattr__(self, name):
    ...         return getattr(self.arm, name)
    >>> user = Wrapped(nfb.TwoLinkArm())
    >>> ctpd = nfb.ctpd_controller(user)
    >>> type(ctpd).__name__, ctpd.model() is user
    ('ManipulatorCTPD', True)
    """

    def model(self, params=None):
        """The model object the block was made with."""
        return kernel_tuple(self, params).model


def ctpd_controller(model, Kp=100.0, Kv=20.0, *, name='ctpd', inputs=None,
                    outputs=None):
    """Computed-torque PD: ``tau = M^(q) (ddqd + Kv de + Kp e) + N^(q, dq)``.

    Parameters
    ----------
    model : Manipulator
        The controller's *nominal* model (``M^``, ``N^ = Vm^ dq + G^ + F^``).
        A payload change in the plant (see :func:`~nfblocks.arm_plant`'s
        ``schedule``) is not seen, as in the paper's scenario 3.  A
        :class:`~nfblocks.PlanarArm` runs the planar inverse-dynamics
        kernel (jitted by numba) with its numbers as the params
        ``masses_hat``, ``lengths_hat``, ``g_hat``, ``viscous_hat``,
        ``coulomb_hat``, ``smoothing_hat`` (suffixed, so they never collide
        with the plant's ``masses``, ... in one loop); any other
        :class:`~nfblocks.Manipulator` is called through its
        ``inverse_dynamics`` (a Python kernel, not jitted).
    Kp, Kv : float, array_like or (n, n) array, optional
        Proportional and derivative gains (defaults 100 and 20, section 6.2;
        the paper also runs Kp = 400): a scalar means ``s I``, a vector the
        diagonal.  Positive definite.  Params of the block.
    name : str, optional
        System name (default ``'ctpd'``).
    inputs, outputs : list of str, optional
        Override the signal names.

    Returns
    -------
    sys : PlanarCTPD, SerialCTPD or ManipulatorCTPD
        A static :class:`~nfblocks.ModelBasedControllerBlock`
        (``sys.model(params)`` is its nominal model) with its analytic
        Jacobian (the D matrix).

    Notes
    -----
    =======  =========================================================
    kind     names
    =======  =========================================================
    inputs   ``q[i]``, ``dq[i]``, ``qd[i]``, ``dqd[i]``, ``ddqd[i]``
    outputs  ``tau[i]`` (N m)
    params   ``Kp``, ``Kv`` ((n, n)), the nominal model's ``*_hat``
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
    >>> light = {'masses_hat': [1.0, 0.8]}
    >>> np.allclose(ctpd.output(0, [], u, params=light),
    ...             arm.replace(m2=0.8).gravity(np.zeros(2)))
    True
    """
    n = check_model(model)
    params = {
        'Kp': param(Kp, Frozen(GainConvert('Kp', n, positive_definite=True)),
                    doc='proportional gain of CT-PD, 1/s^2 (positive '
                        'definite)'),
        'Kv': param(Kv, Frozen(GainConvert('Kv', n, positive_definite=True)),
                    doc='derivative gain of CT-PD, 1/s (positive definite)')}
    if isinstance(model, PlanarArm):
        params.update(planar_params(model, '_hat', 'the nominal model'))
        output, jacobian, constants = _planar_output, _planar_jacobian, {}
        kind = PlanarCTPD
    elif isinstance(model, SerialArm):
        kp = model.kernel_params()
        output, jacobian = _serial_output, _SerialJacobian(model)
        params.update(serial_params(model, '_hat', 'the nominal model'))
        constants = {key: kp[key] for key in SERIAL_PARAMS
                     if key not in SERIAL_FLOATS}
        kind = SerialCTPD
    else:
        output, jacobian = _model_output, _model_jacobian
        constants = {'model': model}
        kind = ManipulatorCTPD
    default_in = (signals('q', n) + signals('dq', n) + signals('qd', n)
                  + signals('dqd', n) + signals('ddqd', n))
    return kind(
        None, output, inputs=names(inputs, default_in, 'input', 'inputs'),
        outputs=names(outputs, signals('tau', n), 'output', 'outputs'),
        params=params, constants=constants, feedthrough=True,
        jacobian=jacobian, name=name,
        doc={'summary': 'computed-torque PD controller',
             'equations': 'tau = M^(q) (ddqd + Kv de + Kp e) + N^(q, dq)'})


def ctpd_model(sys, params=None):
    """The nominal model of a CT-PD block (or of any
    :class:`~nfblocks.ModelBasedControllerBlock`) with ``params`` (its
    current params when None): its :meth:`model
    <nfblocks.ModelBasedControllerBlock.model>`, for a planar model a new
    :class:`~nfblocks.PlanarArm` (a :class:`~nfblocks.TwoLinkArm` for two
    links) from the ``*_hat`` params, else the model object.

    Raises
    ------
    TypeError
        If ``sys`` is not a :class:`~nfblocks.ModelBasedControllerBlock`.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> ctpd_model(nfb.ctpd_controller(nfb.TwoLinkArm())) == nfb.TwoLinkArm()
    True
    """
    if not isinstance(sys, ModelBasedControllerBlock):
        raise TypeError(f"ctpd_model needs a model-based controller block "
                        f"(a ModelBasedControllerBlock, such as "
                        f"ctpd_controller's), got {sys!r}")
    return sys.model(params)
