"""One graph of a loop: flatten nested interconnects into their leaf blocks,
combine feedthrough, order the blocks and map the signals.

Every consumer that needs the structure of a loop -- the scheduled and
compiled backends, :func:`nfblocks.linearize_along` and
:func:`nfblocks.cosimulate` -- uses this module, so a loop is read one way
everywhere.

Flattening
----------
An interconnect (nested ones included) becomes its leaves, in the order of
the interconnect's state (input, output) stacking, and four linear maps
(:class:`Flat`)::

    U = A Y + B u,      y = Cy Y + Dy u

where ``Y`` stacks the leaves' outputs, ``U`` their inputs, ``u`` the
system's inputs and ``y`` its outputs.  Signal gains, summing junctions and
nested interconnects are folded into these maps.

Feedthrough
-----------
Which outputs of a leaf depend *directly* on which of its inputs:

=======================================  =====================================
leaf                                     feedthrough used
=======================================  =====================================
:class:`nfblocks.Block`                  its declaration
`control.StateSpace` (and transfer       exact, from ``D != 0``
functions, converted by interconnect)
`NonlinearIOSystem` with ``outfcn=None`` none (outputs are states)
no inputs or no outputs                  none
anything else                            ``sys.feedthrough`` if set by
                                         :func:`declare_feedthrough`, else
                                         **full** (conservative)
=======================================  =====================================

A cycle of signals that runs only through feedthrough entries is an
algebraic loop; :meth:`Graph.cycle_message` names the blocks on it.
"""

from __future__ import annotations

import numpy as np

from control.nlsys import InterconnectedSystem, NonlinearIOSystem
from control.statesp import StateSpace

from ..blocks._block import Block, _check_feedthrough

__all__ = ['AlgebraicLoopWarning', 'Flat', 'Graph', 'build',
           'declare_feedthrough',
           'feedthrough_matrix', 'flatten', 'unwrap', 'register_wrapper']

_WRAPPERS = []


def register_wrapper(cls):
    """Declare a class whose instances wrap an interconnect in ``.system``
    (the scheduled backend's compiled systems), so the graph reads the
    interconnect itself."""
    _WRAPPERS.append(cls)
    return cls


def unwrap(sys):
    """The interconnect a registered wrapper stands for, else ``sys``."""
    while _WRAPPERS and isinstance(sys, tuple(_WRAPPERS)):
        sys = sys.system
    return sys


class AlgebraicLoopWarning(UserWarning):
    """A loop runs through direct feedthrough only: no explicit schedule."""


class _AlgebraicLoop(Exception):
    """Internal: raised while compiling when no schedule exists."""


# ---------------------------------------------------------------------------
# Feedthrough of a single block
# ---------------------------------------------------------------------------

def _standard_fcn_block(sys):
    """True when python-control evaluates ``sys`` through updfcn/outfcn."""
    cls = type(sys)
    return (cls._rhs is NonlinearIOSystem._rhs
            and cls._out is NonlinearIOSystem._out
            and cls._update_params is NonlinearIOSystem._update_params)


def _expandable(sys):
    """True for an interconnect whose evaluation python-control defines."""
    cls = type(sys)
    return (isinstance(sys, InterconnectedSystem)
            and cls._rhs is InterconnectedSystem._rhs
            and cls._out is InterconnectedSystem._out
            and cls._compute_static_io is InterconnectedSystem._compute_static_io
            and cls._update_params is InterconnectedSystem._update_params)


def _check_feedthrough_value(value, sys):
    return _check_feedthrough(value, sys.noutputs, sys.ninputs, sys.name)


def feedthrough_matrix(sys):
    """Which outputs of `sys` may depend directly on which of its inputs.

    Parameters
    ----------
    sys : NonlinearIOSystem
        A block, or an interconnect (then the answer is the feedthrough of
        the whole interconnect from its inputs to its outputs, through its
        internal signals).

    Returns
    -------
    ndarray of bool, shape (noutputs, ninputs)
        The rule of the module docstring; for an interconnect, True where
        some chain of direct dependencies links the input to the output.

    Raises
    ------
    ValueError
        If a block's ``feedthrough`` attribute has the wrong form.
    """
    sys = unwrap(sys)
    if _expandable(sys):
        flat = _flatten(sys, ())
        graph = _Graph(flat)
        return graph.system_feedthrough()
    shape = (sys.noutputs, sys.ninputs)
    if sys.noutputs == 0 or sys.ninputs == 0:
        return np.zeros(shape, dtype=bool)
    if isinstance(sys, Block):
        return sys.feedthrough.copy()
    if _standard_fcn_block(sys) and sys.outfcn is None:
        return np.zeros(shape, dtype=bool)
    if isinstance(sys, StateSpace) and _standard_fcn_block(sys):
        return np.asarray(sys.D != 0).reshape(shape)
    value = getattr(sys, 'feedthrough', None)
    if value is None:
        return np.ones(shape, dtype=bool)
    return _check_feedthrough_value(value, sys)


def declare_feedthrough(sys, feedthrough):
    """Declare which outputs of block `sys` depend directly on its inputs.

    Parameters
    ----------
    sys : NonlinearIOSystem
        The block; its ``feedthrough`` attribute is set.
    feedthrough : bool or array_like of bool, shape (noutputs, ninputs)
        True/False for all entries, or entry [i, j] True when output i may
        depend directly on input j (the rule in the module docstring).

    Returns
    -------
    sys
        The same block, for chaining.

    Raises
    ------
    TypeError
        If `sys` is not a `NonlinearIOSystem`.
    ValueError
        If `feedthrough` has the wrong shape or type.
    """
    if not isinstance(sys, NonlinearIOSystem):
        raise TypeError(f"sys must be a NonlinearIOSystem, got {type(sys)!r}")
    sys.feedthrough = _check_feedthrough_value(feedthrough, sys)
    return sys


# ---------------------------------------------------------------------------
# Flattening: leaf inputs and system outputs as linear maps of leaf outputs
# and system inputs
# ---------------------------------------------------------------------------

class _Flat:
    """U_L = A Y_L + B u ;  y = Cy Y_L + Dy u  (leaves in state order)."""

    def __init__(self, leaves, A, B, Cy, Dy):
        self.leaves, self.A, self.B, self.Cy, self.Dy = leaves, A, B, Cy, Dy


def _blockdiag(mats, shape):
    out = np.zeros(shape)
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r += m.shape[0]
        c += m.shape[1]
    return out


def _find_cycle(adj_bool):
    """A cycle (list of node indices) in a boolean adjacency, else None.

    ``adj_bool[i, j]`` True means node i depends on node j.
    """
    n = adj_bool.shape[0]
    succ = [np.flatnonzero(adj_bool[i]).tolist() for i in range(n)]
    state = [0] * n          # 0 new, 1 on stack, 2 done
    for root in range(n):
        if state[root]:
            continue
        stack = [(root, iter(succ[root]))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            for nxt in it:
                if state[nxt] == 1:
                    return path[path.index(nxt):] + [nxt]
                if state[nxt] == 0:
                    state[nxt] = 1
                    stack.append((nxt, iter(succ[nxt])))
                    path.append(nxt)
                    break
            else:
                state[node] = 2
                stack.pop()
                path.pop()
    return None


def _flatten(sys, path):
    """Flatten `sys` into its leaf blocks (recursively through interconnects).

    Returns a `_Flat` whose leaves are ``(block, dotted_name)`` in the order
    of the interconnect's state (and input, output) stacking.
    """
    sys = unwrap(sys)
    if not _expandable(sys):
        ni, no = sys.ninputs, sys.noutputs
        name = '.'.join(path) if path else str(sys.name)
        return _Flat([(sys, name)], np.zeros((ni, no)), np.eye(ni),
                     np.eye(no), np.zeros((no, ni)))

    names = {idx: nm for nm, idx in sys.syslist_index.items()}
    parts = [_flatten(sub, path + (str(names.get(i, sub.name)),))
             for i, sub in enumerate(sys.syslist)]
    nin_sub = sum(s.ninputs for s in sys.syslist)
    nout_sub = sum(s.noutputs for s in sys.syslist)
    Cs = np.asarray(sys.connect_map, dtype=float)
    Is = np.asarray(sys.input_map, dtype=float)
    Os = np.asarray(sys.output_map, dtype=float)
    if (Cs.shape != (nin_sub, nout_sub)
            or Is.shape != (nin_sub, sys.ninputs)
            or Os.shape != (sys.noutputs, nout_sub + nin_sub)):
        raise _AlgebraicLoop(
            f"connection maps of {sys.name!r} have unexpected shapes "
            f"{Cs.shape}, {Is.shape}, {Os.shape}")

    leaves = [leaf for p in parts for leaf in p.leaves]
    NY = sum(p.A.shape[1] for p in parts)
    NU = sum(p.A.shape[0] for p in parts)
    P = _blockdiag([p.Cy for p in parts], (nout_sub, NY))
    Q = _blockdiag([p.Dy for p in parts], (nout_sub, nin_sub))
    Ad = _blockdiag([p.A for p in parts], (NU, NY))
    Bd = _blockdiag([p.B for p in parts], (NU, nin_sub))

    # ulist = Cs (P Y + Q ulist) + Is u  ->  (I - K) ulist = Cs P Y + Is u
    R = np.eye(nin_sub)
    if Q.any():
        Kb = ((Cs != 0).astype(np.int64) @ (Q != 0).astype(np.int64)) > 0
        cycle = _find_cycle(Kb)
        if cycle is not None:
            raise _AlgebraicLoop(
                f"signals of {sys.name!r} pass straight through nested "
                f"interconnects in a loop")
        K = Cs @ Q
        power = K.copy()
        while power.any():           # K is nilpotent: finite Neumann series
            R = R + power
            power = power @ K
    Wy = R @ (Cs @ P)
    Wu = R @ Is
    A = Ad + Bd @ Wy
    B = Bd @ Wu
    Oy, Ou = Os[:, :nout_sub], Os[:, nout_sub:]
    OQ = Oy @ Q + Ou
    Cy = Oy @ P + OQ @ Wy
    Dy = OQ @ Wu
    return _Flat(leaves, A, B, Cy, Dy)


# ---------------------------------------------------------------------------
# Dependency graph and schedule
# ---------------------------------------------------------------------------

class _Leaf:
    __slots__ = ('sys', 'name', 'index', 'nx', 'ni', 'no', 'xs', 'ui', 'yo',
                 'ft', 'kind')


class _Graph:
    """Leaf offsets and the output-to-output direct dependency graph."""

    def __init__(self, flat):
        self.flat = flat
        self.leaves = []
        xs = ui = yo = 0
        for index, (blk, name) in enumerate(flat.leaves):
            leaf = _Leaf()
            leaf.sys, leaf.name, leaf.index = blk, name, index
            leaf.nx, leaf.ni, leaf.no = blk.nstates, blk.ninputs, blk.noutputs
            leaf.xs, leaf.ui, leaf.yo = xs, ui, yo
            leaf.ft = feedthrough_matrix(blk)
            if isinstance(blk, Block):
                leaf.kind = 'block'
            elif _standard_fcn_block(blk):
                leaf.kind = 'stateout' if blk.outfcn is None else 'fcn'
                if leaf.kind == 'stateout' and leaf.no > leaf.nx:
                    leaf.kind = 'method'
            else:
                leaf.kind = 'method'
            xs += leaf.nx
            ui += leaf.ni
            yo += leaf.no
            self.leaves.append(leaf)
        self.NX, self.NUL, self.NY = xs, ui, yo
        self.NU = flat.B.shape[1]
        self.out_leaf = np.zeros(self.NY, dtype=np.int64)
        for leaf in self.leaves:
            self.out_leaf[leaf.yo:leaf.yo + leaf.no] = leaf.index
        FT = _blockdiag([lf.ft.astype(float) for lf in self.leaves],
                        (self.NY, self.NUL)) > 0
        self.Anz = flat.A != 0
        # dep[o, k]: output o depends directly on output k
        self.dep = (FT.astype(np.int64) @ self.Anz.astype(np.int64)) > 0
        self.FT = FT

    def cycle_message(self):
        cycle = _find_cycle(self.dep)
        if cycle is None:
            return None
        names = []
        for o in reversed(cycle):        # in signal-flow order
            nm = self.leaves[self.out_leaf[o]].name
            if not names or names[-1] != nm:
                names.append(nm)
        return ' -> '.join(names)

    def closure(self, seed):
        need = np.array(seed, dtype=bool)
        frontier = need.copy()
        while frontier.any():
            new = self.dep[frontier].any(axis=0) & ~need
            need |= new
            frontier = new
        return need

    def system_feedthrough(self):
        # system output i <- leaf outputs (Cy) <- ... <- leaf inputs <- u (B)
        NY = self.NY
        reach = np.eye(NY, dtype=bool)     # reach[o, k]: o depends on k
        step = self.dep
        for _ in range(NY):
            nxt = reach | ((reach.astype(np.int64)
                            @ step.astype(np.int64)) > 0)
            if (nxt == reach).all():
                break
            reach = nxt
        out_from_u = (self.FT.astype(np.int64)
                      @ (self.flat.B != 0).astype(np.int64)) > 0  # NY x NU
        y_from_leaf = (((self.flat.Cy != 0).astype(np.int64)
                        @ reach.astype(np.int64)) > 0)
        return ((y_from_leaf.astype(np.int64)
                 @ out_from_u.astype(np.int64)) > 0) | (self.flat.Dy != 0)

    def schedules(self):
        """``(rhs_steps, updates, out_steps)``: the output evaluations the
        right-hand side needs (those feeding a stateful leaf), the stateful
        leaves to update, and the output evaluations the system outputs
        need; every backend evaluates a loop in this order."""
        stateful = [lf for lf in self.leaves if lf.nx > 0]
        seed = np.zeros(self.NY, dtype=bool)
        for lf in stateful:
            if lf.ni:
                seed |= self.Anz[lf.ui:lf.ui + lf.ni].any(axis=0)
        rhs_steps = self.schedule(self.closure(seed))
        out_steps = self.schedule(self.closure((self.flat.Cy != 0).any(
            axis=0)))
        return rhs_steps, [lf.index for lf in stateful], out_steps

    @property
    def gather_map(self):
        """``G`` (NUL, NY + NU): the leaf inputs as a map of ``[Y, u]``."""
        G = getattr(self, '_gather_map', None)
        if G is None:
            G = np.zeros((self.NUL, self.NY + self.NU))
            G[:, :self.NY] = self.flat.A
            G[:, self.NY:] = self.flat.B
            self._gather_map = G
        return G

    def direct_input(self, leaf):
        """Where ``leaf``'s inputs stand as one run of ``[Y, u]`` with unit
        gains, so a backend can pass that run instead of gathering:
        ``('Y', lo)`` (not overlapping the leaf's own outputs) or
        ``('u', lo)``; None when they must be gathered."""
        rows = self.gather_map[leaf.ui:leaf.ui + leaf.ni]
        if not leaf.ni or not ((rows != 0).sum(axis=1) == 1).all():
            return None
        idx = np.array([np.flatnonzero(r)[0] for r in rows])
        if not ((rows[np.arange(leaf.ni), idx] == 1.0).all()
                and (np.diff(idx) == 1).all()):
            return None
        lo, hi = int(idx[0]), int(idx[-1]) + 1
        if hi <= self.NY and (hi <= leaf.yo or lo >= leaf.yo + leaf.no):
            return 'Y', lo
        if lo >= self.NY:
            return 'u', lo - self.NY
        return None

    def walk(self, steps):
        """The output steps of a schedule as ``(leaf index, gather,
        final)``: ``final`` when the leaf gathers inputs whose sources are
        all final at this step (a leaf whose inputs were final at its last
        output step reuses them for its update), tracking which outputs
        are final as the steps go."""
        valid = np.zeros(self.NY, dtype=bool)
        dep_i = self.dep.astype(np.int64)
        G = self.gather_map
        for b, gather in steps:
            leaf = self.leaves[b]
            rows = G[leaf.ui:leaf.ui + leaf.ni, :self.NY]
            final = bool(gather and valid[(rows != 0).any(axis=0)].all())
            yield b, gather, final
            blocked = (dep_i @ (~valid).astype(np.int64)) > 0
            sl = slice(leaf.yo, leaf.yo + leaf.no)
            valid[sl] |= ~blocked[sl]

    def schedule(self, needed):
        """Ordered output evaluations (leaf index, gather inputs?) for
        computing all `needed` outputs, each leaf evaluated as few times as
        possible."""
        valid = np.zeros(self.NY, dtype=bool)
        steps = []
        dep_i = self.dep.astype(np.int64)
        while True:
            todo = needed & ~valid
            if not todo.any():
                return steps
            blocked = (dep_i @ (~valid).astype(np.int64)) > 0
            computable = ~valid & ~blocked
            chosen = []
            for leaf in self.leaves:
                sl = slice(leaf.yo, leaf.yo + leaf.no)
                t = todo[sl]
                if t.any() and (computable[sl] | ~t).all():
                    chosen.append(leaf)
            if not chosen:                   # partial feedthrough: evaluate
                for leaf in self.leaves:     # blocks that can make progress
                    sl = slice(leaf.yo, leaf.yo + leaf.no)
                    if (todo[sl] & computable[sl]).any():
                        chosen.append(leaf)
            if not chosen:
                raise _AlgebraicLoop(self.cycle_message() or 'unknown loop')
            for leaf in chosen:
                sl = slice(leaf.yo, leaf.yo + leaf.no)
                steps.append((leaf.index, bool(leaf.ft.any())))
                valid[sl] |= computable[sl]


Flat = _Flat
Graph = _Graph
AlgebraicLoop = _AlgebraicLoop


def flatten(sys):
    """:class:`Flat` of ``sys``: its leaves ``[(block, dotted name)]`` and
    the maps ``U = A Y + B u``, ``y = Cy Y + Dy u``.

    Raises :class:`AlgebraicLoop` when signals pass straight through nested
    interconnects in a cycle.
    """
    return _flatten(unwrap(sys), ())


def build(sys):
    """:class:`Graph` of ``sys`` (leaves with their offsets and
    feedthrough, and the direct dependencies between leaf outputs)."""
    return _Graph(flatten(sys))
