"""Which backend runs a loop: ``backend='auto'`` and the others, each
built once per loop object and kept on it.

:func:`_select_backend` picks the backend :func:`nfblocks.simulate` runs
(the compiled one when every block compiles, else the scheduled one, or
python-control's evaluation through an algebraic loop), saying once per
loop and reason why it could not compile (:class:`BackendNotice`);
:func:`_cached_backend` builds each backend once and keeps it on the loop
(``sys.__dict__['_nfblocks_backends']``, with the loop's
:class:`~nfblocks.engine.hybrid.Hybrid`, :func:`_hybrid_of`).
"""

from __future__ import annotations

import warnings

import numpy as np
import control as ct

from . import graph as _graph
from . import hybrid as _hybrid
from ._declared import ParamCollisionWarning, param_collisions
from ._python_backends import _DiscreteBackend, _SolveIvpBackend
from ..blocks._block import Block, leaves


class BackendNotice(UserWarning):
    """``backend='auto'`` could not use the fastest backend (the message
    says which block kept it from compiling)."""


def _python_control_backend(sys):
    def update(params):
        sys._update_params(params)
    return _SolveIvpBackend('python-control', sys, sys._rhs, sys._out,
                            update)


def _scheduled_backend(sys):
    from .scheduled import FastSystem, compile_interconnect
    fs = sys if isinstance(sys, FastSystem) else \
        compile_interconnect(sys, warn=False)
    if fs is None:
        return None
    return _SolveIvpBackend('scheduled', _graph.unwrap(sys), fs.fast_rhs,
                            fs.fast_out, fs._update_params)


def _compiled_backend(sys, inline=False):
    """A compiled backend (the plan driver, or with ``inline`` one
    generated module per loop), or the reason there is none (a str)."""
    try:
        from .compiled import CompiledBackend, NotCompilable
        from .plan import PlanBackend
    except ImportError as exc:                    # pragma: no cover
        return f'the compiled backend is unavailable ({exc})'
    try:
        if inline:
            return CompiledBackend(_graph.unwrap(sys))
        return PlanBackend(_graph.unwrap(sys))
    except NotCompilable as exc:
        return str(exc)


_BACKEND_CACHE_ATTR = '_nfblocks_backends'


def _cached_backend(sys, name):
    """Backends are built once per loop object and reused across runs."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if name not in cache:
        if name == 'compiled':
            cache[name] = _compiled_backend(sys)
        elif name == 'compiled-inline':
            cache[name] = _compiled_backend(sys, inline=True)
        elif name == 'scheduled':
            cache[name] = _scheduled_backend(sys)
        else:
            cache[name] = _python_control_backend(sys)
    return cache[name]


def _notice(sys, reason, stacklevel=4):
    """A :class:`BackendNotice`, once per loop and reason, and only for a
    loop with at least one :class:`~nfblocks.Block` (a loop of
    python-control systems alone runs where it runs best, without one)."""
    said = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {}).setdefault(
        'notices', set())
    if reason not in said and any(isinstance(leaf, Block)
                                  for leaf in leaves(sys)):
        said.add(reason)
        warnings.warn(f"nfblocks.simulate: {reason} (said once per loop; "
                      f"pass backend= to choose one and silence this)",
                      BackendNotice, stacklevel=stacklevel)


def _select_backend(sys, backend):
    """The backend that runs ``sys``: ``backend`` (one of
    :data:`BACKENDS`, ``'discrete'``: python-control's stepping of a
    discrete-time system, or ``'auto-scheduled'``: ``'auto'`` where it
    cannot be compiled, the scheduled backend or, through an algebraic
    loop, python-control's), built once per loop object."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if 'checked' not in cache:
        _check_sizes(sys)
        cache['checked'] = True
        for key, names in param_collisions(sys).items():
            warnings.warn(
                f"nfblocks.simulate: blocks {names} of {sys.name!r} declare "
                f"the param {key!r} with different defaults; python-control "
                f"gives every block one params dict, so they all see one "
                f"value unless each is given its own as "
                f"params={{'{names[0]}.{key}': ...}}",
                ParamCollisionWarning, stacklevel=3)
    if backend == 'discrete':
        if backend not in cache:
            cache[backend] = _DiscreteBackend(sys)
        return cache[backend]
    if backend == 'python-control' or not isinstance(
            _graph.unwrap(sys), ct.InterconnectedSystem) and \
            not isinstance(sys, ct.NonlinearIOSystem):
        return _cached_backend(sys, 'python-control')
    auto = backend in ('auto', 'auto-scheduled')
    if backend == 'auto-scheduled' or backend == 'auto' and not all(
            leaf.compilable for leaf in leaves(sys) if isinstance(leaf, Block)):
        backend = 'scheduled'          # by the block's own declaration
    if backend in ('auto', 'compiled', 'compiled-inline'):
        be = _cached_backend(sys, 'compiled' if backend == 'auto'
                             else backend)
        if not isinstance(be, str):
            return be
        if backend != 'auto':
            raise ValueError(f"backend={backend!r}: {be}")
        _notice(sys, f"{be}; running on the scheduled backend")
    be = _cached_backend(sys, 'scheduled')
    if be is None:
        if not auto:
            raise ValueError(
                "backend='scheduled': the loop has an algebraic loop (a "
                "cycle through direct feedthrough); use "
                "backend='python-control'")
        _notice(sys, "the loop has an algebraic loop; running on "
                "python-control's evaluation")
        be = _cached_backend(sys, 'python-control')
    return be


def _check_sizes(sys):
    """python-control's check that a system's functions return as many
    values as it declares, for every leaf that is not a
    :class:`~nfblocks.Block` or a ``StateSpace`` (a Block's kernels write
    into arrays of the declared sizes): each is probed once, at t = 0 with
    zero states and inputs and its default params; a function that raises
    there is left to the run to report."""
    for leaf in leaves(sys):
        if isinstance(leaf, (Block, ct.StateSpace)) or not isinstance(
                leaf, ct.NonlinearIOSystem):
            continue
        x0, u0 = np.zeros(leaf.nstates), np.zeros(leaf.ninputs)
        probes = [('outputs', 'output', leaf._out, leaf.noutputs)]
        if leaf.nstates and leaf.updfcn is not None:
            probes.append(('states', 'update', leaf._rhs, leaf.nstates))
        for what, kind, fn, n in probes:
            try:
                with np.errstate(all='ignore'), warnings.catch_warnings():
                    warnings.simplefilter('ignore')
                    got = np.size(fn(0.0, x0, u0))
            except Exception:                       # noqa: BLE001
                continue
            if got != n:
                raise RuntimeError(
                    f"inconsistent size of {what}: system {leaf.name!r} "
                    f"declares {n} {what}, its {kind} function returned "
                    f"{got} value{'s' if got != 1 else ''}")


def _compiled_method(method):
    """Whether the compiled backends integrate with ``method``."""
    try:
        from .compiled import METHODS
    except ImportError:                           # pragma: no cover
        return False
    return isinstance(method, str) and method in METHODS


def _hybrid_of(sys):
    """The loop's :class:`~nfblocks.engine.hybrid.Hybrid` (kept on it), or
    None when no block declares events."""
    cache = sys.__dict__.setdefault(_BACKEND_CACHE_ATTR, {})
    if 'hybrid' not in cache:
        cache['hybrid'] = _hybrid.Hybrid.of(sys)
    return cache['hybrid']
