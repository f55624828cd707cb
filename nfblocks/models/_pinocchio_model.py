"""Pinocchio for :class:`~nfblocks.SerialArm`: importing it on demand, the
link data of a ``pinocchio.Model``, a ``pinocchio.Model`` of the link data,
and the checks of a model's bodies.

:func:`_pinocchio` imports Pinocchio when a function that needs it runs
(nfblocks imports without it); :func:`_reduced` locks joints of a model
(``lock=``), :func:`_link_rows` reads the link data of a model's joints
(:meth:`SerialArm.from_pinocchio <nfblocks.SerialArm.from_pinocchio>`) and
:func:`_build_model` makes the model that :meth:`SerialArm.coriolis
<nfblocks.SerialArm.coriolis>` and :meth:`SerialArm.jacobians
<nfblocks.SerialArm.jacobians>` use from an arm's link data.
:func:`_check_body` and :func:`_check_not_singular` refuse a body with bad
mass or inertia, and an arm whose inertia matrix is singular at ``q = 0``.
"""

from __future__ import annotations

import numpy as np

from .._checks import floats, real, vector
from ._urdf import _psd_tensor
from .arm import _MAX_INERTIA_COND

#: Pinocchio's joint models along a frame axis: short name -> (joint type,
#: axis index); and the unaligned ones: short name -> joint type.
_ALIGNED = {'JointModelRX': (0, 0), 'JointModelRY': (0, 1),
            'JointModelRZ': (0, 2), 'JointModelPX': (1, 0),
            'JointModelPY': (1, 1), 'JointModelPZ': (1, 2)}
_UNALIGNED = {'JointModelRevoluteUnaligned': 0,
              'JointModelPrismaticUnaligned': 1}


def _pinocchio():
    try:
        import pinocchio
    except ImportError:
        raise ImportError(
            "SerialArm needs Pinocchio for this (pip install pin, or the "
            "'robots' extra of nfblocks)") from None
    return pinocchio


def _first_attr(obj, names):
    for name in names:
        if hasattr(obj, name):
            return np.array(getattr(obj, name), dtype=float)
    return None


def _body_links(pin, model, jid):
    """Names of the links (body frames) that move with joint ``jid``."""
    names = []
    for frame in model.frames:
        parent = frame.parentJoint if hasattr(frame, 'parentJoint') else \
            frame.parent                 # Pinocchio < 3
        if parent == jid and frame.type == pin.FrameType.BODY:
            names.append(str(frame.name))
    return names


def _check_body(model, jid, jname):
    """Refuse the body of joint ``jid`` of a Pinocchio ``model`` if its
    mass is not a finite number >= 0 or its centre of mass and rotational
    inertia are not finite, the inertia positive semidefinite."""
    body = model.inertias[jid]
    what = f"joint {jname!r} of model {model.name!r}: body"
    real(f"{what} mass", float(body.mass), nonnegative=True)
    vector(f"{what} centre of mass", np.array(body.lever), 3)
    tensor = floats(f"{what} inertia", np.array(body.inertia), finite=True)
    _psd_tensor(f"{what} inertia", tensor, tensor.tolist())


def _check_not_singular(pin, model, arm):
    """Refuse an arm whose inertia matrix ``M(q)`` is singular at ``q = 0``
    (condition number not below ``PlanarArm``'s bound): a joint that moves
    nothing with mass or inertia about its axis.  The message names the
    joint (the largest entry of the null vector) and the links it moves."""
    M = arm.inertia(np.zeros(arm.n))
    cond = np.linalg.cond(M)
    if cond < _MAX_INERTIA_COND:
        return
    eig, vec = np.linalg.eigh(M)
    i = int(np.argmax(np.abs(vec[:, 0])))
    links = _body_links(pin, model, i + 1)
    mass = float(model.inertias[i + 1].mass)
    hint = ' (a URDF link without <inertial> has no mass)' if mass == 0 \
        else ''
    raise ValueError(
        f"joint {arm.joint_names[i]!r} of model {model.name!r} moves "
        f"nothing with inertia about its axis: the inertia matrix M(q) is "
        f"singular at q = 0 (smallest eigenvalue {eig[0]:.3g}, condition "
        f"number {cond:.3g}); its body, links {links}, has mass {mass:g} "
        f"kg{hint}; give the links it moves a mass > 0 and a rotational "
        f"inertia about its axis")


def _reduced(pin, model, lock):
    """``model`` with the joints of ``lock`` locked
    (``pinocchio.buildReducedModel``): ``lock`` as for
    :meth:`SerialArm.from_pinocchio` (a name, a sequence of names locked at
    the neutral configuration, or a ``{name: position}`` dict)."""
    if isinstance(lock, str):
        lock = [lock]
    q = pin.neutral(model)
    ids = []
    items = lock.items() if isinstance(lock, dict) else \
        ((name, None) for name in lock)
    for name, value in items:
        if not model.existJointName(name):
            raise ValueError(f"model {model.name!r} has no joint "
                             f"{name!r} to lock")
        jid = model.getJointId(name)
        ids.append(jid)
        if value is not None:
            jm = model.joints[jid]
            v = np.atleast_1d(np.asarray(value, dtype=float))
            if v.size != jm.nq:
                raise ValueError(f"lock position of joint {name!r} "
                                 f"must have {jm.nq} entries")
            q[jm.idx_q:jm.idx_q + jm.nq] = v
    return pin.buildReducedModel(model, sorted(ids), q)


def _link_rows(model, keys):
    """The link data of the joints of a Pinocchio ``model``: ``(rows,
    names)``, ``rows`` a dict of ``keys`` (the link-data keywords of
    :class:`SerialArm`) each with a list of one entry per joint (but
    ``'armature'``, left empty), ``names`` the joint names.

    Raises ValueError, naming the joint, for a joint that is not a 1-DoF
    revolute or prismatic joint, one whose configuration index is not its
    joint index, or a body that :func:`_check_body` refuses.
    """
    rows = {k: [] for k in keys}
    names = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        jname = model.names[j]
        short = jm.shortname()
        if short in _ALIGNED:
            kind, k = _ALIGNED[short]
            axis = np.zeros(3)
            axis[k] = 1.0
        elif short in _UNALIGNED:
            kind = _UNALIGNED[short]
            axis = np.array(jm.extract().axis, dtype=float)
            axis /= np.linalg.norm(axis)
        else:
            extra = ''
            if short.startswith('JointModelRUB') or \
                    short == 'JointModelRevoluteUnboundedUnaligned':
                extra = (' (a URDF "continuous" joint, nq = 2; give it '
                         'limits and type="revolute")')
            raise ValueError(
                f"joint {jname!r} of model {model.name!r} is a {short} "
                f"with nq = {jm.nq}, nv = {jm.nv}{extra}; SerialArm "
                f"only takes 1-DoF revolute or prismatic joints")
        if jm.idx_q != j - 1 or jm.idx_v != j - 1:
            raise ValueError(
                f"joint {jname!r} of model {model.name!r} does not "
                f"have the configuration index of its joint index")
        _check_body(model, j, jname)
        X = model.jointPlacements[j]
        inertia = model.inertias[j]
        rows['parents'].append(model.parents[j] - 1)
        rows['joint_types'].append(kind)
        rows['axes'].append(axis)
        rows['rotations'].append(np.array(X.rotation))
        rows['translations'].append(np.array(X.translation))
        rows['masses'].append(float(inertia.mass))
        rows['coms'].append(np.array(inertia.lever))
        rows['inertias'].append(np.array(inertia.inertia))
        names.append(jname)
    return rows, names


def _build_model(pin, arm):
    """A new ``pinocchio.Model`` of the link data of a :class:`SerialArm`
    ``arm`` (gravity and armature set; friction and limits copied where
    Pinocchio has a field for them)."""
    model = pin.Model()
    model.name = arm.name
    kp = arm._kp
    for i in range(arm.n):
        kind = int(kp['joint_types'][i])
        axis = kp['axes'][i]
        jm = None
        for short, (k, a) in _ALIGNED.items():
            if k == kind and axis[a] == 1.0 and \
                    np.count_nonzero(axis) == 1:
                jm = getattr(pin, short)()
        if jm is None:
            cls = (pin.JointModelRevoluteUnaligned if kind == 0 else
                   pin.JointModelPrismaticUnaligned)
            jm = cls(np.array(axis))
        X = pin.SE3(np.array(kp['rotations'][i]),
                    np.array(kp['translations'][i]))
        jid = model.addJoint(int(kp['parents'][i]) + 1, jm, X,
                             arm.joint_names[i])
        model.appendBodyToJoint(
            jid, pin.Inertia(float(kp['masses'][i]),
                             np.array(kp['coms'][i]),
                             np.array(kp['inertias'][i])),
            pin.SE3.Identity())
    model.gravity = pin.Motion(np.array(kp['g']), np.zeros(3))
    model.armature = np.array(kp['armature'])
    for names, value in (
            (('lowerPositionLimit',), arm.position_limits[:, 0]),
            (('upperPositionLimit',), arm.position_limits[:, 1]),
            (('upperVelocityLimit', 'velocityLimit'),
             arm.velocity_limits),
            (('upperEffortLimit', 'effortLimit'),
             arm.effort_limits),
            (('damping',), kp['viscous']),
            (('upperDryFrictionLimit', 'friction'), kp['coulomb'])):
        for attr in names:
            if hasattr(model, attr):
                try:
                    setattr(model, attr, np.array(value))
                except (TypeError, ValueError):  # pragma: no cover
                    pass
                break
    return model
