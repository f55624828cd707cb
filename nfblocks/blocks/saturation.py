"""Actuator torque saturation: outputs ``tau[i]`` from the commanded
``tau_c[i]``, clipped to the joints' effort limits."""

from __future__ import annotations

import math

import numpy as np

from ._block import Block, param
from .._checks import floats, integer
from ._util import ScalarConvert, VectorConvert, names, signals

__all__ = ['torque_saturation']


def torque_saturation(limits, *, n=None, smooth=None, name='saturation',
                      inputs=None, outputs=None):
    """Actuator saturation ``tau_i = clip(tau_c_i, -L_i, L_i)``.

    Inserted between a controller's torque and the plant, e.g. with
    ``closed_loop(..., saturation=...)``, it bounds the torque the plant
    receives by the joints' effort limits, while the controller's own
    (commanded) torque ``tau_c`` may exceed them.

    Parameters
    ----------
    limits : float, array_like or object with ``effort_limits``
        The limits ``L_i > 0`` (N m, or N for a prismatic joint): one for
        every joint, one per joint, or taken from a model's
        ``effort_limits`` (a :class:`~nfblocks.SerialArm` has them from its
        URDF).  ``inf`` means an unlimited joint.
    n : int, optional
        Number of joints; inferred from ``limits`` when it has one entry
        per joint (default 2 for a scalar).
    smooth : float, optional
        Half-width ``d >= 0`` of a band around each limit in which the clip
        is replaced by a quadratic blend, so the saturation is continuously
        differentiable (see Notes).  Default None: the hard clip (``d =
        0``).
    name : str, optional
        System name (default ``'saturation'``).
    inputs, outputs : list of str, optional
        Override the signal names (default ``tau_c[i]`` in, ``tau[i]``
        out).

    Returns
    -------
    sys : nfblocks.Block
        A static block with direct feedthrough (output ``i`` on input
        ``i`` only) and an analytic Jacobian.  Params ``limits`` (the
        ``L_i``, changeable at run time) and ``smooth`` (``d``).

    Notes
    -----
    With ``x = tau_c_i``, ``L = L_i`` and ``h = min(d, L)`` (so the two
    bands never overlap):

    =======================  ============================  ===============
    region                   ``tau_i``                     slope
    =======================  ============================  ===============
    ``|x| <= L - h``         ``x``                         1
    ``L - h < |x| < L + h``  ``sign(x) (|x| - s^2/(4h))``  ``1 - s/(2h)``
    ``|x| >= L + h``         ``sign(x) L``                 0
    =======================  ============================  ===============

    where ``s = |x| - (L - h)`` and the slope is ``d tau_i / d tau_c_i``
    (the Jacobian's diagonal; the block is diagonal).

    The blend is continuous with its first derivative at both ends of the
    band, monotone, never beyond ``L`` (it reaches ``L - h / 4`` at ``|x| =
    L``), and equal to the hard clip outside the band.  With ``h = 0`` it is
    the hard clip, whose Jacobian is taken as 1 for ``|x| < L`` and 0 for
    ``|x| >= L`` (the derivative does not exist at the corner ``|x| = L``).
    NaN passes through.

    Examples
    --------
    >>> from nfblocks.blocks.saturation import torque_saturation
    >>> sat = torque_saturation([10.0, 5.0])
    >>> sat.input_labels, sat.output_labels
    (['tau_c[0]', 'tau_c[1]'], ['tau[0]', 'tau[1]'])
    >>> sat.output(0, [], [25.0, -3.0]).tolist()
    [10.0, -3.0]
    >>> sat.output(0, [], [25.0, -30.0], params={'limits': 20.0}).tolist()
    [20.0, -20.0]
    >>> soft = torque_saturation(10.0, smooth=2.0)
    >>> soft.output(0, [], [10.0, 7.0]).tolist()    # L - h/4 at the limit
    [9.5, 7.0]
    """
    model_limits = getattr(limits, 'effort_limits', None)
    if model_limits is not None:
        limits = model_limits
    if isinstance(limits, (bool, np.bool_, str, bytes)) or limits is None:
        raise TypeError(f"limits must be a number, {n or 'n'} numbers or a "
                        f"model with effort_limits, got {limits!r}")
    arr = floats('limits', limits)
    if arr.ndim > 1:
        raise ValueError(f"limits must be a scalar or a vector, got shape "
                         f"{arr.shape}")
    if n is not None:
        n = integer('n', n, minimum=1)
    if arr.ndim == 1:
        if n is not None and arr.size != n:
            raise ValueError(f"limits has {arr.size} entries but n={n}")
        if not arr.size:
            raise ValueError("limits must have one entry per joint, got "
                             "none ([])")
        n = arr.size
    elif n is None:
        n = 2
    n = int(n)
    convert = VectorConvert('limits', n, positive=True, allow_inf=True)
    L = convert(arr)
    d = 0.0 if smooth is None else ScalarConvert(
        'smooth', nonnegative=True)(smooth)
    return Block(
        None, _saturation_output,
        inputs=names(inputs, signals('tau_c', n), 'input', 'inputs'),
        outputs=names(outputs, signals('tau', n), 'output', 'outputs'),
        params={'limits': param(L, convert,
                                'effort limits L_i > 0 (N m; inf: none)'),
                'smooth': param(d, ScalarConvert('smooth', nonnegative=True),
                                'half-width of the C1 blend band around '
                                'each limit (N m; 0: hard clip)')},
        feedthrough=np.eye(n, dtype=bool), jacobian=_saturation_jacobian,
        name=name,
        doc={'summary': 'actuator saturation tau = clip(tau_c, -L, L)'
                        + ('' if smooth is None else ', C1-blended'),
             'equations': 'effort limits; not part of the paper'})


def _saturation_output(t, x, u, p, y):
    d = p.smooth
    for i in range(y.size):
        L = p.limits[i]
        h = min(d, L)
        v = u[i]
        a = abs(v)
        if not a > L - h:                 # inside (NaN passes through)
            y[i] = v
        elif a >= L + h:                  # saturated
            y[i] = math.copysign(L, v)
        else:                             # the blend band (h > 0 here)
            s = a - (L - h)
            y[i] = math.copysign(a - s * s / (4.0 * h), v)


def _saturation_jacobian(t, x, u, p):
    n = u.size
    D = np.zeros((n, n))
    for i in range(n):
        L = p.limits[i]
        h = min(p.smooth, L)
        a = abs(u[i])
        if a < L - h:
            D[i, i] = 1.0
        elif a < L + h:                   # the band (h > 0 here)
            D[i, i] = 1.0 - (a - (L - h)) / (2.0 * h)
    return (np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), D)
