"""Kernels of a serial (tree-structured) rigid-body arm, written once for
every n.

The arm is described by the link data that Pinocchio parses from a URDF
(:meth:`nfblocks.SerialArm.kernel_params` hands them over), one row per
joint ``i = 0 .. n-1``, parents before children:

=================  =========  ==============================================
name               shape      meaning
=================  =========  ==============================================
``parents``        (n,) int   index of the parent joint, ``-1`` for the base
``joint_types``    (n,) int   ``0`` revolute, ``1`` prismatic
``axes``           (n, 3)     unit joint axis in the joint frame
``rotations``,     (n, 3, 3)  placement of the joint frame in its parent's
``translations``   (n, 3)     frame at ``q = 0`` (Pinocchio's
                              ``jointPlacements``): ``x_parent = R x + p``
``masses``         (n,)       mass of the body carried by the joint, kg
``coms``           (n, 3)     its centre of mass in the joint frame, m
``inertias``       (n, 3, 3)  its rotational inertia about the centre of
                              mass, joint-frame axes, kg m^2
``armature``       (n,)       rotor inertia added to ``M_ii``, kg m^2
``g``              (3,)       gravity acceleration in the base frame, m/s^2
``viscous``,       (n,)       friction ``F = viscous dq + coulomb
``coulomb``,                  tanh(dq / smoothing)``
``smoothing``      float
=================  =========  ==============================================

The joint ``i`` moves its frame by ``exp(S_i q_i)`` after the placement:
a rotation about ``axes[i]`` (Rodrigues' formula) or a translation along
it.  Spatial vectors are Pinocchio's, linear part first, each in its own
body frame.  The algorithms are Featherstone's:

* :func:`rnea`, the recursive Newton-Euler algorithm: a forward pass of
  body velocities and accelerations (the base accelerates by ``-g``, so
  gravity comes out as a force), the body forces ``f = I a + v x* I v``,
  and a backward pass ``tau_i = S_i . f_i`` while each force is carried to
  the parent;
* :func:`crba`, the composite-rigid-body algorithm: each body's
  composite inertia ``(m, h = m c, I_o)`` (the inertia about the joint
  origin) is moved to its parent, and ``M_ij = S_j . X^T (I^c_i S_i)``;
* :func:`forward_dynamics`: ``M ddq = tau - tau_d - (C dq + g) - F``
  solved with the Cholesky factor of ``M``
  (:func:`nfblocks.models.kernels.cholesky`).

Every function is a plain loop over float64 (and int64) arrays, outputs
written into arrays passed in, in the part of Python that numba compiles.
With numba installed the module-level names are numba dispatchers
(compiled on the first call, cached on disk), exactly as in
:mod:`nfblocks.models.kernels`; the Python function of each is its
``py_func``.

Examples
--------
A single revolute joint about ``z`` carrying 2 kg at 0.5 m along ``x``,
gravity along ``-y``: ``M = m l^2`` and ``G = m g l cos q``.

>>> import numpy as np

from ._jit import JITTED as _JITTED, jit as _jit
>>> from nfblocks.models import serial_kernels as sk
>>> data = dict(parents=np.array([-1]), joint_types=np.array([0]),
...             axes=np.array([[0.0, 0.0, 1.0]]),
...             rotations=np.eye(3).reshape(1, 3, 3),
...             translations=np.zeros((1, 3)), masses=np.array([2.0]),
...             coms=np.array([[0.5, 0.0, 0.0]]),
...             inertias=np.zeros((1, 3, 3)), armature=np.zeros(1))
>>> args = tuple(data.values())
>>> M = np.empty((1, 1))
>>> sk.crba(np.zeros(1), *args, M)
>>> M.tolist()
[[0.5]]
>>> tau = np.empty(1)
>>> sk.rnea(np.zeros(1), np.zeros(1), np.zeros(1), *args,
...         np.array([0.0, -9.8, 0.0]), tau)
>>> round(float(tau[0]), 12)
9.8
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import JITTED as _JITTED, jit as _jit
from .kernels import cholesky, cholesky_solve

__all__ = ['joint_transforms', 'rnea', 'crba', 'gravity', 'potential',
           'bias', 'friction', 'forward_dynamics', 'inverse_dynamics',
           'JITTED']

REVOLUTE = 0
PRISMATIC = 1


# ---------------------------------------------------------------------------
# 3-vectors and spatial vectors, inlined into the kernels
# ---------------------------------------------------------------------------
#
# A 3-vector is a tuple ``(x0, x1, x2)`` of floats; ``A[i, k:k + 3]`` is
# read with ``_load`` and written with ``_store``.  A spatial motion is a
# pair of 3-vectors ``(l, w)`` (linear, angular), a spatial force a pair
# ``(f, n)`` (force, moment).  Each formula is written once, here.

def _load(A, i, k):
    """The 3-vector ``A[i, k:k + 3]``."""
    return (A[i, k], A[i, k + 1], A[i, k + 2])


def _store(A, i, k, x):
    """Write the 3-vector ``x`` into ``A[i, k:k + 3]``."""
    A[i, k] = x[0]
    A[i, k + 1] = x[1]
    A[i, k + 2] = x[2]


def _add_to(A, i, k, x):
    """Add the 3-vector ``x`` to ``A[i, k:k + 3]``."""
    A[i, k] += x[0]
    A[i, k + 1] += x[1]
    A[i, k + 2] += x[2]


def _set_column(A, i, k, x):
    """Write the 3-vector ``x`` into the column ``A[i, :, k]``."""
    A[i, 0, k] = x[0]
    A[i, 1, k] = x[1]
    A[i, 2, k] = x[2]


def _add(a, b):
    """``a + b``."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(s, x):
    """``s x`` for a scalar ``s``."""
    return (s * x[0], s * x[1], s * x[2])


def _dot(a, b):
    """``a . b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    """``a x b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def _add_cross(c, a, b):
    """``c + a x b``."""
    return (c[0] + a[1] * b[2] - a[2] * b[1],
            c[1] + a[2] * b[0] - a[0] * b[2],
            c[2] + a[0] * b[1] - a[1] * b[0])


def _rot(R, i, x):
    """``R[i] x``."""
    return (R[i, 0, 0] * x[0] + R[i, 0, 1] * x[1] + R[i, 0, 2] * x[2],
            R[i, 1, 0] * x[0] + R[i, 1, 1] * x[1] + R[i, 1, 2] * x[2],
            R[i, 2, 0] * x[0] + R[i, 2, 1] * x[1] + R[i, 2, 2] * x[2])


def _rot_t(R, i, x):
    """``R[i]^T x``."""
    return (R[i, 0, 0] * x[0] + R[i, 1, 0] * x[1] + R[i, 2, 0] * x[2],
            R[i, 0, 1] * x[0] + R[i, 1, 1] * x[1] + R[i, 2, 1] * x[2],
            R[i, 0, 2] * x[0] + R[i, 1, 2] * x[1] + R[i, 2, 2] * x[2])


def _place(R, P, i, x):
    """The point ``P[i] + R[i] x`` (``x`` in the frame placed by ``i``)."""
    return (P[i, 0] + R[i, 0, 0] * x[0] + R[i, 0, 1] * x[1]
            + R[i, 0, 2] * x[2],
            P[i, 1] + R[i, 1, 0] * x[0] + R[i, 1, 1] * x[1]
            + R[i, 1, 2] * x[2],
            P[i, 2] + R[i, 2, 0] * x[0] + R[i, 2, 1] * x[1]
            + R[i, 2, 2] * x[2])


def _motion_to_child(R, P, i, l, w):
    """A parent's motion ``(l, w)`` in frame ``i``: R^T (l + w x p), R^T w."""
    return _rot_t(R, i, _add_cross(l, w, _load(P, i, 0))), _rot_t(R, i, w)


def _force_to_parent(R, P, i, f, n):
    """A force ``(f, n)`` of frame ``i`` in its parent's: Rf, Rn + p x Rf."""
    u = _rot(R, i, f)
    return u, _add_cross(_rot(R, i, n), _load(P, i, 0), u)


def _motion_cross(l, w, ml, mw):
    """Motion cross product ``(l, w) x (ml, mw)``: w x ml + l x mw, w x mw."""
    return _add_cross(_cross(w, ml), l, mw), _cross(w, mw)


def _force_cross(l, w, f, n):
    """Force cross product ``(l, w) x* (f, n)``: w x f, w x n + l x f."""
    return _cross(w, f), _add_cross(_cross(w, n), l, f)


def _inertia_times(m, h, I, l, w):
    """A body inertia times a motion: ``(m l + w x h, I_o w + h x l)``."""
    # h = m c; I is the symmetric I_o as (I00, I01, I02, I11, I12, I22)
    Iw = (I[0] * w[0] + I[1] * w[1] + I[2] * w[2],
          I[1] * w[0] + I[3] * w[1] + I[4] * w[2],
          I[2] * w[0] + I[4] * w[1] + I[5] * w[2])
    return _add_cross(_scale(m, l), w, h), _add_cross(Iw, h, l)


def _joint_motion(joint_types, axes, i, s):
    """The motion ``S_i s`` of joint ``i`` moving at ``s``, ``(l, w)``."""
    z = (0.0, 0.0, 0.0)
    if joint_types[i] == REVOLUTE:
        return z, _scale(s, _load(axes, i, 0))
    return _scale(s, _load(axes, i, 0)), z


def _joint_force(joint_types, axes, i, f, n):
    """The component ``S_i . (f, n)`` of a force along joint ``i``."""
    if joint_types[i] == REVOLUTE:
        return _dot(_load(axes, i, 0), n)
    return _dot(_load(axes, i, 0), f)


# ---------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------

def joint_transforms(q, joint_types, axes, rotations, translations, R, P):
    """Write the placement of each joint frame in its parent's at ``q``.

    ``R[i]`` (3, 3) and ``P[i]`` (3,) with ``x_parent = R[i] x + P[i]``:
    the fixed placement followed by the joint's motion (a rotation by
    ``q[i]`` about ``axes[i]``, or a translation by ``q[i] axes[i]``).
    """
    n = q.size
    for i in range(n):
        e = _load(axes, i, 0)
        if joint_types[i] == REVOLUTE:
            ax, ay, az = e
            c = math.cos(q[i])
            s = math.sin(q[i])
            t = 1.0 - c
            j00 = t * ax * ax + c
            j01 = t * ax * ay - s * az
            j02 = t * ax * az + s * ay
            j10 = t * ax * ay + s * az
            j11 = t * ay * ay + c
            j12 = t * ay * az - s * ax
            j20 = t * ax * az - s * ay
            j21 = t * ay * az + s * ax
            j22 = t * az * az + c
            # column k of R[i]: rotations[i] times column k of exp(S q)
            _set_column(R, i, 0, _rot(rotations, i, (j00, j10, j20)))
            _set_column(R, i, 1, _rot(rotations, i, (j01, j11, j21)))
            _set_column(R, i, 2, _rot(rotations, i, (j02, j12, j22)))
            _store(P, i, 0, _load(translations, i, 0))
        else:
            for r in range(3):
                for k in range(3):
                    R[i, r, k] = rotations[i, r, k]
            _store(P, i, 0, _add(_load(translations, i, 0),
                                 _scale(q[i], _rot(rotations, i, e))))


def _placements(q, joint_types, axes, rotations, translations):
    """New arrays ``(R, P)`` of the joint placements at ``q``."""
    n = q.size
    R = np.empty((n, 3, 3))
    P = np.empty((n, 3))
    joint_transforms(q, joint_types, axes, rotations, translations, R, P)
    return R, P


# ---------------------------------------------------------------------------
# recursive Newton-Euler
# ---------------------------------------------------------------------------

def _rnea_core(R, P, dq, ddq, parents, joint_types, axes, masses, coms,
               inertias, armature, g, tau, W):
    """RNEA with the joint transforms given; ``W`` (n, 18) is scratch."""
    n = dq.size
    z = (0.0, 0.0, 0.0)
    # W[i, 0:6] velocity, W[i, 6:12] acceleration, W[i, 12:18] force
    for i in range(n):
        par = parents[i]
        if par < 0:
            vl, vw = z, z
            al, aw = (-g[0], -g[1], -g[2]), z
        else:
            vl, vw = _load(W, par, 0), _load(W, par, 3)
            al, aw = _load(W, par, 6), _load(W, par, 9)
        v, w = _motion_to_child(R, P, i, vl, vw)
        a, b = _motion_to_child(R, P, i, al, aw)
        # the joint: v += S dq, a += S ddq + v x (S dq)  (S dq x S dq = 0)
        sl, sw = _joint_motion(joint_types, axes, i, dq[i])
        dl, dw = _joint_motion(joint_types, axes, i, ddq[i])
        v, w = _add(v, sl), _add(w, sw)
        cl, cw = _motion_cross(v, w, sl, sw)
        a, b = _add(_add(a, dl), cl), _add(_add(b, dw), cw)
        _store(W, i, 0, v)
        _store(W, i, 3, w)
        _store(W, i, 6, a)
        _store(W, i, 9, b)
        # body inertia about the joint origin: m, h = m c, I_o = I_c +
        # m (|c|^2 1 - c c^T)
        m = masses[i]
        c = _load(coms, i, 0)
        h = _scale(m, c)
        cc = _dot(c, c)
        I = (inertias[i, 0, 0] + m * (cc - c[0] * c[0]),
             inertias[i, 0, 1] - m * c[0] * c[1],
             inertias[i, 0, 2] - m * c[0] * c[2],
             inertias[i, 1, 1] + m * (cc - c[1] * c[1]),
             inertias[i, 1, 2] - m * c[1] * c[2],
             inertias[i, 2, 2] + m * (cc - c[2] * c[2]))
        # f = I a + v x* (I v)
        fl, fa = _inertia_times(m, h, I, a, b)
        kl, ka = _inertia_times(m, h, I, v, w)
        xl, xa = _force_cross(v, w, kl, ka)
        _store(W, i, 12, _add(fl, xl))
        _store(W, i, 15, _add(fa, xa))
    for i in range(n - 1, -1, -1):
        f, fn = _load(W, i, 12), _load(W, i, 15)
        tau[i] = _joint_force(joint_types, axes, i, f, fn) \
            + armature[i] * ddq[i]
        par = parents[i]
        if par >= 0:
            f, fn = _force_to_parent(R, P, i, f, fn)
            _add_to(W, par, 12, f)
            _add_to(W, par, 15, fn)


def rnea(q, dq, ddq, parents, joint_types, axes, rotations, translations,
         masses, coms, inertias, armature, g, tau):
    """Write the rigid-body torques ``tau = M ddq + C dq + G`` (no
    friction) into ``tau``; ``g`` is the gravity vector (zeros for none).
    """
    R, P = _placements(q, joint_types, axes, rotations, translations)
    W = np.empty((q.size, 18))
    _rnea_core(R, P, dq, ddq, parents, joint_types, axes, masses, coms,
               inertias, armature, g, tau, W)


# ---------------------------------------------------------------------------
# composite rigid body
# ---------------------------------------------------------------------------

def _crba_core(R, P, parents, joint_types, axes, masses, coms, inertias,
               armature, M, C):
    """CRBA with the joint transforms given; ``C`` (n, 13) is scratch:
    each row the composite inertia ``(m, h(3), I_o(9))``.  ``M`` is
    zeroed first: in a tree, joints on different branches are not
    coupled and the walk up the tree never writes their entries."""
    n = masses.size
    for i in range(n):
        for j in range(n):
            M[i, j] = 0.0
    for i in range(n):
        m = masses[i]
        c = _load(coms, i, 0)
        cc = _dot(c, c)
        C[i, 0] = m
        _store(C, i, 1, _scale(m, c))
        for r in range(3):
            for k in range(3):
                v = inertias[i, r, k] - m * coms[i, r] * coms[i, k]
                if r == k:
                    v += m * cc
                C[i, 4 + 3 * r + k] = v
    for i in range(n - 1, -1, -1):
        e = _load(axes, i, 0)
        m = C[i, 0]
        h = _load(C, i, 1)
        # F = I^c S
        if joint_types[i] == REVOLUTE:
            fl = _cross(e, h)
            fa = (_dot(_load(C, i, 4), e), _dot(_load(C, i, 7), e),
                  _dot(_load(C, i, 10), e))
        else:
            fl = _scale(m, e)
            fa = _cross(h, e)
        M[i, i] = _joint_force(joint_types, axes, i, fl, fa) + armature[i]
        j = i
        while parents[j] >= 0:
            fl, fa = _force_to_parent(R, P, j, fl, fa)
            j = parents[j]
            v = _joint_force(joint_types, axes, j, fl, fa)
            M[i, j] = v
            M[j, i] = v
        par = parents[i]
        if par >= 0:
            # move the composite inertia into the parent's frame and add it
            p = _load(P, i, 0)
            r = _rot(R, i, h)
            C[par, 0] += m
            _add_to(C, par, 1, _add(r, _scale(m, p)))
            hp = 2.0 * _dot(r, p) + m * _dot(p, p)
            # R I_o R^T: C[i, 4:13] becomes R I_o (column k is R times
            # column k of I_o), and row a of R I_o R^T is R times its row a
            for k in range(3):
                t = _rot(R, i, (C[i, 4 + k], C[i, 7 + k], C[i, 10 + k]))
                C[i, 4 + k] = t[0]
                C[i, 7 + k] = t[1]
                C[i, 10 + k] = t[2]
            for a in range(3):
                row = _rot(R, i, _load(C, i, 4 + 3 * a))
                for b in range(3):
                    acc = row[b] - (m * p[a] * p[b] + r[a] * p[b]
                                    + p[a] * r[b])
                    if a == b:
                        acc += hp
                    C[par, 4 + 3 * a + b] += acc


def crba(q, parents, joint_types, axes, rotations, translations, masses,
         coms, inertias, armature, M):
    """Write the joint-space inertia matrix ``M(q)`` (n, n, armature on
    the diagonal) into ``M``."""
    R, P = _placements(q, joint_types, axes, rotations, translations)
    C = np.empty((q.size, 13))
    _crba_core(R, P, parents, joint_types, axes, masses, coms, inertias,
               armature, M, C)


# ---------------------------------------------------------------------------
# model terms and dynamics
# ---------------------------------------------------------------------------

def gravity(q, parents, joint_types, axes, rotations, translations, masses,
            coms, inertias, armature, g, G):
    """Write the gravity torque ``G(q)`` (n,) into ``G``."""
    z = np.zeros(q.size)
    rnea(q, z, z, parents, joint_types, axes, rotations, translations,
         masses, coms, inertias, armature, g, G)


def potential(q, parents, joint_types, axes, rotations, translations,
              masses, coms, inertias, armature, g):
    """Potential energy ``-sum_k m_k g . c_k`` (J) of the bodies, with
    ``c_k`` the centres of mass in the base frame."""
    n = q.size
    R, P = _placements(q, joint_types, axes, rotations, translations)
    oR = np.empty((n, 3, 3))
    oP = np.empty((n, 3))
    acc = 0.0
    for i in range(n):
        par = parents[i]
        # (oR[i], oP[i]): the placement of joint i's frame in the base's
        if par < 0:
            for a in range(3):
                for b in range(3):
                    oR[i, a, b] = R[i, a, b]
            _store(oP, i, 0, _load(P, i, 0))
        else:
            for b in range(3):
                _set_column(oR, i, b, _rot(oR, par, (R[i, 0, b], R[i, 1, b],
                                                     R[i, 2, b])))
            _store(oP, i, 0, _place(oR, oP, par, _load(P, i, 0)))
        c = _place(oR, oP, i, _load(coms, i, 0))
        for a in range(3):
            acc -= masses[i] * g[a] * c[a]
    return acc


def friction(dq, viscous, coulomb, smoothing, F):
    """Write ``viscous dq + coulomb tanh(dq / smoothing)`` into ``F``."""
    for i in range(dq.size):
        F[i] = viscous[i] * dq[i] + coulomb[i] * math.tanh(dq[i] / smoothing)


def _add_friction(dq, viscous, coulomb, smoothing, out):
    """Add the friction ``F(dq)`` to ``out``."""
    for i in range(dq.size):
        out[i] += viscous[i] * dq[i]
        if coulomb[i] != 0.0:
            out[i] += coulomb[i] * math.tanh(dq[i] / smoothing)


def bias(q, dq, parents, joint_types, axes, rotations, translations, masses,
         coms, inertias, armature, g, viscous, coulomb, smoothing, N):
    """Write ``C dq + G + F`` (n,) into ``N``."""
    z = np.zeros(q.size)
    rnea(q, dq, z, parents, joint_types, axes, rotations, translations,
         masses, coms, inertias, armature, g, N)
    _add_friction(dq, viscous, coulomb, smoothing, N)


def inverse_dynamics(q, dq, ddq, parents, joint_types, axes, rotations,
                     translations, masses, coms, inertias, armature, g,
                     viscous, coulomb, smoothing, tau):
    """Write ``tau = M ddq + C dq + G + F`` into ``tau``."""
    rnea(q, dq, ddq, parents, joint_types, axes, rotations, translations,
         masses, coms, inertias, armature, g, tau)
    _add_friction(dq, viscous, coulomb, smoothing, tau)


def forward_dynamics(q, dq, tau, tau_d, parents, joint_types, axes,
                     rotations, translations, masses, coms, inertias,
                     armature, g, viscous, coulomb, smoothing, ddq):
    """Write ``ddq = M^-1 (tau - C dq - G - F - tau_d)`` into ``ddq``
    (RNEA for the bias, CRBA for ``M``, a Cholesky solve)."""
    n = q.size
    R, P = _placements(q, joint_types, axes, rotations, translations)
    W = np.empty((n, 18))
    M = np.empty((n, n))
    _crba_core(R, P, parents, joint_types, axes, masses, coms, inertias,
               armature, M, W)
    z = np.zeros(n)
    _rnea_core(R, P, dq, z, parents, joint_types, axes, masses, coms,
               inertias, armature, g, ddq, W)
    _add_friction(dq, viscous, coulomb, smoothing, ddq)
    for i in range(n):
        ddq[i] = tau[i] - tau_d[i] - ddq[i]
    cholesky(M)
    cholesky_solve(M, ddq, ddq)


# ---------------------------------------------------------------------------
# numba: every name above becomes a dispatcher (compiled lazily, once)
# ---------------------------------------------------------------------------

#: Whether the module-level kernels are numba dispatchers.
JITTED = _JITTED

if JITTED:
    # the kernels' building blocks are inlined into their callers at
    # numba's IR level, so no array reference counting happens per call
    joint_transforms = _jit(joint_transforms, 'always')
    _placements = _jit(_placements, 'always')
    _rnea_core = _jit(_rnea_core, 'always')
    _crba_core = _jit(_crba_core, 'always')
    _add_friction = _jit(_add_friction, 'always')
    # the vector helpers are left to LLVM, which inlines them: as fast,
    # and inlining them all at the IR level doubles the compile time
    _load = _jit(_load)
    _store = _jit(_store)
    _add_to = _jit(_add_to)
    _set_column = _jit(_set_column)
    _add = _jit(_add)
    _scale = _jit(_scale)
    _dot = _jit(_dot)
    _cross = _jit(_cross)
    _add_cross = _jit(_add_cross)
    _rot = _jit(_rot)
    _rot_t = _jit(_rot_t)
    _place = _jit(_place)
    _motion_to_child = _jit(_motion_to_child)
    _force_to_parent = _jit(_force_to_parent)
    _motion_cross = _jit(_motion_cross)
    _force_cross = _jit(_force_cross)
    _inertia_times = _jit(_inertia_times)
    _joint_motion = _jit(_joint_motion)
    _joint_force = _jit(_joint_force)
    rnea = _jit(rnea)
    crba = _jit(crba)
    gravity = _jit(gravity)
    potential = _jit(potential)
    friction = _jit(friction)
    bias = _jit(bias)
    inverse_dynamics = _jit(inverse_dynamics)
    forward_dynamics = _jit(forward_dynamics)
