"""Pickling of python-control interconnects.

:func:`control.interconnect` stores two local closures on the system it
builds (its update and output functions), so a loop cannot be pickled as
python-control leaves it, which rules out process pools and Dask.  Loading
nfblocks registers a reducer (:mod:`copyreg`) for
:class:`control.InterconnectedSystem` and
:class:`control.LinearICSystem` that drops the two closures (and the
backends nfblocks caches on a loop) and rebuilds them on load; the blocks
themselves pickle as usual (every :class:`nfblocks.Block` does).
"""

from __future__ import annotations

import copyreg

from control.nlsys import InterconnectedSystem

try:
    from control.statesp import LinearICSystem
except ImportError:                                   # pragma: no cover
    LinearICSystem = None

_DROP = ('updfcn', 'outfcn', '_nfblocks_backends')


def _rebuild(cls, state):
    obj = cls.__new__(cls)
    obj.__dict__.update(state)

    def updfcn(t, x, u, params):
        obj._update_params(params)
        return obj._rhs(t, x, u)

    def outfcn(t, x, u, params):
        obj._update_params(params)
        return obj._out(t, x, u)
    obj.updfcn, obj.outfcn = updfcn, outfcn
    return obj


def _reduce(sys):
    state = {k: v for k, v in sys.__dict__.items() if k not in _DROP}
    return (_rebuild, (type(sys), state))


def register():
    """Register the reducer (idempotent; done when nfblocks is imported)."""
    copyreg.pickle(InterconnectedSystem, _reduce)
    if LinearICSystem is not None:
        copyreg.pickle(LinearICSystem, _reduce)


register()
