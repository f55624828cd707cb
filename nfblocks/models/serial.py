"""Serial rigid-body arms from URDF: :class:`SerialArm`.

A :class:`SerialArm` is a :class:`~nfblocks.Manipulator` built from a URDF
file (or a Pinocchio model) of a robot whose joints are all 1-DoF revolute
or prismatic joints: UR5, Panda, KUKA and the like.  Pinocchio
(``pip install pin``, the ``robots`` extra of nfblocks) parses the URDF;
the arm keeps the link data it parsed (parent, joint type and axis, joint
placement, mass, centre of mass, rotational inertia per joint) and computes
its dynamics with the numba kernels of
:mod:`nfblocks.models.serial_kernels` (recursive Newton-Euler and composite
rigid body algorithms), so that :func:`~nfblocks.arm_plant` runs the same
physics compiled.  The Coriolis matrix and the analytic forward-dynamics
Jacobians come from Pinocchio (``computeCoriolisMatrix``,
``computeABADerivatives``).

The checks of a URDF made before Pinocchio parses it are in
``nfblocks.models._urdf``; the conversions between the link data and a
``pinocchio.Model``, and the checks of a model's bodies, in
``nfblocks.models._pinocchio_model``.

Nothing here imports Pinocchio at module load: nfblocks imports without it,
and an unpickled :class:`SerialArm` evaluates everything but
:meth:`~SerialArm.coriolis`, :meth:`~SerialArm.jacobians` and
:meth:`~SerialArm.pinocchio_model` without it.
"""

from __future__ import annotations

import math
import numbers
import threading

import numpy as np

from .._checks import floats, real
from . import serial_kernels as _sk
from ._pinocchio_model import (_build_model, _check_not_singular,
                               _first_attr, _link_rows, _pinocchio, _reduced)
from ._urdf import _read_urdf
from .arm import (Friction, _ArmModel, _check_friction, _friction_params,
                  _frozen)

__all__ = ['SerialArm', 'KERNEL_PARAMS']

#: The kernel parameters of a serial arm, in the kernels' argument order
#: (:mod:`nfblocks.models.serial_kernels`).
KERNEL_PARAMS = ('parents', 'joint_types', 'axes', 'rotations',
                 'translations', 'masses', 'coms', 'inertias', 'armature',
                 'g', 'viscous', 'coulomb', 'smoothing')

_LINK_DATA = KERNEL_PARAMS[:9]
_TYPE_NAMES = ('revolute', 'prismatic')


def _gravity_vector(g, default):
    """The gravity vector from ``g``: None (``default``), a magnitude
    (along ``default``, or -z when ``default`` is zero) or a 3-vector."""
    default = np.asarray(default, dtype=float)
    if g is None:
        return default
    if isinstance(g, np.ndarray) and g.ndim == 0:
        g = g[()]
    if isinstance(g, (numbers.Real, np.integer, np.floating)) and \
            not isinstance(g, (bool, np.bool_)):
        mag = real('g', g, nonnegative=True)
        norm = float(np.linalg.norm(default))
        direction = default / norm if norm > 0 else np.array([0.0, 0.0,
                                                              -1.0])
        return mag * direction
    if isinstance(g, (str, bytes, bool, np.bool_)):
        raise TypeError(f"g must be a number or 3 numbers, got {g!r}")
    try:
        v = np.array(g, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"g must be a number or 3 numbers, got {g!r}") \
            from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"g must be a finite number or a finite 3-vector "
                         f"(m/s^2, base frame), got {g!r}")
    return v


def _rebuild_serial(kwargs):
    return SerialArm(**kwargs)


class SerialArm(_ArmModel):
    """A serial (tree) rigid-body arm of 1-DoF revolute/prismatic joints.

    Usually built with :meth:`from_urdf` or :meth:`from_pinocchio`; the
    constructor takes the link data directly (the arrays of
    :meth:`kernel_params`, described in
    :mod:`nfblocks.models.serial_kernels`).  The model meets the
    :class:`~nfblocks.Manipulator` protocol with the same semantics as
    :class:`~nfblocks.PlanarArm`::

        tau = M(q) ddq + Vm(q, dq) dq + G(q) + F(dq) + tau_d

    where ``M`` comes from the composite-rigid-body algorithm (armature
    on the diagonal), ``Vm dq + G`` from recursive Newton-Euler, ``F``
    is a :class:`~nfblocks.Friction` (from the URDF's ``<dynamics
    damping friction>``: viscous and tanh-smoothed Coulomb) and ``Vm`` is
    Pinocchio's Coriolis matrix (``Mdot - 2 Vm`` skew-symmetric).  The
    model is immutable; :meth:`replace` changes gravity or friction.

    Parameters
    ----------
    parents : array_like of int, shape (n,)
        Parent joint of each joint (``-1``: the base); parents come before
        their children.
    joint_types : array_like of int, shape (n,)
        ``0`` revolute, ``1`` prismatic.
    axes : array_like, shape (n, 3)
        Unit joint axes in the joint frames.
    rotations, translations : array_like, shapes (n, 3, 3) and (n, 3)
        Placement of each joint frame in its parent's at ``q = 0``.
    masses : array_like, shape (n,)
        Body masses, kg (>= 0).
    coms : array_like, shape (n, 3)
        Centres of mass in the joint frames, m.
    inertias : array_like, shape (n, 3, 3)
        Rotational inertias about the centres of mass, kg m^2 (symmetric).
    armature : array_like, shape (n,), optional
        Rotor inertias added to the diagonal of ``M`` (default zero).
    g : float or array_like of 3 floats, optional
        Gravity: a vector in the base frame (m/s^2), or a magnitude along
        ``-z``.  Default ``(0, 0, -9.81)``.
    friction : Friction, optional
        Joint friction; default none.
    joint_names : sequence of str, optional
        Default ``joint0``, ``joint1``, ...
    position_limits : array_like, shape (n, 2), optional
        Lower and upper joint positions (rad or m); default unlimited.
    velocity_limits, effort_limits : array_like, shape (n,), optional
        Joint speed (rad/s or m/s) and effort (N m or N) limits; default
        unlimited.
    name : str, optional
        The robot's name.

    Attributes
    ----------
    n : int
        Number of joints.
    g : tuple of 3 floats
        The gravity vector (m/s^2, base frame).
    friction_model : Friction or None
    joint_names : tuple of str
    joint_kinds : tuple of str
        ``'revolute'`` or ``'prismatic'`` per joint.
    position_limits, velocity_limits, effort_limits : ndarray
        Read-only, as given (``inf`` where unlimited).
    armature : ndarray
        Read-only rotor inertias.

    Notes
    -----
    The limits are data only: nothing in the dynamics enforces them.
    Pickling keeps the link data (not a Pinocchio object), and the
    Pinocchio model that :meth:`coriolis` and :meth:`jacobians` use is
    rebuilt from it on demand.

    Examples
    --------
    One revolute joint about ``z`` carrying 2 kg at 0.5 m, gravity along
    ``-y`` (no Pinocchio needed to build it from link data):

    >>> import numpy as np
    >>> arm = SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
    ...                 rotations=[np.eye(3)], translations=[[0, 0, 0]],
    ...                 masses=[2.0], coms=[[0.5, 0, 0]],
    ...                 inertias=[np.zeros((3, 3))], g=[0, -9.8, 0])
    >>> arm.inertia([0.0]).tolist()
    [[0.5]]
    >>> round(float(arm.gravity([0.0])[0]), 12)
    9.8
    >>> arm.forward_dynamics([0.0], [0.0], [9.8]).round(12) + 0.0
    array([0.])
    """

    _kernels = _sk

    def __init__(self, *, parents, joint_types, axes, rotations,
                 translations, masses, coms, inertias, armature=None,
                 g=(0.0, 0.0, -9.81), friction=None, joint_names=None,
                 position_limits=None, velocity_limits=None,
                 effort_limits=None, name='robot'):
        parents = self._ints('parents', parents)
        n = parents.size
        if n == 0:
            raise ValueError("a SerialArm needs at least one joint")
        for i, par in enumerate(parents.tolist()):
            if not -1 <= par < i:
                raise ValueError(
                    f"parents[{i}] must be -1 (the base) or the index of an "
                    f"earlier joint, got {par}")
        joint_types = self._ints('joint_types', joint_types, n)
        if np.any((joint_types != 0) & (joint_types != 1)):
            raise ValueError(f"joint_types must be 0 (revolute) or 1 "
                             f"(prismatic), got {joint_types.tolist()}")
        axes = self._floats('axes', axes, (n, 3))
        norms = np.linalg.norm(axes, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-9):
            raise ValueError(f"axes must be unit vectors, got norms "
                             f"{norms.tolist()}")
        rotations = self._floats('rotations', rotations, (n, 3, 3))
        eye = np.einsum('nij,nkj->nik', rotations, rotations)
        if np.abs(eye - np.eye(3)).max() > 1e-9 or \
                np.any(np.linalg.det(rotations) < 0):
            raise ValueError("rotations must be proper rotation matrices")
        translations = self._floats('translations', translations, (n, 3))
        masses = self._floats('masses', masses, (n,))
        if np.any(masses < 0):
            raise ValueError(f"masses must be >= 0, got {masses.tolist()}")
        coms = self._floats('coms', coms, (n, 3))
        inertias = self._floats('inertias', inertias, (n, 3, 3))
        if np.abs(inertias - inertias.transpose(0, 2, 1)).max() > 1e-12 * \
                max(1.0, np.abs(inertias).max()):
            raise ValueError("inertias must be symmetric")
        armature = np.zeros(n) if armature is None else \
            self._floats('armature', armature, (n,))
        if np.any(armature < 0):
            raise ValueError(f"armature must be >= 0, got "
                             f"{armature.tolist()}")
        gvec = _gravity_vector(g, (0.0, 0.0, -9.81))
        friction = _check_friction(friction, n)
        if joint_names is None:
            joint_names = tuple(f'joint{i}' for i in range(n))
        else:
            joint_names = tuple(joint_names)
            if len(joint_names) != n or not all(
                    isinstance(s, str) for s in joint_names):
                raise ValueError(f"joint_names must be {n} strings, got "
                                 f"{joint_names!r}")
        if position_limits is None:
            position_limits = np.tile([-math.inf, math.inf], (n, 1))
        position_limits = self._floats('position_limits', position_limits,
                                       (n, 2), finite=False)
        limits = {}
        for key, value in (('velocity_limits', velocity_limits),
                           ('effort_limits', effort_limits)):
            limits[key] = np.full(n, math.inf) if value is None else \
                self._floats(key, value, (n,), finite=False)
        if not isinstance(name, str):
            raise TypeError(f"name must be a string, got {name!r}")
        kp = dict(parents=_frozen(parents, np.int64),
                  joint_types=_frozen(joint_types, np.int64),
                  axes=_frozen(axes), rotations=_frozen(rotations),
                  translations=_frozen(translations), masses=_frozen(masses),
                  coms=_frozen(coms), inertias=_frozen(inertias),
                  armature=_frozen(armature), g=_frozen(gvec),
                  **_friction_params(friction, n))
        set_ = object.__setattr__
        set_(self, 'n', n)
        set_(self, 'name', name)
        set_(self, 'joint_names', joint_names)
        set_(self, 'joint_kinds',
             tuple(_TYPE_NAMES[k] for k in joint_types.tolist()))
        set_(self, 'g', tuple(float(v) for v in gvec))
        set_(self, 'friction_model', friction)
        set_(self, 'armature', kp['armature'])
        set_(self, 'position_limits', _frozen(position_limits))
        set_(self, 'velocity_limits', _frozen(limits['velocity_limits']))
        set_(self, 'effort_limits', _frozen(limits['effort_limits']))
        set_(self, '_kp', kp)
        set_(self, '_kargs', tuple(kp[k] for k in _LINK_DATA))
        set_(self, '_dargs', tuple(kp[k] for k in KERNEL_PARAMS))
        set_(self, '_pin', None)
        set_(self, '_local', threading.local())

    @staticmethod
    def _ints(name, value, n=None):
        try:
            a = np.array(value)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be an array of integers, got "
                            f"{value!r}") from None
        if a.dtype.kind == 'f' and np.all(np.isfinite(a)) and \
                np.all(a == np.round(a)):
            a = a.astype(np.int64)
        if a.dtype.kind not in 'iu' or a.ndim != 1 or \
                (n is not None and a.shape != (n,)):
            shape = f"({n},)" if n is not None else "(n,)"
            raise ValueError(f"{name} must be integers of shape {shape}, "
                             f"got {value!r}")
        return a.astype(np.int64)

    @staticmethod
    def _floats(name, value, shape, finite=True):
        a = floats(name, value)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got shape "
                             f"{a.shape}")
        if (finite and not np.all(np.isfinite(a))) or np.any(np.isnan(a)):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return a

    # -- construction from Pinocchio -------------------------------------------
    @classmethod
    def from_pinocchio(cls, model, *, g=None, friction=None,
                       smoothing=1e-2, lock=None):
        """A :class:`SerialArm` from a ``pinocchio.Model``.

        Parameters
        ----------
        model : pinocchio.Model
            Every joint must be a 1-DoF revolute or prismatic joint
            (``nq == nv``): no free-flyer, spherical, planar, mimic or
            continuous (unbounded, ``nq = 2``) joints.
        g : float or array_like of 3 floats, optional
            Override the model's gravity: a vector in the base frame
            (m/s^2), or a magnitude along the model's gravity direction
            (``-z`` if the model has none).  Default ``model.gravity``.
        friction : Friction, optional
            Override the joint friction.  Default: from the model's
            ``damping`` (viscous, N m s/rad) and dry friction (the URDF's
            ``friction``, Coulomb, N m), smoothed over ``smoothing``; none
            when both are zero.
        smoothing : float, optional
            Rate (rad/s) of the tanh-smoothed Coulomb friction taken from
            the model (> 0).
        lock : sequence of str or dict, optional
            Joints to lock, by name: a sequence locks them at the model's
            neutral configuration, a ``{name: position}`` dict at the
            positions given (``pinocchio.buildReducedModel``).

        Returns
        -------
        SerialArm

        Raises
        ------
        ValueError
            The message names the joint and the value: a joint that is not
            1-DoF revolute or prismatic; a body whose mass is not a finite
            number >= 0, or whose centre of mass or rotational inertia is
            not finite, the inertia positive semidefinite; an inertia
            matrix ``M(q)`` singular at ``q = 0`` (a joint that moves
            nothing with mass or inertia about its axis); an unknown joint
            to lock.
        """
        pin = _pinocchio()
        if not isinstance(model, pin.Model):
            raise TypeError(f"model must be a pinocchio.Model, got "
                            f"{type(model).__name__}")
        if lock:
            model = _reduced(pin, model, lock)
        n = model.njoints - 1
        if n < 1:
            raise ValueError(f"model {model.name!r} has no joints")
        rows, names = _link_rows(model, _LINK_DATA)
        if model.nq != n or model.nv != n:
            raise ValueError(f"model {model.name!r} has nq = {model.nq}, "
                             f"nv = {model.nv} for {n} joints")
        rows['armature'] = np.array(model.armature, dtype=float)
        gvec = _gravity_vector(g, np.array(model.gravity.linear))
        if friction is None:
            damping = _first_attr(model, ('damping',))
            dry = _first_attr(model, ('upperDryFrictionLimit', 'friction'))
            damping = np.zeros(n) if damping is None else damping
            dry = np.zeros(n) if dry is None else np.abs(dry)
            if np.any(damping != 0) or np.any(dry != 0):
                friction = Friction(tuple(damping.tolist()),
                                    tuple(dry.tolist()),
                                    real('smoothing', smoothing, positive=True))
        lower = _first_attr(model, ('lowerPositionLimit',))
        upper = _first_attr(model, ('upperPositionLimit',))
        velocity = _first_attr(model, ('upperVelocityLimit',
                                       'velocityLimit'))
        effort = _first_attr(model, ('upperEffortLimit', 'effortLimit'))
        arm = cls(**rows, g=gvec, friction=friction,
                  joint_names=tuple(names),
                  position_limits=np.column_stack([lower, upper]),
                  velocity_limits=velocity, effort_limits=effort,
                  name=str(model.name) or 'robot')
        _check_not_singular(pin, model, arm)
        return arm
    @classmethod
    def from_urdf(cls, source, *, g=None, friction=None, smoothing=1e-2,
                  lock=None):
        """A :class:`SerialArm` from a URDF file or URDF text.

        Fixed joints are merged into their parent bodies by Pinocchio's
        parser.  The joints' ``<dynamics damping friction>`` give the
        friction and their ``<limit>`` the attributes
        :attr:`position_limits`, :attr:`velocity_limits` and
        :attr:`effort_limits`.

        Before Pinocchio parses it, the URDF's joints and links are checked
        (see Raises): Pinocchio's parser would accept some of these faults
        silently (a negative inertia, a ``<mimic>`` joint turned into an
        independent one, a ``mass="nan"`` read as no mass) or refuse them
        without saying where.  Links fixed to the base and joints locked
        with ``lock`` are not part of the arm's dynamics and are not
        checked, but for a joint type unknown to URDF and a malformed or
        zero axis.

        Parameters
        ----------
        source : str or os.PathLike
            A path to a ``.urdf`` file, or the URDF XML itself (a string
            containing ``<robot``).
        g, friction, smoothing, lock
            As for :meth:`from_pinocchio`.

        Returns
        -------
        SerialArm

        Raises
        ------
        FileNotFoundError
            ``source`` is neither URDF text nor an existing file.
        ValueError
            The URDF is not valid XML, or one of the faults below; the
            message names the joint or link and the value:

            - a joint that is not a 1-DoF revolute or prismatic joint: a
              ``spherical`` (unknown to URDF), ``floating`` or ``planar``
              one (lock it, or make it fixed), or a ``continuous`` one
              (give it limits and ``type="revolute"``);
            - a ``<mimic>`` joint: SerialArm has no coupled joints (lock
              the mimic joint, or remove its ``<mimic>`` element);
            - a joint axis that is not 3 finite numbers, or is ``0 0 0``;
            - on a link that moves with a joint: a mass that is not a
              finite number >= 0 (``mass="nan"``, ``"-1"``), or a
              rotational inertia that is not finite and positive
              semidefinite (``iyy="-5"``);
            - an inertia matrix ``M(q)`` singular at ``q = 0``: a joint
              that moves nothing with mass or inertia about its axis (for
              instance a last link without ``<inertial>``);
            - anything else :meth:`from_pinocchio` refuses.

        Examples
        --------
        With Pinocchio and example-robot-data installed:
        ``SerialArm.from_urdf(example_robot_data.load('ur5').urdf)``.
        """
        pin = _pinocchio()
        path, text = _read_urdf(source, lock)
        model = pin.buildModelFromXML(text) if path is None else \
            pin.buildModelFromUrdf(path)
        return cls.from_pinocchio(model, g=g, friction=friction,
                                  smoothing=smoothing, lock=lock)

    def pinocchio_model(self):
        """A new ``pinocchio.Model`` of the arm's link data (gravity and
        armature set; friction and limits copied where Pinocchio has a
        field for them).  Needs Pinocchio."""
        pin = _pinocchio()
        return pin.Model(self._model(pin))

    def _model(self, pin=None):
        model = self._pin
        if model is None:
            pin = pin or _pinocchio()
            model = _build_model(pin, self)
            object.__setattr__(self, '_pin', model)
        return model

    def _data(self):
        """Pinocchio data of this thread."""
        data = getattr(self._local, 'data', None)
        if data is None:
            data = self._model().createData()
            self._local.data = data
        return data

    # -- value semantics ------------------------------------------------------
    def _init_kwargs(self):
        kp = self._kp
        kw = {k: kp[k] for k in _LINK_DATA}
        kw.update(g=self.g, friction=self.friction_model,
                  joint_names=self.joint_names,
                  position_limits=self.position_limits,
                  velocity_limits=self.velocity_limits,
                  effort_limits=self.effort_limits, name=self.name)
        return kw

    def _key(self):
        kp = self._kp
        arrays = tuple(kp[k].tobytes() for k in KERNEL_PARAMS
                       if k != 'smoothing')
        return (self.n, self.name, self.joint_names) + arrays + (
            kp['smoothing'], self.position_limits.tobytes(),
            self.velocity_limits.tobytes(), self.effort_limits.tobytes())

    def __repr__(self):
        kinds = ''.join('R' if k == 'revolute' else 'P'
                        for k in self.joint_kinds)
        return (f"SerialArm({self.name!r}, n={self.n}, joints={kinds}, "
                f"g={self.g!r}, friction={self.friction_model!r})")

    def __reduce__(self):
        return (_rebuild_serial, (self._init_kwargs(),))

    def replace(self, **changes):
        """Return a copy with some constructor arguments changed (e.g.
        ``g`` or ``friction``; ``friction=None`` removes friction).

        Examples
        --------
        >>> import numpy as np
        >>> arm = SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
        ...                 rotations=[np.eye(3)], translations=[[0, 0, 0]],
        ...                 masses=[1.0], coms=[[1.0, 0, 0]],
        ...                 inertias=[np.zeros((3, 3))])
        >>> arm.replace(g=[0.0, -9.8, 0.0]).g
        (0.0, -9.8, 0.0)
        """
        kw = self._changed(changes)
        if 'g' in changes:
            kw['g'] = _gravity_vector(kw['g'], self.g)
        return type(self)(**kw)

    def kernel_params(self):
        """The numbers the kernels of :mod:`~nfblocks.models.serial_kernels`
        (and the plant block) read.

        Returns
        -------
        dict
            The link data ``parents`` and ``joint_types`` (int64, (n,)),
            ``axes`` (n, 3), ``rotations`` (n, 3, 3), ``translations``
            (n, 3), ``masses`` (n,), ``coms`` (n, 3), ``inertias``
            (n, 3, 3), ``armature`` (n,); gravity ``g`` (3,); friction
            ``viscous``, ``coulomb`` (n,) and ``smoothing`` (float); all
            arrays read-only, in the kernels' argument order
            (:data:`KERNEL_PARAMS`).
        """
        return dict(self._kp)

    # -- model terms ------------------------------------------------------------
    def inertia(self, q):
        """Joint-space inertia matrix ``M(q)``, (n, n) (CRBA)."""
        q = self._vec('q', q)
        M = np.empty((self.n, self.n))
        _sk.crba(q, *self._kargs, M)
        return M

    def coriolis(self, q, dq):
        """Coriolis/centripetal matrix ``Vm(q, dq)``, (n, n): Pinocchio's
        ``computeCoriolisMatrix`` (``Mdot - 2 Vm`` skew-symmetric).  Needs
        Pinocchio."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        pin = _pinocchio()
        return np.array(pin.computeCoriolisMatrix(self._model(pin),
                                                  self._data(), q, dq))

    def gravity(self, q):
        """Gravity torque ``G(q)``, (n,) (RNEA at rest)."""
        q = self._vec('q', q)
        G = np.empty(self.n)
        _sk.gravity(q, *self._kargs, self._kp['g'], G)
        return G

    def bias(self, q, dq):
        """Return ``Vm dq + G + F``, (n,) (RNEA with ``ddq = 0``)."""
        return self._bias(q, dq)

    def potential(self, q):
        """Potential energy (J) of the bodies in gravity."""
        q = self._vec('q', q)
        return float(_sk.potential(q, *self._kargs, self._kp['g']))

    def energy(self, q, dq):
        """Kinetic plus potential energy ``dq^T M dq / 2 + P`` (J)."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        return float(0.5 * dq @ self.inertia(q) @ dq + self.potential(q))

    def forward_dynamics(self, q, dq, tau, tau_d=None):
        """Joint accelerations ``M^-1 (tau - Vm dq - G - F - tau_d)``.

        Parameters
        ----------
        q, dq, tau : array_like, shape (n,)
            Joint positions, rates and applied efforts.
        tau_d : array_like, shape (n,), optional
            Disturbance effort, on the dynamics side (eq. 11).

        Returns
        -------
        ddq : ndarray, shape (n,)
        """
        return self._forward_dynamics(q, dq, tau, tau_d)

    def inverse_dynamics(self, q, dq, ddq):
        """Efforts ``M ddq + Vm dq + G + F`` that produce ``ddq`` (no
        tau_d)."""
        return self._inverse_dynamics(q, dq, ddq)

    def _rnea_derivatives(self, q, dq, ddq):
        """Pinocchio's ``computeRNEADerivatives`` at ``(q, dq, ddq)``:
        ``(d tau/dq, d tau/d dq)`` of the rigid-body inverse dynamics
        (gravity and armature included, friction not)."""
        pin = _pinocchio()
        model, data = self._model(pin), self._data()
        pin.computeRNEADerivatives(model, data, q, dq, ddq)
        return np.array(data.dtau_dq), np.array(data.dtau_dv)

    def inertia_derivative(self, q):
        """``dM/dq_k`` stacked as an (n, n, n) array (index k first), from
        Pinocchio's RNEA derivatives (needs Pinocchio).

        Column ``j`` of ``M`` is the inverse dynamics at ``dq = 0``,
        ``ddq = e_j`` less that at ``ddq = 0``, so ``dM[k, :, j]`` is the
        difference of their ``d tau/dq_k``.
        """
        q = self._vec('q', q)
        n = self.n
        zero = np.zeros(n)
        base = self._rnea_derivatives(q, zero, zero)[0]
        dM = np.empty((n, n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1.0
            dM[:, :, j] = (self._rnea_derivatives(q, zero, e)[0] - base).T
        return dM

    def bias_jacobians(self, q, dq):
        """Derivatives of ``N + F = Vm dq + G + F``: ``(dN/dq, dN/d dq)``,
        (n, n) each, from Pinocchio's RNEA derivatives at ``ddq = 0``
        (needs Pinocchio), friction included."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        dNdq, dNddq = self._rnea_derivatives(q, dq, np.zeros(self.n))
        f = self.friction_model
        if f is not None:
            dNddq = dNddq + f.derivative(dq)
        return dNdq, dNddq

    def jacobians(self, q, dq, tau, tau_d=None):
        """Analytic derivatives of :meth:`forward_dynamics` (Pinocchio's
        ``computeABADerivatives``, friction included).  Needs Pinocchio.

        With ``ddq = ABA(q, dq, tau - tau_d - F(dq))``::

            d ddq/dq   = dABA/dq
            d ddq/d dq = dABA/d dq - M^-1 dF/d dq
            d ddq/d tau = M^-1              (d ddq/d tau_d = -M^-1)

        Returns
        -------
        (d ddq/dq, d ddq/d dq, d ddq/d tau) : tuple of (n, n) arrays
        """
        q, dq, tau, td = self._forward_args(q, dq, tau, tau_d)
        pin = _pinocchio()
        model, data = self._model(pin), self._data()
        eff = tau - td - self.friction(dq)
        pin.computeABADerivatives(model, data, q, dq, eff)
        Minv = np.array(data.Minv)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        Jq = np.array(data.ddq_dq)
        Jdq = np.array(data.ddq_dv)
        f = self.friction_model
        if f is not None:
            Jdq = Jdq - Minv @ f.derivative(dq)
        return Jq, Jdq, Minv
