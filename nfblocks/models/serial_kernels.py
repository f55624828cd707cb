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

from .kernels import cholesky, cholesky_solve

__all__ = ['joint_transforms', 'rnea', 'crba', 'gravity', 'potential',
           'bias', 'friction', 'forward_dynamics', 'inverse_dynamics',
           'JITTED']

REVOLUTE = 0
PRISMATIC = 1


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
        ax = axes[i, 0]
        ay = axes[i, 1]
        az = axes[i, 2]
        if joint_types[i] == REVOLUTE:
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
            for r in range(3):
                r0 = rotations[i, r, 0]
                r1 = rotations[i, r, 1]
                r2 = rotations[i, r, 2]
                R[i, r, 0] = r0 * j00 + r1 * j10 + r2 * j20
                R[i, r, 1] = r0 * j01 + r1 * j11 + r2 * j21
                R[i, r, 2] = r0 * j02 + r1 * j12 + r2 * j22
                P[i, r] = translations[i, r]
        else:
            d = q[i]
            for r in range(3):
                for k in range(3):
                    R[i, r, k] = rotations[i, r, k]
                P[i, r] = translations[i, r] + d * (
                    rotations[i, r, 0] * ax + rotations[i, r, 1] * ay
                    + rotations[i, r, 2] * az)


# ---------------------------------------------------------------------------
# recursive Newton-Euler
# ---------------------------------------------------------------------------

def _rnea_core(R, P, dq, ddq, parents, joint_types, axes, masses, coms,
               inertias, armature, g, tau, W):
    """RNEA with the joint transforms given; ``W`` (n, 18) is scratch."""
    n = dq.size
    # W[i, 0:6] velocity, W[i, 6:12] acceleration, W[i, 12:18] force
    for i in range(n):
        par = parents[i]
        if par < 0:
            vl0 = 0.0
            vl1 = 0.0
            vl2 = 0.0
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
            al0 = -g[0]
            al1 = -g[1]
            al2 = -g[2]
            aw0 = 0.0
            aw1 = 0.0
            aw2 = 0.0
        else:
            vl0 = W[par, 0]
            vl1 = W[par, 1]
            vl2 = W[par, 2]
            w0 = W[par, 3]
            w1 = W[par, 4]
            w2 = W[par, 5]
            al0 = W[par, 6]
            al1 = W[par, 7]
            al2 = W[par, 8]
            aw0 = W[par, 9]
            aw1 = W[par, 10]
            aw2 = W[par, 11]
        p0 = P[i, 0]
        p1 = P[i, 1]
        p2 = P[i, 2]
        # parent motion at the child's origin: (l + w x p, w), then R^T
        l0 = vl0 + w1 * p2 - w2 * p1
        l1 = vl1 + w2 * p0 - w0 * p2
        l2 = vl2 + w0 * p1 - w1 * p0
        m0 = al0 + aw1 * p2 - aw2 * p1
        m1 = al1 + aw2 * p0 - aw0 * p2
        m2 = al2 + aw0 * p1 - aw1 * p0
        v0 = R[i, 0, 0] * l0 + R[i, 1, 0] * l1 + R[i, 2, 0] * l2
        v1 = R[i, 0, 1] * l0 + R[i, 1, 1] * l1 + R[i, 2, 1] * l2
        v2 = R[i, 0, 2] * l0 + R[i, 1, 2] * l1 + R[i, 2, 2] * l2
        o0 = R[i, 0, 0] * w0 + R[i, 1, 0] * w1 + R[i, 2, 0] * w2
        o1 = R[i, 0, 1] * w0 + R[i, 1, 1] * w1 + R[i, 2, 1] * w2
        o2 = R[i, 0, 2] * w0 + R[i, 1, 2] * w1 + R[i, 2, 2] * w2
        a0 = R[i, 0, 0] * m0 + R[i, 1, 0] * m1 + R[i, 2, 0] * m2
        a1 = R[i, 0, 1] * m0 + R[i, 1, 1] * m1 + R[i, 2, 1] * m2
        a2 = R[i, 0, 2] * m0 + R[i, 1, 2] * m1 + R[i, 2, 2] * m2
        b0 = R[i, 0, 0] * aw0 + R[i, 1, 0] * aw1 + R[i, 2, 0] * aw2
        b1 = R[i, 0, 1] * aw0 + R[i, 1, 1] * aw1 + R[i, 2, 1] * aw2
        b2 = R[i, 0, 2] * aw0 + R[i, 1, 2] * aw1 + R[i, 2, 2] * aw2
        # the joint: S dq (sl, sw) and S ddq
        ex = axes[i, 0]
        ey = axes[i, 1]
        ez = axes[i, 2]
        if joint_types[i] == REVOLUTE:
            sl0 = 0.0
            sl1 = 0.0
            sl2 = 0.0
            sw0 = ex * dq[i]
            sw1 = ey * dq[i]
            sw2 = ez * dq[i]
            b0 += ex * ddq[i]
            b1 += ey * ddq[i]
            b2 += ez * ddq[i]
        else:
            sl0 = ex * dq[i]
            sl1 = ey * dq[i]
            sl2 = ez * dq[i]
            sw0 = 0.0
            sw1 = 0.0
            sw2 = 0.0
            a0 += ex * ddq[i]
            a1 += ey * ddq[i]
            a2 += ez * ddq[i]
        v0 += sl0
        v1 += sl1
        v2 += sl2
        o0 += sw0
        o1 += sw1
        o2 += sw2
        # a += v x (S dq)  (motion cross product; S dq x S dq = 0)
        a0 += o1 * sl2 - o2 * sl1 + v1 * sw2 - v2 * sw1
        a1 += o2 * sl0 - o0 * sl2 + v2 * sw0 - v0 * sw2
        a2 += o0 * sl1 - o1 * sl0 + v0 * sw1 - v1 * sw0
        b0 += o1 * sw2 - o2 * sw1
        b1 += o2 * sw0 - o0 * sw2
        b2 += o0 * sw1 - o1 * sw0
        W[i, 0] = v0
        W[i, 1] = v1
        W[i, 2] = v2
        W[i, 3] = o0
        W[i, 4] = o1
        W[i, 5] = o2
        W[i, 6] = a0
        W[i, 7] = a1
        W[i, 8] = a2
        W[i, 9] = b0
        W[i, 10] = b1
        W[i, 11] = b2
        # body inertia about the joint origin: m, h = m c, I_o = I_c +
        # m (|c|^2 1 - c c^T)
        m = masses[i]
        c0 = coms[i, 0]
        c1 = coms[i, 1]
        c2 = coms[i, 2]
        h0 = m * c0
        h1 = m * c1
        h2 = m * c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        i00 = inertias[i, 0, 0] + m * (cc - c0 * c0)
        i11 = inertias[i, 1, 1] + m * (cc - c1 * c1)
        i22 = inertias[i, 2, 2] + m * (cc - c2 * c2)
        i01 = inertias[i, 0, 1] - m * c0 * c1
        i02 = inertias[i, 0, 2] - m * c0 * c2
        i12 = inertias[i, 1, 2] - m * c1 * c2
        # I a: (m a + b x h, I_o b + h x a)
        fl0 = m * a0 + b1 * h2 - b2 * h1
        fl1 = m * a1 + b2 * h0 - b0 * h2
        fl2 = m * a2 + b0 * h1 - b1 * h0
        fa0 = i00 * b0 + i01 * b1 + i02 * b2 + h1 * a2 - h2 * a1
        fa1 = i01 * b0 + i11 * b1 + i12 * b2 + h2 * a0 - h0 * a2
        fa2 = i02 * b0 + i12 * b1 + i22 * b2 + h0 * a1 - h1 * a0
        # I v (momentum)
        kl0 = m * v0 + o1 * h2 - o2 * h1
        kl1 = m * v1 + o2 * h0 - o0 * h2
        kl2 = m * v2 + o0 * h1 - o1 * h0
        ka0 = i00 * o0 + i01 * o1 + i02 * o2 + h1 * v2 - h2 * v1
        ka1 = i01 * o0 + i11 * o1 + i12 * o2 + h2 * v0 - h0 * v2
        ka2 = i02 * o0 + i12 * o1 + i22 * o2 + h0 * v1 - h1 * v0
        # + v x* (I v) = (w x kl, w x ka + v x kl)
        fl0 += o1 * kl2 - o2 * kl1
        fl1 += o2 * kl0 - o0 * kl2
        fl2 += o0 * kl1 - o1 * kl0
        fa0 += o1 * ka2 - o2 * ka1 + v1 * kl2 - v2 * kl1
        fa1 += o2 * ka0 - o0 * ka2 + v2 * kl0 - v0 * kl2
        fa2 += o0 * ka1 - o1 * ka0 + v0 * kl1 - v1 * kl0
        W[i, 12] = fl0
        W[i, 13] = fl1
        W[i, 14] = fl2
        W[i, 15] = fa0
        W[i, 16] = fa1
        W[i, 17] = fa2
    for i in range(n - 1, -1, -1):
        ex = axes[i, 0]
        ey = axes[i, 1]
        ez = axes[i, 2]
        if joint_types[i] == REVOLUTE:
            tau[i] = ex * W[i, 15] + ey * W[i, 16] + ez * W[i, 17]
        else:
            tau[i] = ex * W[i, 12] + ey * W[i, 13] + ez * W[i, 14]
        tau[i] += armature[i] * ddq[i]
        par = parents[i]
        if par >= 0:
            # to the parent: (R fl, R fa + p x R fl)
            p0 = P[i, 0]
            p1 = P[i, 1]
            p2 = P[i, 2]
            fl0 = R[i, 0, 0] * W[i, 12] + R[i, 0, 1] * W[i, 13] \
                + R[i, 0, 2] * W[i, 14]
            fl1 = R[i, 1, 0] * W[i, 12] + R[i, 1, 1] * W[i, 13] \
                + R[i, 1, 2] * W[i, 14]
            fl2 = R[i, 2, 0] * W[i, 12] + R[i, 2, 1] * W[i, 13] \
                + R[i, 2, 2] * W[i, 14]
            fa0 = R[i, 0, 0] * W[i, 15] + R[i, 0, 1] * W[i, 16] \
                + R[i, 0, 2] * W[i, 17]
            fa1 = R[i, 1, 0] * W[i, 15] + R[i, 1, 1] * W[i, 16] \
                + R[i, 1, 2] * W[i, 17]
            fa2 = R[i, 2, 0] * W[i, 15] + R[i, 2, 1] * W[i, 16] \
                + R[i, 2, 2] * W[i, 17]
            W[par, 12] += fl0
            W[par, 13] += fl1
            W[par, 14] += fl2
            W[par, 15] += fa0 + p1 * fl2 - p2 * fl1
            W[par, 16] += fa1 + p2 * fl0 - p0 * fl2
            W[par, 17] += fa2 + p0 * fl1 - p1 * fl0


def rnea(q, dq, ddq, parents, joint_types, axes, rotations, translations,
         masses, coms, inertias, armature, g, tau):
    """Write the rigid-body torques ``tau = M ddq + C dq + G`` (no
    friction) into ``tau``; ``g`` is the gravity vector (zeros for none).
    """
    n = q.size
    R = np.empty((n, 3, 3))
    P = np.empty((n, 3))
    W = np.empty((n, 18))
    joint_transforms(q, joint_types, axes, rotations, translations, R, P)
    _rnea_core(R, P, dq, ddq, parents, joint_types, axes, masses, coms,
               inertias, armature, g, tau, W)


# ---------------------------------------------------------------------------
# composite rigid body
# ---------------------------------------------------------------------------

def _crba_core(R, P, parents, joint_types, axes, masses, coms, inertias,
               armature, M, C):
    """CRBA with the joint transforms given; ``C`` (n, 13) is scratch:
    each row the composite inertia ``(m, h(3), I_o(9))``."""
    n = masses.size
    for i in range(n):
        m = masses[i]
        c0 = coms[i, 0]
        c1 = coms[i, 1]
        c2 = coms[i, 2]
        cc = c0 * c0 + c1 * c1 + c2 * c2
        C[i, 0] = m
        C[i, 1] = m * c0
        C[i, 2] = m * c1
        C[i, 3] = m * c2
        for r in range(3):
            for k in range(3):
                v = inertias[i, r, k] - m * coms[i, r] * coms[i, k]
                if r == k:
                    v += m * cc
                C[i, 4 + 3 * r + k] = v
    for i in range(n - 1, -1, -1):
        ex = axes[i, 0]
        ey = axes[i, 1]
        ez = axes[i, 2]
        m = C[i, 0]
        h0 = C[i, 1]
        h1 = C[i, 2]
        h2 = C[i, 3]
        # F = I^c S
        if joint_types[i] == REVOLUTE:
            fl0 = ey * h2 - ez * h1
            fl1 = ez * h0 - ex * h2
            fl2 = ex * h1 - ey * h0
            fa0 = C[i, 4] * ex + C[i, 5] * ey + C[i, 6] * ez
            fa1 = C[i, 7] * ex + C[i, 8] * ey + C[i, 9] * ez
            fa2 = C[i, 10] * ex + C[i, 11] * ey + C[i, 12] * ez
            M[i, i] = ex * fa0 + ey * fa1 + ez * fa2 + armature[i]
        else:
            fl0 = m * ex
            fl1 = m * ey
            fl2 = m * ez
            fa0 = h1 * ez - h2 * ey
            fa1 = h2 * ex - h0 * ez
            fa2 = h0 * ey - h1 * ex
            M[i, i] = ex * fl0 + ey * fl1 + ez * fl2 + armature[i]
        j = i
        while parents[j] >= 0:
            u0 = R[j, 0, 0] * fl0 + R[j, 0, 1] * fl1 + R[j, 0, 2] * fl2
            u1 = R[j, 1, 0] * fl0 + R[j, 1, 1] * fl1 + R[j, 1, 2] * fl2
            u2 = R[j, 2, 0] * fl0 + R[j, 2, 1] * fl1 + R[j, 2, 2] * fl2
            n0 = R[j, 0, 0] * fa0 + R[j, 0, 1] * fa1 + R[j, 0, 2] * fa2
            n1 = R[j, 1, 0] * fa0 + R[j, 1, 1] * fa1 + R[j, 1, 2] * fa2
            n2 = R[j, 2, 0] * fa0 + R[j, 2, 1] * fa1 + R[j, 2, 2] * fa2
            p0 = P[j, 0]
            p1 = P[j, 1]
            p2 = P[j, 2]
            fl0 = u0
            fl1 = u1
            fl2 = u2
            fa0 = n0 + p1 * u2 - p2 * u1
            fa1 = n1 + p2 * u0 - p0 * u2
            fa2 = n2 + p0 * u1 - p1 * u0
            j = parents[j]
            if joint_types[j] == REVOLUTE:
                v = axes[j, 0] * fa0 + axes[j, 1] * fa1 + axes[j, 2] * fa2
            else:
                v = axes[j, 0] * fl0 + axes[j, 1] * fl1 + axes[j, 2] * fl2
            M[i, j] = v
            M[j, i] = v
        par = parents[i]
        if par >= 0:
            # move the composite inertia into the parent's frame and add it
            p0 = P[i, 0]
            p1 = P[i, 1]
            p2 = P[i, 2]
            r0 = R[i, 0, 0] * h0 + R[i, 0, 1] * h1 + R[i, 0, 2] * h2
            r1 = R[i, 1, 0] * h0 + R[i, 1, 1] * h1 + R[i, 1, 2] * h2
            r2 = R[i, 2, 0] * h0 + R[i, 2, 1] * h1 + R[i, 2, 2] * h2
            C[par, 0] += m
            C[par, 1] += r0 + m * p0
            C[par, 2] += r1 + m * p1
            C[par, 3] += r2 + m * p2
            hp = 2.0 * (r0 * p0 + r1 * p1 + r2 * p2) \
                + m * (p0 * p0 + p1 * p1 + p2 * p2)
            for a in range(3):
                for b in range(3):
                    # (R I_o R^T)_ab
                    acc = 0.0
                    for k in range(3):
                        t = R[i, a, 0] * C[i, 4 + k] \
                            + R[i, a, 1] * C[i, 7 + k] \
                            + R[i, a, 2] * C[i, 10 + k]
                        acc += t * R[i, b, k]
                    ra = r0 if a == 0 else (r1 if a == 1 else r2)
                    rb = r0 if b == 0 else (r1 if b == 1 else r2)
                    pa = P[i, a]
                    pb = P[i, b]
                    acc -= m * pa * pb + ra * pb + pa * rb
                    if a == b:
                        acc += hp
                    C[par, 4 + 3 * a + b] += acc


def crba(q, parents, joint_types, axes, rotations, translations, masses,
         coms, inertias, armature, M):
    """Write the joint-space inertia matrix ``M(q)`` (n, n, armature on
    the diagonal) into ``M``."""
    n = q.size
    R = np.empty((n, 3, 3))
    P = np.empty((n, 3))
    C = np.empty((n, 13))
    joint_transforms(q, joint_types, axes, rotations, translations, R, P)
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
    R = np.empty((n, 3, 3))
    P = np.empty((n, 3))
    oR = np.empty((n, 3, 3))
    oP = np.empty((n, 3))
    joint_transforms(q, joint_types, axes, rotations, translations, R, P)
    acc = 0.0
    for i in range(n):
        par = parents[i]
        for a in range(3):
            if par < 0:
                for b in range(3):
                    oR[i, a, b] = R[i, a, b]
                oP[i, a] = P[i, a]
            else:
                for b in range(3):
                    oR[i, a, b] = oR[par, a, 0] * R[i, 0, b] \
                        + oR[par, a, 1] * R[i, 1, b] \
                        + oR[par, a, 2] * R[i, 2, b]
                oP[i, a] = oP[par, a] + oR[par, a, 0] * P[i, 0] \
                    + oR[par, a, 1] * P[i, 1] + oR[par, a, 2] * P[i, 2]
        for a in range(3):
            c = oP[i, a] + oR[i, a, 0] * coms[i, 0] \
                + oR[i, a, 1] * coms[i, 1] + oR[i, a, 2] * coms[i, 2]
            acc -= masses[i] * g[a] * c
    return acc


def friction(dq, viscous, coulomb, smoothing, F):
    """Write ``viscous dq + coulomb tanh(dq / smoothing)`` into ``F``."""
    for i in range(dq.size):
        F[i] = viscous[i] * dq[i] + coulomb[i] * math.tanh(dq[i] / smoothing)


def _add_friction(dq, viscous, coulomb, smoothing, out):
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
    R = np.empty((n, 3, 3))
    P = np.empty((n, 3))
    W = np.empty((n, 18))
    M = np.empty((n, n))
    joint_transforms(q, joint_types, axes, rotations, translations, R, P)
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

try:
    import numba as _numba
except ImportError:                         # pragma: no cover - no numba
    _numba = None

#: Whether the module-level kernels are numba dispatchers.
JITTED = _numba is not None

if JITTED:
    def _jit(fn, inline='never'):
        return _numba.njit(cache=True, nogil=True, inline=inline)(fn)

    joint_transforms = _jit(joint_transforms, 'always')
    _rnea_core = _jit(_rnea_core, 'always')
    _crba_core = _jit(_crba_core, 'always')
    _add_friction = _jit(_add_friction, 'always')
    rnea = _jit(rnea)
    crba = _jit(crba)
    gravity = _jit(gravity)
    potential = _jit(potential)
    friction = _jit(friction)
    bias = _jit(bias)
    inverse_dynamics = _jit(inverse_dynamics)
    forward_dynamics = _jit(forward_dynamics)
