"""The manipulator plant as a :class:`~nfblocks.Block` (the paper's eq. 11)."""

from __future__ import annotations


import numpy as np

from ..models.arm import PlanarArm, TwoLinkArm, Friction, check_model, \
    numerical_jacobians
from ..models.kernels import forward_dynamics, forward_jacobians
from ..models import serial_kernels as _sk
from ..models.serial import SerialArm, KERNEL_PARAMS as SERIAL_PARAMS
from ._block import DefaultConvert, param
from ._util import ScalarConvert, VectorConvert, kernel_tuple, names, signals
from .kinds import ArmPlantBlock

__all__ = ['arm_plant', 'PlanarArmPlant', 'SerialArmPlant',
           'ManipulatorPlant', 'planar_params', 'plant_model',
           'serial_params', 'serial_model']

#: The kernel parameters of a planar arm, in the kernels' argument order.
KERNEL_PARAMS = ('masses', 'lengths', 'g', 'viscous', 'coulomb', 'smoothing')


class Frozen:
    """A param converter whose arrays come out read-only (as the defaults
    are), so the jitted kernels see one array type whether a param is its
    default or given at run time.  A class, so blocks pickle."""

    __slots__ = ('convert',)

    def __init__(self, convert):
        self.convert = convert

    def __call__(self, value):
        value = self.convert(value)
        if isinstance(value, np.ndarray):
            value = np.array(value)
            value.setflags(write=False)
        return value

    def __getstate__(self):
        return self.convert

    def __setstate__(self, state):
        self.convert = state


def planar_params(model, suffix='', what='the arm'):
    """The params of a block that runs the planar kernels on ``model``.

    Parameters
    ----------
    model : PlanarArm
    suffix : str, optional
        Appended to every name (``'_hat'`` for a controller's nominal model,
        so that it never collides with the plant's in one loop).
    what : str, optional
        Whose parameters they are, for the catalogue lines.

    Returns
    -------
    dict
        ``{name: ParamSpec}`` for ``masses``, ``lengths``, ``g``,
        ``viscous``, ``coulomb``, ``smoothing`` (each with ``suffix``).
    """
    n = model.n
    kp = model.kernel_params()
    doc = {'masses': f'tip masses of {what}, kg (> 0)',
           'lengths': f'link lengths of {what}, m (> 0)',
           'g': f'gravity of {what}, m/s^2 (>= 0)',
           'viscous': f'viscous friction of {what}, N m s/rad (>= 0)',
           'coulomb': f'Coulomb friction of {what}, N m (>= 0)',
           'smoothing': f'Coulomb smoothing rate of {what}, rad/s (> 0)'}
    conv = {'masses': lambda k: VectorConvert(k, n, positive=True),
            'lengths': lambda k: VectorConvert(k, n, positive=True),
            'g': lambda k: ScalarConvert(k, nonnegative=True),
            'viscous': lambda k: VectorConvert(k, n, nonnegative=True),
            'coulomb': lambda k: VectorConvert(k, n, nonnegative=True),
            'smoothing': lambda k: ScalarConvert(k, positive=True)}
    return _model_params(kp, conv, doc, suffix)


def _model_params(kp, conv, doc, suffix):
    """``{name + suffix: ParamSpec}`` of the model numbers ``kp`` (the
    keys of ``conv``), each converted by ``conv[name](its name)`` into a
    read-only array, with its catalogue line ``doc[name]``."""
    return {key + suffix: param(kp[key], Frozen(conv[key](key + suffix)),
                                doc=doc[key])
            for key in conv}


#: The link data of a :class:`~nfblocks.SerialArm` that its blocks take as
#: run-time params (the rest -- parents, joint types, axes, joint
#: placements -- is the chain's structure, the blocks' constants).
SERIAL_FLOATS = ('masses', 'coms', 'inertias', 'armature', 'g', 'viscous',
                 'coulomb', 'smoothing')


class _Shaped:
    """Param conversion of an array of one shape: finite floats of exactly
    ``shape`` (no broadcasting of a scalar), optionally symmetric in the
    last two axes.  A class, so blocks pickle."""

    __slots__ = ('name', 'shape', 'symmetric')

    def __init__(self, name, shape, symmetric=False):
        self.name, self.shape = name, tuple(int(k) for k in shape)
        self.symmetric = bool(symmetric)

    def __call__(self, value):
        if np.ndim(value) == 0 or np.shape(value) != self.shape:
            raise ValueError(f"param {self.name!r} must have shape "
                             f"{self.shape}, got {value!r}")
        arr = DefaultConvert(self.name, np.zeros(self.shape))(value)
        if self.symmetric and np.abs(arr - np.swapaxes(arr, -1, -2)).max() \
                > 1e-12 * max(1.0, np.abs(arr).max()):
            raise ValueError(f"param {self.name!r} must be symmetric "
                             f"matrices")
        return arr

    def __getstate__(self):
        return (self.name, self.shape, self.symmetric)

    def __setstate__(self, state):
        self.name, self.shape, self.symmetric = state


def serial_params(model, suffix='', what='the arm'):
    """The params of a block that runs the serial-chain kernels on
    ``model``: its link data :data:`SERIAL_FLOATS` (each name with
    ``suffix``), so a payload or friction sweep needs no new block.

    Parameters
    ----------
    model : SerialArm
    suffix : str, optional
        ``'_hat'`` for a controller's nominal model.
    what : str, optional
        Whose parameters they are, for the catalogue lines.

    Returns
    -------
    dict
        ``{name: ParamSpec}`` (an example in :func:`serial_model`).
    """
    n = model.n
    kp = model.kernel_params()
    doc = {'masses': f'link masses of {what}, kg (>= 0)',
           'coms': f'centres of mass of {what} in the link frames, m',
           'inertias': f'link inertias of {what} about their centres of '
                       f'mass, kg m^2 (symmetric)',
           'armature': f'rotor inertias of {what}, kg m^2 (>= 0)',
           'g': f'gravity vector of {what} in the base frame, m/s^2',
           'viscous': f'viscous friction of {what}, N m s/rad (>= 0)',
           'coulomb': f'Coulomb friction of {what}, N m (>= 0)',
           'smoothing': f'Coulomb smoothing rate of {what}, rad/s (> 0)'}
    conv = {'masses': lambda k: VectorConvert(k, n, nonnegative=True),
            'coms': lambda k: _Shaped(k, (n, 3)),
            'inertias': lambda k: _Shaped(k, (n, 3, 3), symmetric=True),
            'armature': lambda k: VectorConvert(k, n, nonnegative=True),
            'g': lambda k: _Shaped(k, (3,)),
            'viscous': lambda k: VectorConvert(k, n, nonnegative=True),
            'coulomb': lambda k: VectorConvert(k, n, nonnegative=True),
            'smoothing': lambda k: ScalarConvert(k, positive=True)}
    return _model_params(kp, conv, doc, suffix)


def serial_model(model, p, suffix=''):
    """``model`` with the link data of the kernel tuple ``p`` (the same
    object when they are its own).

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> arm = nfb.SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
    ...                     rotations=[np.eye(3)], translations=[[0, 0, 0]],
    ...                     masses=[1.0], coms=[[0.5, 0, 0]],
    ...                     inertias=[np.eye(3) * 0.01])
    >>> sorted(serial_params(arm, '_hat'))[:3]
    ['armature_hat', 'coms_hat', 'coulomb_hat']
    >>> plant = nfb.arm_plant(arm)
    >>> serial_model(arm, plant.p) is arm
    True
    >>> heavy = serial_model(arm, plant.param_tuple({'masses': 2.0}))
    >>> heavy == arm.replace(masses=[2.0])
    True
    """
    kp = model.kernel_params()
    vals = {k: getattr(p, k + suffix) for k in SERIAL_FLOATS}
    if all(np.array_equal(vals[k], kp[k]) for k in SERIAL_FLOATS):
        return model
    friction = None
    if np.any(vals['viscous']) or np.any(vals['coulomb']):
        friction = Friction(viscous=np.array(vals['viscous']),
                            coulomb=np.array(vals['coulomb']),
                            smoothing=float(vals['smoothing']))
    return model.replace(masses=vals['masses'], coms=vals['coms'],
                         inertias=vals['inertias'],
                         armature=vals['armature'], g=vals['g'],
                         friction=friction)


def _model_from(values, n, suffix=''):
    """A :class:`PlanarArm` (a :class:`TwoLinkArm` for two links) from
    kernel-parameter values."""
    v = {k: values[k + suffix] for k in KERNEL_PARAMS}
    vis, cou = np.asarray(v['viscous']), np.asarray(v['coulomb'])
    friction = None
    if np.any(vis != 0) or np.any(cou != 0) or v['smoothing'] != 1e-2:
        friction = Friction(tuple(vis.tolist()), tuple(cou.tolist()),
                            float(v['smoothing']))
    masses = np.asarray(v['masses']).tolist()
    lengths = np.asarray(v['lengths']).tolist()
    if n == 2:
        return TwoLinkArm(masses[0], masses[1], lengths[0], lengths[1],
                          v['g'], friction)
    return PlanarArm(masses, lengths, v['g'], friction)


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


# ---------------------------------------------------------------------------
# kernels
# ---------------------------------------------------------------------------

def _segment(t, switch_times):
    """How many switch times are <= t (0: before the first switch)."""
    k = 0
    while k < switch_times.size and t >= switch_times[k]:
        k += 1
    return k


try:                                # the plant kernel calls it when jitted
    import numba as _numba
    _segment = _numba.njit(cache=True, nogil=True)(_segment)
except ImportError:                 # pragma: no cover - no numba
    pass


def _planar_update(t, x, u, p, dx):
    n = x.size // 2
    for i in range(n):
        dx[i] = x[n + i]
    k = _segment(t, p.switch_times)
    if k == 0:
        forward_dynamics(x[:n], x[n:], u[:n], u[n:], p.masses, p.lengths,
                         p.g, p.viscous, p.coulomb, p.smoothing, dx[n:])
    else:
        j = k - 1
        forward_dynamics(x[:n], x[n:], u[:n], u[n:], p.seg_masses[j],
                         p.seg_lengths[j], p.seg_g[j], p.seg_viscous[j],
                         p.seg_coulomb[j], p.seg_smoothing[j], dx[n:])


def _states_output(t, x, u, p, y):
    for i in range(x.size):
        y[i] = x[i]


def _linear_parts(n, Jq, Jdq, Jtau):
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = Jq
    A[n:, n:] = Jdq
    B = np.zeros((2 * n, 2 * n))
    B[n:, :n] = Jtau
    B[n:, n:] = -Jtau
    return A, B, np.eye(2 * n), np.zeros((2 * n, 2 * n))


def _planar_jacobian(t, x, u, p):
    n = x.size // 2
    k = _segment(t, p.switch_times)
    if k == 0:
        args = (p.masses, p.lengths, p.g, p.viscous, p.coulomb, p.smoothing)
    else:
        j = k - 1
        args = (p.seg_masses[j], p.seg_lengths[j], p.seg_g[j],
                p.seg_viscous[j], p.seg_coulomb[j], p.seg_smoothing[j])
    J = np.empty((3, n, n))
    forward_jacobians(x[:n], x[n:], u[:n], u[n:], *args, J[0], J[1], J[2])
    return _linear_parts(n, J[0], J[1], J[2])


def _serial_update(t, x, u, p, dx):
    n = x.size // 2
    for i in range(n):
        dx[i] = x[n + i]
    _sk.forward_dynamics(x[:n], x[n:], u[:n], u[n:], p.parents,
                         p.joint_types, p.axes, p.rotations, p.translations,
                         p.masses, p.coms, p.inertias, p.armature, p.g,
                         p.viscous, p.coulomb, p.smoothing, dx[n:])


class _SerialJacobian:
    """The analytic Jacobian of a :class:`~nfblocks.SerialArm` plant, from
    the model's ``jacobians`` (Python; a class, so the block pickles)."""

    __slots__ = ('model',)

    def __init__(self, model):
        self.model = model

    def __call__(self, t, x, u, p):
        n = x.size // 2
        Jq, Jdq, Jtau = serial_model(self.model, p).jacobians(
            x[:n], x[n:], u[:n], u[n:])
        return _linear_parts(n, Jq, Jdq, Jtau)

    def __getstate__(self):
        return self.model

    def __setstate__(self, state):
        self.model = state


def _model_update(t, x, u, p, dx):
    """Python-only: calls the model object's ``forward_dynamics``."""
    n = x.size // 2
    m = p.models[_segment(t, p.switch_times)]
    dx[:n] = x[n:]
    dx[n:] = m.forward_dynamics(x[:n], x[n:], u[:n], u[n:])


def _model_jacobian(t, x, u, p):
    n = x.size // 2
    m = p.models[_segment(t, p.switch_times)]
    jac = getattr(m, 'jacobians', None)
    if jac is None:
        Jq, Jdq, Jtau = numerical_jacobians(m, x[:n], x[n:], u[:n], u[n:])
    else:
        Jq, Jdq, Jtau = jac(x[:n], x[n:], u[:n], u[n:])
    return _linear_parts(n, Jq, Jdq, Jtau)


# ---------------------------------------------------------------------------
# the blocks and the factory
# ---------------------------------------------------------------------------

def _segment_model(p, n, k):
    """The arm of segment ``k`` of a planar plant's kernel tuple ``p``: from
    its params before the first switch (``k = 0``), else from the
    constants of that segment."""
    if k == 0:
        return _model_from(p._asdict(), n)
    return _model_from({key: getattr(p, 'seg_' + key)[k - 1]
                        for key in KERNEL_PARAMS}, n)


class PlanarArmPlant(ArmPlantBlock):
    """The plant :func:`arm_plant` makes of a :class:`~nfblocks.PlanarArm`
    (any bundled model): the planar kernels, the arm's numbers as
    run-time params, its schedule's segments as constants.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> plant = nfb.arm_plant(arm, schedule=[(5.0, arm.replace(m2=0.8))])
    >>> type(plant).__name__, plant.model_at(6.0).m2
    ('PlanarArmPlant', 0.8)
    """

    def model_at(self, t, params=None):
        """A new :class:`~nfblocks.PlanarArm` (a
        :class:`~nfblocks.TwoLinkArm` for two links) with the numbers of
        the segment that holds at ``t``: the params before the first
        switch, the segment's after."""
        p = kernel_tuple(self, params)
        return _segment_model(p, self.nstates // 2,
                              _segment(float(t), p.switch_times))

    def model_function(self, params=None):
        """:meth:`model_at` as a function of time, each segment's arm built
        once (with the params of this call)."""
        p = kernel_tuple(self, params)
        models = [_segment_model(p, self.nstates // 2, k)
                  for k in range(p.switch_times.size + 1)]
        return lambda t: models[_segment(float(t), p.switch_times)]


class SerialArmPlant(ArmPlantBlock):
    """The plant :func:`arm_plant` makes of a :class:`~nfblocks.SerialArm`:
    the serial-chain kernels, the chain's structure as constants, its link
    data as run-time params.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> arm = nfb.SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
    ...                     rotations=[np.eye(3)], translations=[[0, 0, 0]],
    ...                     masses=[1.0], coms=[[0.5, 0, 0]],
    ...                     inertias=[np.eye(3) * 0.01])
    >>> plant = nfb.arm_plant(arm)
    >>> plant.model_at(0.0) is arm
    True
    >>> plant.model_at(0.0, {'masses': 2.0}) == arm.replace(masses=[2.0])
    True
    """

    def model_at(self, t, params=None):
        """The arm with the link data of the params
        (:func:`serial_model`), the same at every ``t``."""
        return serial_model(self._kernel_jacobian.model,
                            kernel_tuple(self, params))

    def model_function(self, params=None):
        """:meth:`model_at` as a function of time (one arm, built once)."""
        model = self.model_at(0.0, params)
        return lambda t: model


class ManipulatorPlant(ArmPlantBlock):
    """The plant :func:`arm_plant` makes of any other
    :class:`~nfblocks.Manipulator` (or of a schedule of models that are not
    all planar): Python kernels calling the models' ``forward_dynamics``,
    no params.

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
    >>> plant = nfb.arm_plant(user)
    >>> type(plant).__name__, plant.model_at(0.0) is user
    ('ManipulatorPlant', True)
    """

    def model_at(self, t, params=None):
        """The model object of the segment that holds at ``t``."""
        p = kernel_tuple(self, params)
        return p.models[_segment(float(t), p.switch_times)]


def arm_plant(model, *, schedule=None, q0=None, dq0=None, name='plant',
              inputs=None, outputs=None, states=None):
    """Manipulator plant block: ``M ddq + Vm dq + G + F + tau_d = tau``.

    Parameters
    ----------
    model : Manipulator
        The true arm (e.g. :class:`~nfblocks.TwoLinkArm`).  A
        :class:`~nfblocks.PlanarArm` (any bundled model) runs the planar
        kernels, jitted by numba, with its numbers as run-time params; any
        other object meeting the :class:`~nfblocks.Manipulator` protocol is
        called through its ``forward_dynamics`` (a Python kernel that numba
        does not compile, and no params).  A
        :class:`~nfblocks.SerialArm` runs the serial kernels
        (:mod:`nfblocks.models.serial_kernels`: RNEA, CRBA and a Cholesky
        solve), jitted by numba, with its link data as block *constants*
        (no run-time params), and its ``jacobians`` as the block's
        analytic linearization.
    schedule : sequence of (float, Manipulator), optional
        Piecewise-constant parameter schedule: from each time on (s), the
        plant follows that model.  Scenario 3 of the paper (the load is
        dropped at 5 s) is ``schedule=[(5.0, model.replace(m2=0.8))]``.
        A :class:`~nfblocks.SerialArm` plant refuses a schedule
        (ValueError).  For planar models the switch times and each
        segment's parameters are constants of the block
        (``switch_times``, ``seg_masses``, ...): before the first switch the block's params apply (so
        ``params={'masses': ...}`` changes them), from a switch on that
        segment's fixed values.  Controllers that carry their own nominal
        model (CT-PD) do not see it.  The switch times are the block's
        ``breakpoints``, so that :func:`~nfblocks.simulate` restarts the
        integrator there.
    q0, dq0 : array_like, optional
        Initial joint angles and rates (default zero), stored as ``sys.x0``.
    name : str, optional
        System name (default ``'plant'``).
    inputs, outputs, states : list of str, optional
        Override the default signal names.

    Returns
    -------
    sys : PlanarArmPlant, SerialArmPlant or ManipulatorPlant
        An :class:`~nfblocks.ArmPlantBlock` (``sys.model_at(t, params)``
        is the arm it follows), with the analytic linearization
        ``sys.jacobian(t, x, u, params=None)``; no feedthrough.

    Notes
    -----
    =========  =====================  ===================================
    kind       names                  meaning
    =========  =====================  ===================================
    states     ``q[i]``, ``dq[i]``    joint angles (rad) and rates (rad/s)
    inputs     ``tau[i]``             applied torque, N m (eq. 11)
    inputs     ``tau_d[i]``           disturbance torque, N m (eq. 11)
    outputs    ``q[i]``, ``dq[i]``    the states
    params     ``masses``,            the true arm's tip masses (kg), link
               ``lengths``, ``g``,    lengths (m), gravity (m/s^2) and
               ``viscous``,           friction (planar models only; see
               ``coulomb``,           :meth:`PlanarArm.kernel_params
               ``smoothing``          <nfblocks.PlanarArm.kernel_params>`)
    constants  ``parents``, ...,      a :class:`~nfblocks.SerialArm`'s link
               ``g``, ``viscous``,    data, gravity and friction (see
               ``coulomb``,           :meth:`SerialArm.kernel_params
               ``smoothing``          <nfblocks.SerialArm.kernel_params>`)
    =========  =====================  ===================================

    Dynamics (eq. 11): ``ddq = M^-1 (tau - Vm dq - G - F - tau_d)``.  The
    paper prints ``[dx3 dx4]^T = -M^-1 (N + tau)``; that sign is a typo.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> plant = nfb.arm_plant(nfb.TwoLinkArm())
    >>> plant.input_labels
    ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']
    >>> plant.output_labels
    ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']
    >>> sorted(plant.params)
    ['coulomb', 'g', 'lengths', 'masses', 'smoothing', 'viscous']
    """
    n = check_model(model)
    times, models = _check_schedule(schedule, model)
    x0 = np.zeros(2 * n)
    for arg, value, sl in (('q0', q0, slice(0, n)),
                           ('dq0', dq0, slice(n, 2 * n))):
        if value is not None:
            try:
                v = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise TypeError(f"{arg} must be {n} numbers, got "
                                f"{value!r}") from None
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(
                    f"{arg} must be a finite array of shape ({n},), got "
                    f"{value!r}")
            x0[sl] = v
    switch_times = np.array(times, dtype=float)
    if isinstance(model, SerialArm):
        if times:
            raise ValueError(
                "arm_plant does not take a schedule for a SerialArm; give "
                "its link data (masses, coms, ...) as params of each run, "
                "or build one plant per model")
        kp = model.kernel_params()
        constants = {key: kp[key] for key in SERIAL_PARAMS
                     if key not in SERIAL_FLOATS}
        update, jacobian = _serial_update, _SerialJacobian(model)
        params = serial_params(model, what='the true arm')
        times = ()
        kind = SerialArmPlant
    elif all(isinstance(m, PlanarArm) for m in (model,) + models):
        segs = [m.kernel_params() for m in models]
        constants = {'switch_times': switch_times}
        for key in KERNEL_PARAMS:
            if key in ('g', 'smoothing'):
                table = np.array([s[key] for s in segs], dtype=float)
            else:
                table = np.array([s[key] for s in segs],
                                 dtype=float).reshape(len(segs), n)
            constants['seg_' + key] = table
        update, jacobian = _planar_update, _planar_jacobian
        params = planar_params(model, what='the true arm')
        kind = PlanarArmPlant
    else:
        constants = {'switch_times': switch_times,
                     'models': (model,) + models}
        update, jacobian = _model_update, _model_jacobian
        params = {}
        kind = ManipulatorPlant
    return kind(
        update, _states_output,
        inputs=names(inputs, signals('tau', n) + signals('tau_d', n),
                     'input', 'inputs'),
        outputs=names(outputs, signals('q', n) + signals('dq', n),
                      'output', 'outputs'),
        states=names(states, signals('q', n) + signals('dq', n), 'state',
                     'states'),
        params=params, constants=constants, x0=x0, feedthrough=False,
        jacobian=jacobian, breakpoints=times, name=name,
        doc={'summary': 'manipulator plant',
             'equations': 'ddq = M^-1 (tau - Vm dq - G - F - tau_d) '
                          '(eq. 11)'})


def plant_model(sys, params=None):
    """The arm a plant block follows, as a function of time.

    Parameters
    ----------
    sys : ArmPlantBlock
        A plant from :func:`arm_plant`, or a user's block of the kind.
    params : dict, optional
        Run-time params (as given to a simulation; unknown names ignored);
        the block's current params when None.

    Returns
    -------
    model_at : callable
        ``model_at(t) -> Manipulator``, the block's
        :meth:`~nfblocks.ArmPlantBlock.model_at` for ``params``: for a
        planar plant a new :class:`~nfblocks.PlanarArm` (a
        :class:`~nfblocks.TwoLinkArm` for two links) with the numbers of
        the segment that holds at ``t``; for a plant around a
        :class:`~nfblocks.SerialArm` or a user's model, that model object.

    Raises
    ------
    TypeError
        If ``sys`` is not an :class:`~nfblocks.ArmPlantBlock`.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> plant = nfb.arm_plant(arm, schedule=[(5.0, arm.replace(m2=0.8))])
    >>> model_at = plant_model(plant)
    >>> model_at(4.9).m2, model_at(5.0).m2
    (1.0, 0.8)
    >>> plant_model(plant, {'masses': [1.0, 0.5]})(0.0).m2
    0.5
    """
    if not isinstance(sys, ArmPlantBlock):
        raise TypeError(f"plant_model needs a plant block (an ArmPlantBlock, "
                        f"such as arm_plant's), got {sys!r}")
    return sys.model_function(params)
