"""Design helpers: numbers for the blocks, computed from a model.

:func:`nfn_centres` places the output-partition centres ``Xf`` of the NFN
estimator (:func:`~nfblocks.nfn_estimator`, eq. 19) from a nominal model
and the reference, so that an arm of any size gets its centres without
hand tuning.
"""

from __future__ import annotations


import numpy as np

from .._checks import integer, real, vector
from ..models.arm import check_model
from .reference import _reference_function, _reference_source, _reference_times

__all__ = ['nfn_centres']


def nfn_centres(model, reference, T, m=5, *, margin=0.1, min_margin=1.0,
                dt=0.01):
    """Output-partition centres for the NFN, from the torque the reference
    needs.

    For each joint ``i`` the ``m`` centres ``Xf_i`` are spread evenly over
    ``[lo_i - pad_i, hi_i + pad_i]``, where ``[lo_i, hi_i]`` is the range of
    the inverse-dynamics torque ``model.inverse_dynamics(qd, dqd, ddqd)``
    along the reference over ``0 <= t <= T`` and ``pad_i = max(margin (hi_i
    - lo_i), min_margin)``.

    This is our rule, not the paper's: the paper chose its centres
    "arbitrarily" (section 6) and gives them for the two-link arm only.  The
    rule spans the torques that the reference needs on the nominal model
    (friction included, no disturbance), with room for the model's error
    and the disturbances the loop must reject.

    Parameters
    ----------
    model : Manipulator
        The nominal model (any :class:`~nfblocks.Manipulator`: a
        :class:`~nfblocks.TwoLinkArm`, :class:`~nfblocks.PlanarArm`,
        :class:`~nfblocks.SerialArm`, ...).
    reference : control.InputOutputSystem
        A reference block without inputs or states whose ``3 n`` outputs are
        ``qd``, ``dqd``, ``ddqd`` in that order (every reference of
        :mod:`nfblocks.blocks.reference`); it is evaluated through its
        output function, ``reference.output(t, [], [])``, with its current
        params.
    T : float
        Horizon (s), > 0.
    m : int, optional
        Number of output partitions per joint, at least 2 (default 5, the
        paper's).
    margin : float or array_like, shape (n,), optional
        Margin on each side, as a fraction of the joint's torque range
        (default 0.1: 10 %).
    min_margin : float or array_like, shape (n,), optional
        Least margin on each side, N m (N for a prismatic joint); default
        1.  It keeps the centres of a joint whose torque hardly changes
        apart (its range may be zero).
    dt : float, optional
        Spacing of the time grid the torque is evaluated on (default
        0.01 s, the paper's output grid); the grid also holds ``T`` and the
        reference's ``breakpoints`` in ``[0, T]``.

    Returns
    -------
    centres : ndarray, shape (n, m)
        Increasing along each row: the ``centres`` argument of
        :func:`~nfblocks.nfn_estimator`.

    Raises
    ------
    TypeError
        `model` is not a manipulator, `reference` not a system, or a number
        is not a number.
    ValueError
        ``m < 2``, ``T`` or ``dt`` not > 0, a negative margin, a reference
        with inputs or states or without ``3 n`` outputs, or a torque that
        is not finite.

    Examples
    --------
    The paper's two-link arm and reference ``q_d = [sin t, cos t]`` over one
    period.  The paper's hand-picked rows, ``[-35, -15, 30, 75, 100]`` and
    ``[10, 20, 75, 110, 170]``, are much wider: its runs start at rest, off
    the reference, and the start-up torques are far larger than those the
    reference itself needs.

    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.blocks.design import nfn_centres
    >>> arm, ref = nfb.TwoLinkArm(), nfb.sinusoid_reference()
    >>> Xf = nfn_centres(arm, ref, 2 * np.pi)
    >>> Xf.round(1)
    array([[ 7.2, 12.7, 18.2, 23.7, 29.1],
           [-1.3,  2. ,  5.3,  8.5, 11.8]])
    >>> est = nfb.nfn_estimator(Xf, [1.8, 1.5], modification=None)
    >>> est.nstates
    100
    >>> nfn_centres(arm, ref, 2 * np.pi, m=1)
    Traceback (most recent call last):
    ...
    ValueError: m must be an integer >= 2 (one centre cannot span a torque range), got 1
    """
    n = check_model(model)
    m = integer('m', m, minimum=2,
                meaning='one centre cannot span a torque range')
    T = real('T', T, positive=True)
    dt = real('dt', dt, positive=True)
    margin, min_margin = (
        vector(nm, v, n, nonnegative=True, what='numbers (one per joint)')
        for nm, v in (('margin', margin), ('min_margin', min_margin)))
    _reference_source(reference, n)

    times = _reference_times(reference, 0.0, T, dt)
    ref = _reference_function(reference)
    tau = np.empty((times.size, n))
    for j, t in enumerate(times):
        y = ref(t)
        if not np.isfinite(y).all():
            raise ValueError(f"the reference is not finite (first at t = "
                             f"{t:g} s)")
        tau[j] = model.inverse_dynamics(y[:n], y[n:2 * n], y[2 * n:])
    if not np.all(np.isfinite(tau)):
        bad = times[np.argmax(~np.all(np.isfinite(tau), axis=1))]
        raise ValueError(f"the inverse-dynamics torque along the reference "
                         f"is not finite (first at t = {bad:g} s)")
    lo, hi = tau.min(axis=0), tau.max(axis=0)
    pad = np.maximum(margin * (hi - lo), min_margin)
    # the ends exactly lo - pad and hi + pad; no row is all zero (pad > 0
    # or hi > lo, m >= 2)
    frac = np.linspace(0.0, 1.0, m)
    a, b = lo - pad, hi + pad
    centres = a[:, None] + (b - a)[:, None] * frac[None, :]
    centres[:, -1] = b
    if np.any(np.diff(centres, axis=1) <= 0):
        raise ValueError(
            f"the centres are not strictly increasing on some joint (torque "
            f"range [{lo.tolist()}, {hi.tolist()}], margins {pad.tolist()}): "
            f"give a positive min_margin")
    return centres
