"""Linearization along trajectories and the Lyapunov monitor (issue 4).

Two tools for reading a run of a loop (or of any python-control system):

* :func:`linearize_along` -- the Jacobians ``(A, B, C, D)`` of a system at
  the points ``(t, x(t), u(t))`` of a simulated response, as a
  :class:`TrajectoryLinearization` (stacked arrays, ``[k]`` a
  :class:`control.StateSpace` with the system's signal names, frozen-time
  poles, :func:`plot_frozen_poles`).  :func:`linearize_at` is the one-point
  version (an analytic drop-in for :func:`control.linearize`).
* :func:`lyapunov_monitor` -- the Lyapunov function of eq. (25),
  ``V = 1/2 r^T M(q) r + 1/2 sum_i ||W~_i||^2 / d_fi``, its terms and its
  predicted derivative along a response, against the ultimate bound of
  Theorem 2, ``||r|| <= (tau_B + mu_N) / lambda_min(Kv)``
  (:func:`plot_lyapunov`); :func:`fit_reference_weights` gives a reference
  weight matrix ``W*`` by least squares of the robot function ``f(x)`` of
  eq. (16) (:func:`robot_function`) on the estimator's regressor.

How a loop's Jacobian is assembled
----------------------------------
An interconnect (nested ones included) is flattened into its leaf blocks.
The interconnect's ``connect_map``, ``input_map`` and ``output_map`` are
linear, so the leaves' stacked inputs ``U`` and the system outputs ``y`` are
linear in the leaves' stacked outputs ``Y`` and the system inputs ``u``::

    U = K Y + L u,     y = P Y + Q u.

With the leaves' Jacobians stacked block-diagonally,
``dx/dt = A_L x + B_L U`` and ``Y = C_L x + D_L U`` (to first order), the
static feedthrough chains are solved at once,
``(I - K D_L) U = K C_L x + L u``, and

    A = A_L + B_L S K C_L,           B = B_L S L,
    C = P (C_L + D_L S K C_L),       D = P D_L S L + Q,
    with S = (I - K D_L)^-1

(``I - K D_L`` is invertible whenever the loop has no algebraic loop:
``K D_L`` is then nilpotent).  Each leaf's Jacobian comes from

=====================================  ====================================
leaf                                   Jacobian
=====================================  ====================================
has ``sys.jacobian(t, x, u)``          that (analytic for nfblocks'
                                       blocks: ``(A, B, C, D)`` of the
                                       update and output functions)
:class:`control.StateSpace`            its ``A, B, C, D``
anything else                          central differences of its own
                                       ``_rhs``/``_out``, step
                                       ``h_j = FD_STEP * max(1, |z_j|)``
=====================================  ====================================

``FD_STEP = eps**(1/3)`` (about 6.1e-6) balances the ``O(h^2)`` truncation
error of the central difference with its ``O(eps/h)`` round-off: for
smooth functions the relative error is about ``eps**(2/3)``, 4e-11.  An
interconnect that carries a ``jacobian`` attribute is treated as one leaf.

The operating point of every internal signal (the inputs at which the leaf
Jacobians are evaluated) is computed by evaluating the leaves' output
functions once each, in the order of their declared feedthrough
(``sys.feedthrough``; full feedthrough is assumed for blocks without it),
falling back to python-control's repeated sweeps when the declared
feedthrough leaves a cycle.

Readings and decisions
----------------------
* Where a block's law switches (weight hopping, dead zone, ``sign``), the
  Jacobian is that of the branch active at the point (the blocks' own
  convention); finite differences across a switch are meaningless anyway.
* Points not on the response's time grid are linearly interpolated
  between the two neighbouring samples (state and input); pass grid times
  for points exactly on the simulated trajectory.
* A response supplies the system's states and inputs by name: state ``s``
  is looked up among the response's states (as ``s`` or
  ``'<sysname>_s'``, python-control's name inside an interconnect), then
  among its outputs; input ``u`` among its inputs, then its outputs.  So a
  block (the plant, say) can be linearized along a closed-loop response.
  Without names, states and inputs are taken in order when the sizes
  agree.  A response without inputs means zero inputs.
"""

from __future__ import annotations

import inspect
import numbers
from dataclasses import dataclass

import numpy as np
import control as ct
from control.nlsys import InterconnectedSystem, NonlinearIOSystem
from control.statesp import StateSpace

from ..blocks._util import central_difference
from ..engine.graph import _blockdiag

__all__ = ['FD_STEP', 'TrajectoryLinearization', 'linearize_along',
           'linearize_at', 'plot_frozen_poles', 'BlockTrajectory',
           'block_trajectory', 'robot_function', 'ReferenceWeights',
           'fit_reference_weights', 'LyapunovMonitor', 'lyapunov_monitor',
           'plot_lyapunov']

#: Relative step of the central differences used for blocks without an
#: analytic Jacobian (and by ``method='numerical'``): ``eps**(1/3)``.
FD_STEP = float(np.finfo(float).eps ** (1.0 / 3.0))

_METHODS = ('auto', 'analytic', 'numerical')


# ---------------------------------------------------------------------------
# Flattening an interconnect into leaves and linear wiring
# ---------------------------------------------------------------------------

def _expandable(sys):
    """An interconnect python-control evaluates through its maps."""
    if not isinstance(sys, InterconnectedSystem) or hasattr(sys, 'jacobian'):
        return False
    cls = type(sys)
    return (cls._rhs is InterconnectedSystem._rhs
            and cls._out is InterconnectedSystem._out
            and cls._compute_static_io
            is InterconnectedSystem._compute_static_io)


def _flatten(sys, path):
    """Leaves ``[(block, dotted name)]`` and maps ``U = K Y + L u``,
    ``y = P Y + Q u`` (leaves in the system's state order)."""
    if not _expandable(sys):
        ni, no = sys.ninputs, sys.noutputs
        name = '.'.join(path) if path else str(sys.name)
        return ([(sys, name)], np.zeros((ni, no)), np.eye(ni), np.eye(no),
                np.zeros((no, ni)))
    index_name = {i: nm for nm, i in getattr(sys, 'syslist_index',
                                             {}).items()}
    parts = [_flatten(sub, path + (str(index_name.get(i, sub.name)),))
             for i, sub in enumerate(sys.syslist)]
    nin_sub = sum(s.ninputs for s in sys.syslist)
    nout_sub = sum(s.noutputs for s in sys.syslist)
    Cs = np.asarray(sys.connect_map, dtype=float).reshape(nin_sub, nout_sub)
    Is = np.asarray(sys.input_map, dtype=float).reshape(nin_sub, sys.ninputs)
    Os = np.asarray(sys.output_map, dtype=float).reshape(
        sys.noutputs, nout_sub + nin_sub)
    leaves = [leaf for p in parts for leaf in p[0]]
    NU = sum(p[1].shape[0] for p in parts)
    NY = sum(p[1].shape[1] for p in parts)
    Kd = _blockdiag([p[1] for p in parts], (NU, NY))
    Ld = _blockdiag([p[2] for p in parts], (NU, nin_sub))
    Pd = _blockdiag([p[3] for p in parts], (nout_sub, NY))
    Qd = _blockdiag([p[4] for p in parts], (nout_sub, nin_sub))
    # subsystem inputs: u_sub = Cs (Pd Y + Qd u_sub) + Is u
    G = np.eye(nin_sub) - Cs @ Qd
    try:
        W = np.linalg.solve(G, np.hstack((Cs @ Pd, Is)))
    except np.linalg.LinAlgError:
        raise ValueError(f"the signals of {sys.name!r} pass straight "
                         f"through nested interconnects in a loop (an "
                         f"algebraic loop)") from None
    Wy, Wu = W[:, :NY], W[:, NY:]
    Oy, Ou = Os[:, :nout_sub], Os[:, nout_sub:]
    OQ = Oy @ Qd + Ou
    return (leaves, Kd + Ld @ Wy, Ld @ Wu, Oy @ Pd + OQ @ Wy, OQ @ Wu)


def _feedthrough(sys):
    shape = (sys.noutputs, sys.ninputs)
    if sys.noutputs == 0 or sys.ninputs == 0:
        return np.zeros(shape, dtype=bool)
    if isinstance(sys, StateSpace):
        return np.asarray(sys.D != 0).reshape(shape)
    if isinstance(sys, NonlinearIOSystem) and not isinstance(
            sys, InterconnectedSystem) and sys.outfcn is None:
        return np.zeros(shape, dtype=bool)
    ft = getattr(sys, 'feedthrough', None)
    if ft is None:
        return np.ones(shape, dtype=bool)
    return np.broadcast_to(np.asarray(ft, dtype=bool), shape)


def _takes_params(fun):
    try:
        sig = inspect.signature(fun)
    except (TypeError, ValueError):
        return False
    if 'params' in sig.parameters:
        return True
    pos = [p for p in sig.parameters.values()
           if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(pos) >= 4 or any(p.kind == p.VAR_POSITIONAL
                                for p in sig.parameters.values())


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
                 'jac', 'with_params', 'checked', 'const', 'K', 'L')


class _Assembly:
    """Leaves, wiring and per-point evaluation of one system."""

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
            flat = _flatten(sys, ())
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
            jac = getattr(blk, 'jacobian', None)
            if method == 'numerical':
                lf.kind = 'central-difference'
            elif callable(jac):
                lf.kind, lf.jac = 'jacobian', jac
                lf.with_params = _takes_params(jac)
            elif isinstance(blk, StateSpace):
                lf.kind = 'state-space'
                lf.const = tuple(np.asarray(m, dtype=float) for m in (
                    blk.A, blk.B, blk.C, blk.D))
            else:
                if method == 'analytic':
                    raise ValueError(
                        f"method='analytic' but block {name!r} has no "
                        f"'jacobian' attribute (use method='auto' for "
                        f"central differences on that block)")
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
            ft = _feedthrough(la.sys)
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
        """``{leaf name: kind}``, kind one of ``'jacobian'``,
        ``'state-space'``, ``'central-difference'``."""
        return {lf.name: lf.kind for lf in self.leaves}

    @property
    def label(self):
        kinds = {lf.kind for lf in self.leaves}
        if kinds <= {'jacobian', 'state-space'}:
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
            return _numerical_jacobian(lf.sys, t, x, u, self.step)
        if lf.with_params:
            mats = lf.jac(t, x, u, lf.sys._current_params)
        else:
            mats = lf.jac(t, x, u)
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
        return mats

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


# ---------------------------------------------------------------------------
# Operating points from a response
# ---------------------------------------------------------------------------

def _response_arrays(response, trace):
    """(time, X (nt, nx), U (nt, nu), labels) from a response or a tuple."""
    if isinstance(response, ct.TimeResponseData):
        t = np.asarray(response.time, dtype=float).reshape(-1)
        X = response.x
        Uu = response.u
        if X is None:
            raise ValueError("response has no states (simulate with "
                             "return_x=True or use nfblocks.simulate)")
        X = np.asarray(X, dtype=float)
        Y = response.y
        Y = None if Y is None else np.asarray(Y, dtype=float)
        Uu = None if Uu is None else np.asarray(Uu, dtype=float)
        arrays = []
        for arr in (X, Uu, Y):
            if arr is not None and arr.ndim == 3:
                if arr.shape[1] != 1 and trace is None:
                    raise ValueError(
                        f"response has {arr.shape[1]} traces; pass trace=k")
                arr = arr[:, 0 if trace is None else trace, :]
            elif arr is not None and arr.ndim == 1:
                arr = arr.reshape(1, -1)
            arrays.append(arr)
        X, Uu, Y = arrays
        labels = (list(response.state_labels or []),
                  list(response.input_labels or []),
                  list(response.output_labels or []))
        return t, X.T, None if Uu is None else Uu.T, \
            None if Y is None else Y.T, labels
    try:
        t, X, Uu = response
    except (TypeError, ValueError):
        raise TypeError("response must be a control.TimeResponseData or a "
                        "tuple (time, states, inputs) with states of shape "
                        "(nstates, ntimes)") from None
    t = np.asarray(t, dtype=float).reshape(-1)
    X = np.asarray(X, dtype=float).reshape(-1, t.size)
    Uu = None if Uu is None else np.asarray(Uu, dtype=float).reshape(
        -1, t.size)
    return t, X.T, None if Uu is None else Uu.T, None, ([], [], [])


def _pick(sys, t, X, Uu, Y, labels):
    """Columns of the response that give sys's states and inputs."""
    slab, ilab, olab = labels
    nt = t.size
    cols = []
    for what, names, n, prim, primlab in (
            ('state', sys.state_labels, sys.nstates, X, slab),
            ('input', sys.input_labels, sys.ninputs, Uu, ilab)):
        if n == 0:
            cols.append(np.zeros((nt, 0)))
            continue
        if prim is None and what == 'input':
            by_name = [nm in olab for nm in names] if Y is not None else []
            if by_name and all(by_name):
                cols.append(Y[:, [olab.index(nm) for nm in names]])
            else:
                cols.append(np.zeros((nt, n)))       # zero inputs
            continue
        picked, missing = [], []
        for nm in names:
            cands = [nm, f'{sys.name}_{nm}'] if what == 'state' else [nm]
            src = None
            for c in cands:
                if c in primlab:
                    src = prim[:, primlab.index(c)]
                    break
            if src is None and Y is not None and nm in olab:
                src = Y[:, olab.index(nm)]
            if src is None:
                missing.append(nm)
            picked.append(src)
        if not missing:
            cols.append(np.column_stack(picked))
        elif prim is not None and prim.shape[1] == n and \
                len(missing) == n:
            cols.append(prim)                       # positional
        else:
            raise ValueError(
                f"the response does not give the {what}s {missing} of "
                f"{sys.name!r} (looked among its {what}s "
                f"{primlab[:8]}{'...' if len(primlab) > 8 else ''} and "
                f"outputs)")
    return cols[0], cols[1]


def _at_times(t, Xs, times):
    """Rows of the arrays in Xs at ``times`` (grid or interpolated)."""
    if times is None:
        return t.copy(), [a.copy() for a in Xs]
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size == 0 or not np.all(np.isfinite(times)):
        raise ValueError(f"times must be finite, got {times!r}")
    span = max(abs(t[0]), abs(t[-1]), 1.0) * 1e-12
    if times.min() < t[0] - span or times.max() > t[-1] + span:
        raise ValueError(f"times must lie in the response's range "
                         f"[{t[0]}, {t[-1]}], got [{times.min()}, "
                         f"{times.max()}]")
    idx = np.clip(np.searchsorted(t, times), 1, max(t.size - 1, 1))
    out = []
    for a in Xs:
        rows = np.empty((times.size, a.shape[1]))
        for k, (tk, i) in enumerate(zip(times, idx)):
            if t.size == 1:
                rows[k] = a[0]
                continue
            if abs(t[i] - tk) <= span:
                rows[k] = a[i]
            elif abs(t[i - 1] - tk) <= span:
                rows[k] = a[i - 1]
            else:
                w = (tk - t[i - 1]) / (t[i] - t[i - 1])
                rows[k] = (1 - w) * a[i - 1] + w * a[i]
        out.append(rows)
    return times, out


def _operating_points(sys, response, times, trace=None):
    t, X, Uu, Y, labels = _response_arrays(response, trace)
    if t.size == 0:
        raise ValueError("response has no time points")
    Xs, Us = _pick(sys, t, X, Uu, Y, labels)
    return _at_times(t, [Xs, Us], times)


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

class TrajectoryLinearization:
    """Linearizations of a system at the points of a trajectory.

    Attributes
    ----------
    times : ndarray, shape (K,)
    A, B, C, D : ndarray, shapes (K, n, n), (K, n, m), (K, p, n), (K, p, m)
        ``A[k] = d f/d x`` etc. at ``(times[k], states[k], inputs[k])``.
    states, inputs : ndarray, shapes (K, n), (K, m)
        The operating points.
    state_labels, input_labels, output_labels : list of str
        The system's signal names (kept by ``[k]``).
    name : str
        The system's name.
    method : {'analytic', 'numerical', 'mixed'}
        ``'analytic'`` when every leaf block gave its own Jacobian (or is a
        StateSpace), ``'numerical'`` when all were central differences,
        ``'mixed'`` otherwise.
    block_methods : dict
        Per leaf block (dotted name): ``'jacobian'``, ``'state-space'`` or
        ``'central-difference'``.
    step : float
        Relative central-difference step used (see :data:`FD_STEP`).

    Notes
    -----
    ``len(lin)`` is K; ``lin[k]`` is a :class:`control.StateSpace` with the
    system's state, input and output names (name
    ``'<sys>$linearized[k]'``, attribute ``time``); ``lin[a:b]`` or
    ``lin[index_array]``
    is a new :class:`TrajectoryLinearization`; iteration yields the
    StateSpace objects.
    """

    def __init__(self, times, A, B, C, D, states, inputs, *, state_labels,
                 input_labels, output_labels, name, method, block_methods,
                 step):
        self.times = np.asarray(times, dtype=float)
        self.A, self.B, self.C, self.D = A, B, C, D
        self.states, self.inputs = states, inputs
        self.state_labels = list(state_labels)
        self.input_labels = list(input_labels)
        self.output_labels = list(output_labels)
        self.name, self.method = name, method
        self.block_methods = dict(block_methods)
        self.step = step
        self._poles = None

    def __len__(self):
        return self.times.size

    def __repr__(self):
        return (f"<TrajectoryLinearization of {self.name!r}: {len(self)} "
                f"points in [{self.times[0]:g}, {self.times[-1]:g}] s, "
                f"{self.A.shape[1]} states, {self.B.shape[2]} inputs, "
                f"{self.C.shape[1]} outputs, {self.method}>")

    def _subset(self, idx):
        sub = TrajectoryLinearization(
            self.times[idx], self.A[idx], self.B[idx], self.C[idx],
            self.D[idx], self.states[idx], self.inputs[idx],
            state_labels=self.state_labels, input_labels=self.input_labels,
            output_labels=self.output_labels, name=self.name,
            method=self.method, block_methods=self.block_methods,
            step=self.step)
        if self._poles is not None:
            sub._poles = self._poles[idx]
        return sub

    def __getitem__(self, k):
        if isinstance(k, numbers.Integral):
            K = len(self)
            if not -K <= k < K:
                raise IndexError(f"index {k} out of range for {K} points")
            k = k % K
            ss = StateSpace(
                self.A[k], self.B[k], self.C[k], self.D[k], 0,
                states=self.state_labels, inputs=self.input_labels,
                outputs=self.output_labels,
                name=f'{self.name}$linearized[{k}]',
                remove_useless_states=False)
            ss.time = float(self.times[k])
            return ss
        if isinstance(k, slice):
            return self._subset(k)
        idx = np.asarray(k)
        if idx.dtype == bool or np.issubdtype(idx.dtype, np.integer):
            return self._subset(idx)
        raise TypeError(f"index must be an int, a slice or an index array, "
                        f"got {k!r}")

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def poles(self):
        """Frozen-time poles: eigenvalues of ``A[k]``, shape (K, n), each
        row sorted by decreasing real part (then imaginary part)."""
        if self._poles is None:
            if self.A.shape[1] == 0:
                self._poles = np.zeros((len(self), 0), dtype=complex)
            else:
                ev = np.linalg.eigvals(self.A).astype(complex)
                order = np.lexsort((-ev.imag, -ev.real), axis=-1)
                self._poles = np.take_along_axis(ev, order, axis=-1)
        return self._poles

    def spectral_abscissa(self):
        """Largest real part of the frozen-time poles at each point, (K,)."""
        p = self.poles()
        return p.real.max(axis=1) if p.shape[1] else np.full(len(self),
                                                            -np.inf)

    def plot_poles(self, **kwargs):
        """:func:`plot_frozen_poles` of this linearization."""
        return plot_frozen_poles(self, **kwargs)


def _check_params(params):
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {params!r}")
    return params


def linearize_along(sys, response, times=None, *, params=None,
                    method='auto', step=FD_STEP, trace=None):
    """Linearize a system at the points ``(t, x(t), u(t))`` of a response.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        A block, a :class:`control.StateSpace` or an interconnect (nested
        interconnects are flattened), continuous time.
    response : control.TimeResponseData or (time, states, inputs)
        A run with states (e.g. from :func:`nfblocks.simulate` or
        :func:`control.input_output_response`).  States and inputs are
        matched by name (see the module's Readings), so a block can be
        linearized along a run of a loop that contains it.  A tuple gives
        states of shape (nstates, ntimes) and inputs (ninputs, ntimes) or
        None (zero).
    times : array_like, optional
        Time points (default: all the response's).  Points between samples
        are linearly interpolated.
    params : dict, optional
        Parameters, as for :func:`control.linearize`.
    method : {'auto', 'analytic', 'numerical'}, optional
        ``'auto'``: each leaf block's ``jacobian`` where it has one (or its
        matrices for a StateSpace), central differences of that block
        otherwise.  ``'analytic'``: refuse blocks without ``jacobian``.
        ``'numerical'``: central differences of the whole system's
        right-hand side and output (any system; slow for big loops).
    step : float, optional
        Relative central-difference step, ``h_j = step * max(1, |z_j|)``
        (default :data:`FD_STEP` = ``eps**(1/3)``).
    trace : int, optional
        Trace of a multi-trace response.

    Returns
    -------
    TrajectoryLinearization
        ``.times``, ``.A``, ``.B``, ``.C``, ``.D`` (stacked), ``len()``,
        ``[k]`` (a StateSpace with the system's signal names), ``.poles()``,
        ``.method`` and ``.block_methods`` (which Jacobians were used).

    See Also
    --------
    linearize_at, plot_frozen_poles

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import linearize_along
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 1.0)
    >>> lin = linearize_along(loop, resp, times=[0.0, 0.5, 1.0])
    >>> len(lin), lin.method, lin[1].state_labels[:2]
    (3, 'analytic', ['plant_q[0]', 'plant_q[1]'])
    >>> np.allclose(np.poly(lin.A[2]), np.polymul([1, 20, 100], [1, 20, 100]))
    True
    """
    _check_params(params)
    asm = _Assembly(sys, method, step)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    K = times.size
    nx, nu, ny = sys.nstates, sys.ninputs, sys.noutputs
    A = np.empty((K, nx, nx))
    B = np.empty((K, nx, nu))
    C = np.empty((K, ny, nx))
    D = np.empty((K, ny, nu))
    asm.update_params(params)
    for k in range(K):
        A[k], B[k], C[k], D[k] = asm.jacobian(times[k], Xs[k], Us[k])
    return TrajectoryLinearization(
        times, A, B, C, D, Xs, Us, state_labels=sys.state_labels,
        input_labels=sys.input_labels, output_labels=sys.output_labels,
        name=str(sys.name), method=asm.label,
        block_methods=asm.block_methods, step=asm.step)


def linearize_at(sys, x, u=0.0, t=0.0, *, params=None, method='auto',
                 step=FD_STEP, name=None):
    """Linearize at one point; an analytic :func:`control.linearize`.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
    x : array_like or control.OperatingPoint
        State (or an operating point, whose inputs are then used).
    u : float or array_like, optional
        Input (a scalar is broadcast), default 0.
    t : float, optional
        Time, default 0.
    params, method, step
        As in :func:`linearize_along`.
    name : str, optional
        Name of the StateSpace (default ``'<sys>$linearized'``).

    Returns
    -------
    control.StateSpace
        With the system's state, input and output names; attributes
        ``method`` and ``block_methods`` say which Jacobians were used.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import linearize_at
    >>> plant = nfb.arm_plant(nfb.TwoLinkArm())
    >>> lin = linearize_at(plant, [-np.pi / 2, 0, 0, 0])   # hanging, tau = 0
    >>> lin.state_labels, lin.method
    (['q[0]', 'q[1]', 'dq[0]', 'dq[1]'], 'analytic')
    """
    _check_params(params)
    if isinstance(x, ct.OperatingPoint):
        u = x.inputs if u is None or np.ndim(u) == 0 and u == 0.0 else u
        x = x.states
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size != sys.nstates:
        raise ValueError(f"x must have {sys.nstates} entries, got {x.size}")
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.size == 1 and sys.ninputs != 1:
        u = np.full(sys.ninputs, float(u[0]))
    if u.size != sys.ninputs:
        raise ValueError(f"u must have {sys.ninputs} entries, got {u.size}")
    asm = _Assembly(sys, method, step)
    asm.update_params(params)
    A, B, C, D = asm.jacobian(float(t), x, u)
    ss = StateSpace(A, B, C, D, 0, states=sys.state_labels,
                    inputs=sys.input_labels, outputs=sys.output_labels,
                    name=name or f'{sys.name}$linearized',
                    remove_useless_states=False)
    ss.method = asm.label
    ss.block_methods = asm.block_methods
    return ss


def plot_frozen_poles(lin, *, kind='both', ax=None, zero_tol=1e-9,
                      show_zero=False, title=None):
    """Plot the frozen-time poles of a :class:`TrajectoryLinearization`.

    Parameters
    ----------
    lin : TrajectoryLinearization
    kind : {'both', 'real', 'cloud'}, optional
        ``'real'``: real parts against time (one dot per pole per point);
        ``'cloud'``: the poles in the complex plane, coloured by time;
        ``'both'``: side by side.
    ax : matplotlib Axes or sequence of two, optional
    zero_tol : float, optional
        Poles with ``|p| <= zero_tol * max(1, max|A|)`` count as zero.
    show_zero : bool, optional
        Plot the (numerically) zero poles too; by default they are left
        out and counted in the title (an adaptive loop has many: weight
        directions the update law never moves).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    if kind not in ('both', 'real', 'cloud'):
        raise ValueError(f"kind must be 'both', 'real' or 'cloud', got "
                         f"{kind!r}")
    p = lin.poles()
    t = np.repeat(lin.times[:, None], p.shape[1], axis=1)
    scale = np.maximum(1.0, np.abs(lin.A).max(axis=(1, 2)))[:, None] \
        if p.shape[1] else 1.0
    nonzero = np.abs(p) > zero_tol * scale
    keep = np.ones_like(nonzero) if show_zero else nonzero
    nzero = int((~nonzero).sum() / max(len(lin), 1) + 0.5)
    if ax is None:
        ncol = 2 if kind == 'both' else 1
        fig, axes = plt.subplots(1, ncol, figsize=(5.5 * ncol, 4.2),
                                 squeeze=False)
        axes = list(axes[0])
    else:
        axes = list(np.atleast_1d(ax))
        fig = axes[0].figure
    want = {'both': ['real', 'cloud'], 'real': ['real'],
            'cloud': ['cloud']}[kind]
    if len(axes) < len(want):
        raise ValueError(f"kind={kind!r} needs {len(want)} axes")
    for a, what in zip(axes, want):
        if what == 'real':
            a.scatter(t[keep], p.real[keep], s=4, c='tab:blue',
                      alpha=0.6, linewidths=0)
            a.axhline(0.0, color='k', lw=0.6)
            a.set_xlabel('t (s)')
            a.set_ylabel('Re(pole) (1/s)')
        else:
            sc = a.scatter(p.real[keep], p.imag[keep], s=5, c=t[keep],
                           cmap='viridis', linewidths=0)
            a.axvline(0.0, color='k', lw=0.6)
            if keep.any():      # do not blow round-off up to full height
                span = max(np.abs(p.imag[keep]).max(),
                           0.05 * np.abs(p[keep]).max())
                a.set_ylim(-1.1 * span, 1.1 * span)
            a.set_xlabel('Re (1/s)')
            a.set_ylabel('Im (1/s)')
            fig.colorbar(sc, ax=a, label='t (s)')
        a.grid(True, alpha=0.3)
    head = title or f'frozen-time poles of {lin.name}'
    if not show_zero and nzero:
        head += f' ({nzero} zero poles per point not shown)'
    fig.suptitle(head, fontsize=10)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------
# Signals of one block along a response
# ---------------------------------------------------------------------------

@dataclass
class BlockTrajectory:
    """States, inputs and outputs of one block along a response.

    Arrays are (K, size): ``time``, ``states``, ``inputs``, ``outputs``.
    """
    name: str
    block: object
    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray

    def signal(self, label):
        """The column of an input or output of the block, by name."""
        b = self.block
        if label in b.input_labels:
            return self.inputs[:, b.input_labels.index(label)]
        if label in b.output_labels:
            return self.outputs[:, b.output_labels.index(label)]
        if label in b.state_labels:
            return self.states[:, b.state_labels.index(label)]
        raise KeyError(f"{label!r} is not a signal of block {self.name!r}")


def _find_leaf(asm, block):
    if isinstance(block, str):
        hits = [lf for lf in asm.leaves if lf.name == block
                or lf.name.split('.')[-1] == block]
    else:
        hits = [lf for lf in asm.leaves if lf.sys is block]
    if len(hits) != 1:
        raise ValueError(f"block {block!r} is {'ambiguous' if hits else 'not'}"
                         f" a leaf of the system (leaves: "
                         f"{[lf.name for lf in asm.leaves]})")
    return hits[0]


def block_trajectory(sys, response, block, times=None, *, params=None,
                     trace=None):
    """Inputs, outputs and states of one leaf block along a response.

    Internal signals (the NFN's input ``x``, the plant's torque, ...) are
    recomputed from the response's states and inputs, as python-control
    computes them.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The (interconnected) system the response is a run of.
    response : control.TimeResponseData
    block : str or control.NonlinearIOSystem
        The leaf block: its name (dotted path for nested interconnects) or
        the object.
    times : array_like, optional
        Default all the response's time points.

    Returns
    -------
    BlockTrajectory
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    lf = _find_leaf(asm, block)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    asm.update_params(params)
    K = times.size
    ins, outs = np.empty((K, lf.ni)), np.empty((K, lf.no))
    for k in range(K):
        U, Y = asm.signals(times[k], Xs[k], Us[k])
        ins[k], outs[k] = U[lf.us], Y[lf.ys]
    return BlockTrajectory(lf.name, lf.sys, times, Xs[:, lf.xs], ins, outs)


# ---------------------------------------------------------------------------
# Lyapunov monitor (eq. 25, Theorem 2)
# ---------------------------------------------------------------------------

def robot_function(model, x):
    """The unknown robot function of eq. (16) at regressor points ``x``.

    ``f(x) = M(q) z1 + Vm(q, dq) z2 + G(q) + F(dq)`` with
    ``x = [z1, z2, sin q, cos q, dq]`` (eq. 17), ``q = atan2(sin q, cos q)``.

    Parameters
    ----------
    model : Manipulator
        The (true) arm.
    x : array_like, shape (5 n,) or (K, 5 n)

    Returns
    -------
    ndarray, shape (n,) or (K, n)

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import robot_function
    >>> arm = nfb.TwoLinkArm()
    >>> x = np.r_[0, 0, 0, 0, np.sin([0.3, 0.2]), np.cos([0.3, 0.2]), 0, 0]
    >>> np.allclose(robot_function(arm, x), arm.gravity([0.3, 0.2]))
    True
    """
    n = model.n
    x = np.asarray(x, dtype=float)
    one = x.ndim == 1
    X = np.atleast_2d(x)
    if X.shape[1] != 5 * n:
        raise ValueError(f"x must have 5 n = {5 * n} entries per point, got "
                         f"shape {x.shape}")
    out = np.empty((X.shape[0], n))
    for k, row in enumerate(X):
        z1, z2 = row[:n], row[n:2 * n]
        q = np.arctan2(row[2 * n:3 * n], row[3 * n:4 * n])
        dq = row[4 * n:]
        out[k] = (model.inertia(q) @ z1 + model.coriolis(q, dq) @ z2
                  + model.gravity(q) + model.friction(dq))
    return out[0] if one else out


def _is_estimator(blk):
    m = getattr(blk, 'model', None)
    return m is not None and hasattr(m, 'terms') and hasattr(m, 'weights') \
        and (hasattr(m, 'Df') or hasattr(m, 'F'))


def _estimator_leaf(asm, estimator):
    if estimator is not None:
        lf = _find_leaf(asm, estimator)
        if not _is_estimator(lf.sys):
            raise ValueError(f"block {lf.name!r} is not an NFN or NN "
                             f"estimator (no model with terms and Df/F)")
        return lf
    hits = [lf for lf in asm.leaves if _is_estimator(lf.sys)]
    if len(hits) > 1:
        raise ValueError(f"several estimators {[h.name for h in hits]}; "
                         f"pass estimator=")
    return hits[0] if hits else None


def _plant_leaf(asm, plant):
    if plant is not None:
        return _find_leaf(asm, plant)
    hits = [lf for lf in asm.leaves
            if hasattr(lf.sys, 'model_at') or (
                hasattr(getattr(lf.sys, 'model', None), 'inertia')
                and 'tau_d[0]' in lf.sys.input_labels)]
    if len(hits) != 1:
        raise ValueError(f"cannot tell the plant block among "
                         f"{[lf.name for lf in asm.leaves]}; pass plant=")
    return hits[0]


def _model_fn(plant_sys, model):
    if model is not None:
        if not hasattr(model, 'inertia'):
            raise TypeError(f"model must be a manipulator model (with "
                            f"inertia, coriolis, gravity, friction), got "
                            f"{model!r}")
        return lambda t: model
    if hasattr(plant_sys, 'model_at'):
        return plant_sys.model_at
    m = getattr(plant_sys, 'model', None)
    if m is None or not hasattr(m, 'inertia'):
        raise ValueError("the plant block carries no model; pass model=")
    return lambda t: m


def _gains_axis(est_model):
    """(gains, axis of W that indexes the joint)."""
    if hasattr(est_model, 'Df'):
        return np.asarray(est_model.Df, dtype=float), 0      # NFN (n, L, m)
    return np.asarray(est_model.F, dtype=float), 1           # NN (L, n)


@dataclass
class ReferenceWeights:
    """Least-squares reference weights ``W*`` of an estimator.

    Attributes
    ----------
    W_star : ndarray
        Shape of the estimator's weights (``(n, L, m)`` for the NFN,
        ``(L, n)`` for the NN).
    time : ndarray, shape (K,)
        The fit points.
    f : ndarray, shape (K, n)
        ``f(x(t))`` of eq. (16) with the true model.
    residual : ndarray, shape (K, n)
        ``f - f_hat(x; W*)`` on the fit points.
    mu_N : float
        ``max_t ||residual(t)||``: the approximation error on the
        trajectory (the ``mu_N`` of Theorem 2 restricted to it).
    """
    W_star: np.ndarray
    time: np.ndarray
    f: np.ndarray
    residual: np.ndarray
    mu_N: float


def fit_reference_weights(sys, response, times=None, *, estimator=None,
                          plant=None, model=None, params=None, trace=None):
    """Reference weights ``W*``: least squares of ``f(x)`` on the regressor.

    ``f(x(t))`` of eq. (16) (true model: the plant block's, following its
    payload schedule, unless `model` is given) is fitted over the
    trajectory's regressor ``s(x(t))``.  For the NFN, per joint,
    ``p_i = argmin sum_t (f_i - sum_l p_il s_l)^2`` and
    ``W*_il = p_il Xf_i / (Xf_i Xf_i^T)``: of all weights giving the same
    estimate this is the one of least norm, the one in the span the update
    law (24) moves in (weights started at zero stay there), so ``W~``
    measures only what the estimate lacks.  For the one-layer NN,
    ``W*[:, i] = argmin ||Phi W_i - f_i||``.

    Parameters
    ----------
    sys, response, times, params, trace
        As in :func:`block_trajectory`.
    estimator, plant : str or block, optional
        The estimator and plant blocks (found automatically when there is
        one of each).
    model : Manipulator, optional
        The true arm (default the plant block's).

    Returns
    -------
    ReferenceWeights
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    est = _estimator_leaf(asm, estimator)
    if est is None:
        raise ValueError("the system has no NFN/NN estimator block")
    pl = _plant_leaf(asm, plant)
    model_at = _model_fn(pl.sys, model)
    bt = block_trajectory(sys, response, est.name, times, params=params,
                          trace=trace)
    em = est.sys.model
    nx = em.nx
    xin = bt.inputs[:, :nx]
    f = np.array([robot_function(model_at(t), x)
                  for t, x in zip(bt.time, xin)]).reshape(-1, em.n)
    S = em.terms(xin)                                     # (K, L)
    P, *_ = np.linalg.lstsq(S, f, rcond=None)             # (L, n)
    if hasattr(em, 'Df'):
        Xf = np.asarray(em.centres, dtype=float)          # (n, m)
        W = P.T[:, :, None] * Xf[:, None, :] / \
            np.einsum('ik,ik->i', Xf, Xf)[:, None, None]
    else:
        W = P
    W = em.weights(W).copy()
    fhat = np.array([em.output(W, x) for x in xin]).reshape(-1, em.n)
    res = f - fhat
    return ReferenceWeights(W, bt.time, f, res,
                            float(np.sqrt((res ** 2).sum(axis=1)).max()))


@dataclass
class LyapunovMonitor:
    """The Lyapunov function of eq. (25) along a response.

    Attributes
    ----------
    time : ndarray, shape (K,)
    V, V_r, V_w : ndarray, shape (K,)
        ``V = V_r + V_w``, ``V_r = 1/2 r^T M(q) r`` (true M),
        ``V_w = 1/2 sum_i ||W*_i - W_i||^2 / d_fi`` (NN: ``/ F_i``; zero
        without an estimator).
    dV : ndarray, shape (K,)
        Predicted ``dV/dt = r^T (f + tau_d - tau) + sum_i (W_i - W*_i) .
        dW_i/dt / d_fi`` (the first term uses the skew symmetry of
        ``Mdot - 2 Vm``).  With the paper's law (18) and the ideal update
        (24) it equals ``-r^T Kv r + r^T (eps + tau_d + v)``,
        ``eps = f - f_hat(W*)``: compare with ``numpy.gradient(V, time)``.
    r, r_norm : ndarray, shapes (K, n), (K,)
    bound : float or None
        ``(tau_B + mu_N) / lambda_min(Kv)`` (Theorem 2); None without Kv.
    tau_B, mu_N, lambda_min_Kv : float
    W_star : ndarray or None
    reference : ReferenceWeights or None
        The fit, when ``W*`` was fitted here.
    """
    time: np.ndarray
    V: np.ndarray
    V_r: np.ndarray
    V_w: np.ndarray
    dV: np.ndarray
    r: np.ndarray
    r_norm: np.ndarray
    bound: float | None
    tau_B: float
    mu_N: float
    lambda_min_Kv: float | None
    W_star: np.ndarray | None
    reference: ReferenceWeights | None = None
    name: str = ''

    def plot(self, **kwargs):
        """:func:`plot_lyapunov` of this monitor."""
        return plot_lyapunov(self, **kwargs)

    def time_above_bound(self):
        """Fraction of the time points with ``||r|| > bound``."""
        if self.bound is None:
            return None
        return float(np.mean(self.r_norm > self.bound))


def _find_Kv(asm):
    hits = [lf for lf in asm.leaves if hasattr(lf.sys, 'Kv')
            and 'fhat[0]' in lf.sys.input_labels]
    if len(hits) == 1:
        return np.asarray(hits[0].sys.Kv, dtype=float)
    return None


def lyapunov_monitor(sys, response, W_star=None, *, times=None,
                     estimator=None, plant=None, model=None, Kv=None,
                     tau_B=None, mu_N=None, params=None, trace=None):
    """Lyapunov function (25), its terms and Theorem 2's bound along a run.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        The loop the response is a run of (with a plant block and, for the
        weight term, an NFN or NN estimator).
    response : control.TimeResponseData
    W_star : array_like or ReferenceWeights, optional
        Reference weights (estimator's shape, or flat).  Default: the fit
        of :func:`fit_reference_weights` on the same response.
    times : array_like, optional
        Default all the response's time points.
    estimator, plant : str or block, optional
        Found automatically when unique.
    model : Manipulator, optional
        The true arm (default the plant block's, with its schedule).
    Kv : float or (n, n) array, optional
        The outer gain of eq. (18); default the torque-sum block's.
    tau_B : float, optional
        Disturbance bound; default ``max_t ||tau_d(t)||`` on the run (the
        plant's ``tau_d`` inputs).
    mu_N : float, optional
        Approximation-error bound; default the fit's ``mu_N`` (max residual
        norm on the trajectory) when ``W*`` is fitted or given as
        ReferenceWeights, else 0.

    Returns
    -------
    LyapunovMonitor

    Notes
    -----
    Theorem 2 bounds ``||r||`` ultimately by ``(tau_B + mu_N) /
    lambda_min(Kv)``; here ``mu_N`` is the approximation error on the
    trajectory actually run (a lower estimate of the theorem's sup over a
    compact set), so the bound printed is the tightest the theorem allows
    for this run.
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    pl = _plant_leaf(asm, plant)
    est = _estimator_leaf(asm, estimator)
    model_at = _model_fn(pl.sys, model)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    asm.update_params(params)
    n = model_at(times[0]).n
    ref = None
    if est is not None:
        em = est.sys.model
        if W_star is None:
            ref = fit_reference_weights(sys, response, times,
                                        estimator=est.name, plant=pl.name,
                                        model=model, params=params,
                                        trace=trace)
            W_star = ref.W_star
        elif isinstance(W_star, ReferenceWeights):
            ref = W_star
            W_star = ref.W_star
        Ws = em.weights(W_star)
        gains, axis = _gains_axis(em)
    K = times.size
    V_r, V_w, dV = np.empty(K), np.zeros(K), np.empty(K)
    r_all = np.empty((K, n))
    taud_norm = np.empty(K)
    pin = pl.sys.input_labels
    i_tau = [pin.index(f'tau[{i}]') for i in range(n)]
    i_taud = [pin.index(f'tau_d[{i}]') for i in range(n)]
    for k in range(K):
        t, x, u = times[k], Xs[k], Us[k]
        U, Y = asm.signals(t, x, u)
        up = U[pl.us]
        xp = x[pl.xs]
        q = xp[:n]
        m = model_at(t)
        err = _find_error_signals(asm, U, Y)
        if err is None:
            raise ValueError("the system has no block with output r[i] "
                             "(the filtered error)")
        r, xreg = err
        r_all[k] = r
        V_r[k] = 0.5 * r @ m.inertia(q) @ r
        f = robot_function(m, xreg)
        tau, taud = up[i_tau], up[i_taud]
        taud_norm[k] = np.linalg.norm(taud)
        dV[k] = r @ (f + taud - tau)
        if est is not None:
            W = em.weights(x[est.xs])
            Wt = W - Ws
            dW = em.weights(np.asarray(est.sys._rhs(t, x[est.xs], U[est.us])))
            sq = np.sum(Wt * Wt, axis=tuple(a for a in range(W.ndim)
                                             if a != axis))
            V_w[k] = 0.5 * float(np.sum(sq / gains))
            dV[k] += float(np.sum(np.sum(Wt * dW, axis=tuple(
                a for a in range(W.ndim) if a != axis)) / gains))
    if Kv is None:
        Kv = _find_Kv(asm)
    lam = None
    if Kv is not None:
        Kv = np.asarray(Kv, dtype=float)
        Kv = Kv * np.eye(n) if Kv.ndim == 0 else (
            np.diag(Kv) if Kv.ndim == 1 else Kv)
        lam = float(np.linalg.eigvalsh(0.5 * (Kv + Kv.T)).min())
    tau_B = float(taud_norm.max()) if tau_B is None else float(tau_B)
    if mu_N is None:
        mu_N = ref.mu_N if ref is not None else 0.0
    mu_N = float(mu_N)
    bound = None if lam is None or lam <= 0 else (tau_B + mu_N) / lam
    rn = np.sqrt((r_all ** 2).sum(axis=1))
    return LyapunovMonitor(times, V_r + V_w, V_r, V_w, dV, r_all, rn, bound,
                           tau_B, mu_N, lam,
                           None if est is None else Ws.copy(), ref,
                           str(sys.name))


def _find_error_signals(asm, U, Y):
    """(r, x) from the leaf that outputs r[i] (and x[k])."""
    for lf in asm.leaves:
        labels = lf.sys.output_labels
        if 'r[0]' in labels and 'x[0]' in labels:
            n = sum(1 for s in labels if s.startswith('r['))
            y = Y[lf.ys]
            ir = [labels.index(f'r[{i}]') for i in range(n)]
            ix = [labels.index(f'x[{k}]') for k in range(5 * n)]
            return y[ir], y[ix]
    return None


def plot_lyapunov(mon, *, axes=None, title=None):
    """Plot ``V(t)`` with its terms, and ``||r(t)||`` against the bound.

    Parameters
    ----------
    mon : LyapunovMonitor
    axes : sequence of two matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    else:
        fig = axes[0].figure
    a0, a1 = axes[0], axes[1]
    tiny = 1e-300
    a0.semilogy(mon.time, np.maximum(mon.V, tiny), 'k', lw=1.4, label='V')
    a0.semilogy(mon.time, np.maximum(mon.V_r, tiny), 'tab:blue', lw=1,
                label=r'$\frac{1}{2} r^T M(q) r$')
    if np.any(mon.V_w > 0):
        a0.semilogy(mon.time, np.maximum(mon.V_w, tiny), 'tab:orange', lw=1,
                    label=r'$\frac{1}{2}\sum_i \|\tilde W_i\|^2/d_{fi}$')
    a0.set_ylabel('V (J)')
    a0.legend(loc='best', fontsize=8)
    a0.grid(True, which='both', alpha=0.3)
    a1.semilogy(mon.time, np.maximum(mon.r_norm, tiny), 'tab:blue', lw=1,
                label='||r(t)||')
    if mon.bound is not None:
        a1.axhline(mon.bound, color='tab:red', ls='--', lw=1.2,
                   label=f'Theorem 2 bound (tau_B + mu_N)/lambda_min(Kv) '
                         f'= {mon.bound:.3g}')
    a1.set_xlabel('t (s)')
    a1.set_ylabel('||r|| (rad/s)')
    a1.legend(loc='best', fontsize=8)
    a1.grid(True, which='both', alpha=0.3)
    fig.suptitle(title or f'Lyapunov monitor (eq. 25) of {mon.name}',
                 fontsize=10)
    fig.tight_layout()
    return fig
