"""The Jacobian of a loop, assembled from its blocks' Jacobians.

The graph's maps are linear (:func:`nfblocks.engine.graph.flatten`): the
leaves' stacked inputs ``U`` and the system outputs ``y`` are
``U = K Y + L u`` and ``y = P Y + Q u`` in the leaves' stacked outputs
``Y`` and the system inputs ``u``.  With the leaves' Jacobians stacked
block-diagonally, ``dx/dt = A_L x + B_L U`` and ``Y = C_L x + D_L U`` (to
first order), the static feedthrough chains are solved at once,
``(I - K D_L) U = K C_L x + L u``, and::

    A = A_L + B_L S K C_L,           B = B_L S L,
    C = P (C_L + D_L S K C_L),       D = P D_L S L + Q,
    with S = (I - K D_L)^-1

(``I - K D_L`` is invertible whenever the loop has no algebraic loop:
``K D_L`` is then nilpotent).  Each leaf's Jacobian comes from

=====================================  ====================================
leaf                                   Jacobian
=====================================  ====================================
:class:`nfblocks.Block` with one       ``block.jacobian(t, x, u, params)``
(see ``Block.has_jacobian``)           (analytic for the bundled blocks)
:class:`control.StateSpace`            its ``A, B, C, D``
anything else                          central differences of its own
                                       ``_rhs``/``_out``, step
                                       ``h_j = FD_STEP * max(1, |z_j|)``
=====================================  ====================================

``FD_STEP = eps**(1/3)`` (about 6.1e-6) balances the ``O(h^2)`` truncation
error of the central difference with its ``O(eps/h)`` round-off: for
smooth functions the relative error is about ``eps**(2/3)``, 4e-11.

The operating point of every internal signal is computed by evaluating the
leaves' output functions once each, in the order of their declared
feedthrough, falling back to python-control's repeated sweeps when the
declared feedthrough leaves a cycle.  The implicit solvers of
:func:`nfblocks.simulate` and :func:`nfblocks.linearize_along` both use
this class.
"""

from __future__ import annotations

import numpy as np
import control as ct
from control.nlsys import NonlinearIOSystem
from control.statesp import StateSpace

from ..blocks._block import Block
from ..blocks._util import central_difference
from . import graph as _graph

__all__ = ['FD_STEP', 'LoopJacobian']

#: Relative step of the central differences used for blocks without an
#: analytic Jacobian (and by ``method='numerical'``): ``eps**(1/3)``.
FD_STEP = float(np.finfo(float).eps ** (1.0 / 3.0))

_METHODS = ('auto', 'analytic', 'numerical')


def _numerical_jacobian(sys, t, x, u, step):
    """Central differences of a system's ``_rhs``/``_out`` (params as set
    by the last ``_update_params``)."""
    nx, ny = sys.nstates, sys.noutputs

    def fun(z):
        xs, us = z[:nx], z[nx:]
        out = np.asarray(sys._out(t, xs, us), dtype=float).reshape(-1)
        if nx:
            dx = np.asarray(sys._rhs(t, xs, us), dtype=float).reshape(-1)
            return np.concatenate((dx, out))
        return out

    z = np.concatenate((np.asarray(x, float).reshape(-1),
                        np.asarray(u, float).reshape(-1)))
    J = central_difference(fun, z, step, nrows=nx + ny)
    return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]


class _Leaf:
    __slots__ = ('sys', 'name', 'nx', 'ni', 'no', 'xs', 'us', 'ys', 'kind',
                 'checked', 'const', 'K', 'L', 'label')


class LoopJacobian:
    """Leaves, wiring and per-point Jacobian of one system (see the module
    docstring)."""

    def __init__(self, sys, method='auto', step=FD_STEP):
        if method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, got "
                             f"{method!r}")
        if not isinstance(sys, ct.InputOutputSystem):
            raise TypeError(f"sys must be a control.InputOutputSystem, got "
                            f"{type(sys).__name__}")
        if not isinstance(sys, NonlinearIOSystem):
            raise TypeError(f"sys must be a NonlinearIOSystem (or "
                            f"StateSpace / interconnect); convert "
                            f"{type(sys).__name__} with control.ss first")
        if sys.isdtime(strict=True):
            raise ValueError("linearization along trajectories is for "
                             "continuous-time systems; sys is discrete time")
        step = float(step)
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"step must be a positive float, got {step!r}")
        self.sys, self.method, self.step = sys, method, step
        if method == 'numerical':
            flat = ([(sys, str(sys.name))], np.zeros((sys.ninputs,
                                                      sys.noutputs)),
                    np.eye(sys.ninputs), np.eye(sys.noutputs),
                    np.zeros((sys.noutputs, sys.ninputs)))
        else:
            f = _graph.flatten(sys)
            flat = (f.leaves, f.A, f.B, f.Cy, f.Dy)
        blocks, self.K, self.L, self.P, self.Q = flat
        self.leaves = []
        xs = us = ys = 0
        for blk, name in blocks:
            lf = _Leaf()
            lf.sys, lf.name = blk, name
            lf.nx, lf.ni, lf.no = blk.nstates, blk.ninputs, blk.noutputs
            lf.xs = slice(xs, xs + lf.nx)
            lf.us = slice(us, us + lf.ni)
            lf.ys = slice(ys, ys + lf.no)
            lf.checked, lf.const = False, None
            lf.label = None
            if method == 'numerical':
                lf.kind = 'central-difference'
            elif isinstance(blk, Block) and blk.has_jacobian:
                lf.kind = 'jacobian'
                if blk.jacobian_kind != 'analytic':
                    lf.label = blk.jacobian_kind
            elif isinstance(blk, StateSpace):
                lf.kind = 'state-space'
                lf.const = tuple(np.asarray(m, dtype=float) for m in (
                    blk.A, blk.B, blk.C, blk.D))
            else:
                if method == 'analytic':
                    raise ValueError(
                        f"method='analytic' but block {name!r} declares no "
                        f"analytic Jacobian (use method='auto' for central "
                        f"differences on that block)")
                lf.kind = 'central-difference'
            lf.K = self.K[lf.us]
            lf.L = self.L[lf.us]
            xs, us, ys = xs + lf.nx, us + lf.ni, ys + lf.no
            self.leaves.append(lf)
        self.NX, self.NU, self.NY = xs, us, ys
        if self.NX != sys.nstates:
            raise ValueError(f"the leaves of {sys.name!r} have {self.NX} "
                             f"states, the system {sys.nstates}")
        self._order()

    # -- evaluation order of the leaves' output functions
    def _order(self):
        n = len(self.leaves)
        dep = np.zeros((n, n), dtype=bool)
        for a, la in enumerate(self.leaves):
            ft = _graph.feedthrough_matrix(la.sys)
            if not ft.any():
                continue
            rows = self.K[la.us][ft.any(axis=0)]
            if rows.size == 0:
                continue
            used = np.abs(rows).sum(axis=0) != 0
            for b, lb in enumerate(self.leaves):
                dep[a, b] = used[lb.ys].any()
        order, done = [], np.zeros(n, dtype=bool)
        while len(order) < n:
            ready = [i for i in range(n) if not done[i]
                     and not (dep[i] & ~done).any()]
            if not ready:
                break
            for i in ready:
                done[i] = True
                order.append(i)
        self.acyclic = len(order) == n
        order += [i for i in range(n) if not done[i]]
        self.order = [self.leaves[i] for i in order]

    @property
    def block_methods(self):
        """``{leaf name: kind}``, kind one of ``'jacobian'`` (the block's
        analytic one), ``'directional-derivative'`` (an FMU's own
        derivatives, through the block's Jacobian), ``'state-space'``,
        ``'central-difference'`` (here, or inside the block's Jacobian, as
        its ``jacobian_kind`` declares)."""
        return {lf.name: lf.label or lf.kind for lf in self.leaves}

    @property
    def label(self):
        kinds = set(self.block_methods.values())
        if kinds <= {'jacobian', 'state-space', 'directional-derivative'}:
            return 'analytic'
        if kinds == {'central-difference'}:
            return 'numerical'
        return 'mixed'

    def update_params(self, params):
        self.sys._update_params(params)

    def signals(self, t, x, u):
        """Leaves' stacked inputs ``U`` and outputs ``Y`` at (t, x, u)."""
        Y = np.zeros(self.NY)
        Lu = self.L @ u if self.NU else np.zeros(0)
        passes = 1 if self.acyclic else len(self.leaves) + 1
        for _ in range(passes):
            changed = False
            for lf in self.order:
                if not lf.no:
                    continue
                ul = lf.K @ Y + Lu[lf.us]
                y = np.asarray(lf.sys._out(t, x[lf.xs], ul),
                               dtype=float).reshape(-1)
                if not self.acyclic and not np.array_equal(y, Y[lf.ys]):
                    changed = True
                Y[lf.ys] = y
            if self.acyclic or not changed:
                break
        else:
            if changed:
                raise RuntimeError(
                    f"algebraic loop detected in {self.sys.name!r}: the "
                    f"internal signals do not settle")
        return self.K @ Y + Lu, Y

    def _leaf_jacobian(self, lf, t, x, u):
        if lf.kind == 'state-space':
            return lf.const
        if lf.kind == 'central-difference':
            mats = _numerical_jacobian(lf.sys, t, x, u, self.step)
        else:
            mats = lf.sys.jacobian(t, x, u, lf.sys._current_params)
            self._check_shapes(lf, mats)
        for letter, m in zip('ABCD', mats):
            if not np.isfinite(m).all():
                how = 'central differences of its functions give' if \
                    lf.kind == 'central-difference' else 'its jacobian returned'
                raise ValueError(
                    f"block {lf.name!r}: {how} a non-finite {letter} at t = "
                    f"{t:g} (x = {np.round(x, 6).tolist()}, u = "
                    f"{np.round(u, 6).tolist()})")
        return mats

    @staticmethod
    def _check_shapes(lf, mats):
        if not lf.checked:
            want = ((lf.nx, lf.nx), (lf.nx, lf.ni), (lf.no, lf.nx),
                    (lf.no, lf.ni))
            try:
                got = tuple(np.shape(m) for m in mats)
            except TypeError:
                got = None
            if got is None or len(got) != 4 or any(
                    g != w for g, w in zip(got, want)):
                raise ValueError(
                    f"block {lf.name!r}: jacobian(t, x, u) must return "
                    f"(A, B, C, D) of shapes {want}, got {got}")
            lf.checked = True

    def jacobian(self, t, x, u, out=None):
        """Loop Jacobian (A, B, C, D) at (t, x, u)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        NX, NU, NY = self.NX, self.NU, self.NY
        U, _ = self.signals(t, x, u)
        AL = np.zeros((NX, NX))
        BL = np.zeros((NX, NU))
        CL = np.zeros((NY, NX))
        DL = np.zeros((NY, NU))
        for lf in self.leaves:
            a, b, c, d = self._leaf_jacobian(lf, t, x[lf.xs], U[lf.us])
            if lf.nx:
                AL[lf.xs, lf.xs] = a
                if lf.ni:
                    BL[lf.xs, lf.us] = b
                if lf.no:
                    CL[lf.ys, lf.xs] = c
            if lf.no and lf.ni:
                DL[lf.ys, lf.us] = d
        if NU:
            G = np.eye(NU) - self.K @ DL
            try:
                R = np.linalg.solve(G, np.hstack((self.K @ CL, self.L)))
            except np.linalg.LinAlgError:
                raise RuntimeError(
                    f"algebraic loop in {self.sys.name!r}: I - K D is "
                    f"singular at t = {t}") from None
            Ux, Uu = R[:, :NX], R[:, NX:]
            A = AL + BL @ Ux
            B = BL @ Uu
            C = self.P @ (CL + DL @ Ux)
            D = self.P @ (DL @ Uu) + self.Q
        else:
            A, B = AL, np.zeros((NX, self.sys.ninputs))
            C, D = self.P @ CL, self.Q.copy()
        return A, B, C, D


