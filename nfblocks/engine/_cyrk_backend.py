"""What the two compiled backends share: CyRK, the head of the ``args``
vector, and the integration loop.

``backend='compiled'`` (the plan driver, :mod:`nfblocks.engine.plan`) and
``backend='compiled-inline'`` (one generated module per loop,
:mod:`nfblocks.engine.compiled`) both lay a loop out in one float64
``args`` vector whose first slots are the evaluation counter, ``tcap``, the
length of the input grid and a kernel's error flag and time, and hand CyRK
the address of a right-hand side with CyRK's diffeq signature.  This
module holds what they share: CyRK's ctypes C API (:func:`_cyrk`) and the
methods it integrates (:data:`METHODS`), :class:`NotCompilable`, the input
grid and the per-leaf params both pack into ``args`` (:func:`input_grid`,
:func:`_leaf_params`), and :class:`CyRKBackend`, the integration in slices
of CyRK calls with the limits of :func:`nfblocks.simulate` checked between
them.  :mod:`nfblocks.engine.compiled` exports its public names.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from . import graph as _graph
from .limits import _Stopped, _check_budget, _check_failure, _check_state
from .._sigint import sigint_held

#: Integration methods of :meth:`CyRKBackend.integrate` (CyRK's).
METHODS = ('RK23', 'RK45', 'DOP853', 'Radau', 'BDF', 'LSODA')

# the slots of ``args`` both compiled backends start with
_NFEV, _TCAP, _NT, _ERR, _ERRT = 0, 1, 2, 3, 4

#: Steps per CyRK call of :meth:`CyRKBackend.integrate`: between calls
#: the limits of :func:`nfblocks.simulate` are checked and Ctrl-C is seen.
SLICE_STEPS = 10000
#: Steps per CyRK call when the run has a wall-clock limit (checked between
#: calls).
DEADLINE_STEPS = 1000
#: Right-hand-side evaluations per step of the explicit methods, for
#: slicing a run with ``max_nfev`` so that it stops within one step of it.
_EVALS_PER_STEP = {'RK23': 3, 'RK45': 6, 'DOP853': 12}
_MAX_STEPS = -52                   # CyRK: MAX_STEPS_USER_EXCEEDED
_RAISED = -1000                    # ours: a block raised in the rhs


class NotCompilable(Exception):
    """The loop cannot be compiled (the message names the block and why)."""


_CYRK = []


def _cyrk():
    """CyRK's ctypes C API (``CyRK.nb.numba_solver``), or None."""
    if not _CYRK:
        try:
            from CyRK.nb import numba_solver
            from CyRK.cy.pyhelpers import find_ode_method_int
            from CyRK.cy.common import MAX_SIZE
        except ImportError:                # pragma: no cover - no CyRK
            _CYRK.append(None)
        else:
            _CYRK.append((numba_solver, find_ode_method_int, float(MAX_SIZE)))
    return _CYRK[0]


def input_grid(tgrid, U, ninputs):
    """``(tgrid (nt,), U (ninputs, nt))`` checked, as the compiled backends
    store them (a constant input held as one point, exactly)."""
    if tgrid is None:
        tgrid = np.zeros(1)
    tgrid = np.asarray(tgrid, dtype=float).reshape(-1)
    nt = tgrid.size
    if not ninputs:
        return tgrid, None
    if U is None:
        U = np.zeros((ninputs, nt))
    U = np.asarray(U, dtype=float)
    if U.ndim == 1 and ninputs == 1:
        U = U.reshape(1, -1)
    if U.shape != (ninputs, nt) or nt < 1:
        raise ValueError(
            f"U must have shape (ninputs, len(tgrid)) = "
            f"({ninputs}, {nt}), got {np.shape(U)}")
    if not np.any(np.diff(U, axis=1)):   # constant: held exactly
        tgrid, U = tgrid[:1], U[:, :1]
    return tgrid, U


def _leaf_params(sys_, params, out):
    """Each leaf's merged params dict, as python-control merges them
    (``InterconnectedSystem._update_params``), in flattening order."""
    base = getattr(sys_, '_base_params', None)      # a scheduled wrapper
    if base:
        merged = dict(base)
        merged.update(params or {})
        params = merged
    sys_ = _graph.unwrap(sys_)
    if _graph._expandable(sys_):
        for sub in sys_.syslist:
            local = dict(sub.params)
            local.update(sys_.params)
            if params:
                local.update(params)
            _leaf_params(sub, local, out)
        return out
    local = dict(sys_.params)
    if params:
        local.update(params)
    out.append((sys_, local))
    return out


# ---------------------------------------------------------------------------
# The backend
# ---------------------------------------------------------------------------

class _Result:
    """One CyRK result, freed (``c_free``) when the last array on its
    storage is garbage collected: the states at ``t_eval`` are handed on
    without a copy."""

    __slots__ = ('ptr', 'free', '__array_interface__')

    def __init__(self, ptr, free):
        self.ptr, self.free = ptr, free
        self.__array_interface__ = None

    def array(self, address, rows, cols):
        """The ``(rows, cols)`` float64 array at ``address`` (CyRK's
        storage), owned by this result."""
        self.__array_interface__ = {
            'data': (address, False), 'shape': (rows, cols),
            'typestr': '<f8', 'version': 3}
        return np.asarray(self)

    def __del__(self):
        if self.ptr:
            ptr, self.ptr = self.ptr, None
            self.free(ptr)


def _within(Y, max_state):
    """Whether every entry of ``Y`` is finite with ``|y| <= max_state`` (two
    reductions, no temporary array)."""
    lo, hi = float(Y.min()), float(Y.max())
    return (math.isfinite(lo) and math.isfinite(hi) and -max_state <= lo
            and hi <= max_state)


class CyRKBackend:
    """What the compiled backends share: a loop laid out in a float
    ``args`` vector (``self.loop`` with ``nstates``, ``ninputs``,
    ``noutputs``, ``rhs_address``, ``pack`` and ``cache``), integrated by
    CyRK through the address of its right-hand side.  A subclass builds
    ``self.loop`` and evaluates ``outputs``, ``rhs`` and ``output``."""

    name = None

    @property
    def cache(self):
        """Where the compiled code came from (see the loop's ``cache``)."""
        return self.loop.cache

    def prepare(self, params, tgrid, U):
        """Pack ``params`` (dict or None) and the input grid ``tgrid`` (nt,),
        ``U`` (ninputs, nt) into the args vector of the next runs."""
        self.args = self.loop.pack(params, tgrid, U)

    def integrate(self, a, b, x0, t_eval, tcap, method, rtol, atol,
                  max_step, *, limits=None, prog=None):
        """Integrate from ``a`` to ``b`` (> a) from ``x0``.

        CyRK integrates in slices of at most :data:`SLICE_STEPS` steps
        (:data:`DEADLINE_STEPS` with a wall-clock limit; with ``max_nfev``,
        no more steps than the budget left pays for at the method's
        evaluations per step, then at those measured; rejected steps add
        to them),
        each resuming from the last accepted step of the one before (the
        same state; the step size is chosen afresh), so that between
        slices the limits of :func:`nfblocks.simulate` are checked and
        Ctrl-C is seen (during a slice, CyRK runs in C).

        Parameters
        ----------
        limits : tuple (max_state, deadline, max_nfev), optional
            The run stops (:class:`~nfblocks.engine.simulation._Stopped`,
            with the columns of ``t_eval`` reached) when a state is
            non-finite or larger than ``max_state``, when
            ``time.perf_counter()`` passes ``deadline`` or after more than
            ``max_nfev`` right-hand-side evaluations.
        prog : callable, optional
            Called with the time reached after each slice.

        Returns
        -------
        Y : ndarray, shape (nstates, len(t_eval))
            States at ``t_eval`` (the columns reached, when it fails): the
            transpose of the solver's rows (one per time), not a copy.
        nfev : int
            Right-hand-side evaluations.
        ok : bool
        message : str
            The solver's message.
        t_reached : float
            The last time the solver reached.
        """
        cy, find_method, max_size = _cyrk()
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got "
                             f"{method!r}")
        a, b = float(a), float(b)
        if not b > a:
            raise ValueError(f"b must be > a, got a={a}, b={b}")
        nx = self.loop.nstates
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(-1)
        if x0.shape != (nx,):
            raise ValueError(f"x0 must have {nx} entries, got {x0.size}")
        te = np.ascontiguousarray(t_eval, dtype=float).reshape(-1)
        rt = np.ascontiguousarray(rtol, dtype=float).reshape(-1)
        at = np.ascontiguousarray(atol, dtype=float).reshape(-1)
        for nm, v in (('rtol', rt), ('atol', at)):
            if v.size not in (1, nx) or not np.all(v > 0):
                raise ValueError(f"{nm} must be > 0, a scalar or one per "
                                 f"state, got {v!r}")
        ms = float(max_step) if max_step is not None else math.inf
        if not ms > 0:
            raise ValueError(f"max_step must be > 0, got {max_step!r}")
        if not math.isfinite(ms):
            ms = max_size
        max_state, deadline, max_nfev = limits or (math.inf, math.inf,
                                                   math.inf)
        args = self.args
        args[_TCAP] = math.inf if tcap is None else float(tcap)
        mcode = int(find_method(method))
        YT = None                     # rows: the states at te[:done]
        done, nfev, t, x = 0, 0, a, x0
        # evaluations per accepted step: the method's, then as measured
        # (rejected steps cost evaluations too)
        per_step = float(_EVALS_PER_STEP.get(method, 1))
        with sigint_held() as interrupted:
            while True:
                steps = SLICE_STEPS if not math.isfinite(deadline) \
                    else DEADLINE_STEPS
                if math.isfinite(max_nfev):
                    # no more steps than the budget left pays for (a new
                    # slice restarts the step size, so the slices are not
                    # made finer than that)
                    left = max_nfev - nfev
                    steps = min(steps, int(left // per_step) + 1)
                steps = max(int(steps), 1)
                Ys, nf, status, message, t, x = self._slice(
                    cy, t, b, x, te[done:], mcode, rt, at, ms, steps)
                if status == _MAX_STEPS:
                    per_step = max(per_step, nf / steps)
                nfev += nf
                k = Ys.shape[0]
                if done == 0 and status != _MAX_STEPS:
                    YT = Ys                   # the whole run in one slice
                else:
                    if YT is None:
                        YT = np.empty((te.size, nx))
                    YT[done:done + k] = Ys
                if status == _RAISED and k:
                    # a kernel raised: the points past it are NaN, the run
                    # ends at the last finite one
                    good = np.isfinite(Ys).all(axis=1)
                    k = int(np.argmin(good)) if not good.all() else k
                    Ys = Ys[:k]
                    YT[done:done + k] = Ys
                if k and not _within(Ys, max_state):
                    row = int(np.flatnonzero(~(np.isfinite(Ys) & (
                        np.abs(Ys) <= max_state)).all(axis=1))[0])
                    _check_state(float(te[done + row]), Ys[row], max_state,
                                 YT[:done + row].T, nfev)
                done += k
                if prog is not None:
                    prog(t)
                Y = YT[:done].T
                if interrupted:            # also when the slice finished
                    raise _Stopped('interrupted', t, 'interrupted', Y, nfev)
                if status != _MAX_STEPS:
                    ok = status >= 0 and t >= b
                    if not ok and status != _RAISED:
                        _check_failure(t, x, message, Y, nfev)
                    return Y, nfev, ok, message, t
                _check_state(t, x, max_state, Y, nfev)
                _check_budget(t, nfev, max_nfev, deadline, Y)

    def _slice(self, cy, a, b, x0, te, mcode, rt, at, ms,
               steps=SLICE_STEPS):
        """One CyRK call of at most ``steps`` steps: the states at
        the points of ``te`` reached (one row each), nfev, CyRK's status
        code and message, the time reached and the state there."""
        nx = self.loop.nstates
        args = self.args
        args[_NFEV] = 0.0
        # storage for the points of te reserved at once (not grown by
        # doubling), up to 64 MB
        rows = min(te.size + 1, max(1, (1 << 26) // (8 * (nx + 1))))
        ptr = cy.c_numba_cysolve_ivp(
            self.loop.rhs_address, a, b, x0.ctypes.data, nx, mcode, rows, 0,
            args.ctypes.data, args.nbytes, int(steps), 2000, False,
            te.ctypes.data if te.size else None, te.size, None, None, 0,
            rt.ctypes.data, rt.size, at.ctypes.data, at.size, ms, 0.0, True)
        if not ptr:
            raise RuntimeError("CyRK returned no result")
        result = _Result(ptr, cy.c_free)  # frees it when the last array goes
        status = int(cy.c_get_status(ptr))
        size = int(cy.c_get_size(ptr))
        ndy = int(cy.c_get_num_dy(ptr))
        if size:                      # CyRK's storage itself, not a copy
            Y = result.array(ctypes.cast(cy.c_get_y_ptr(ptr),
                                         ctypes.c_void_p).value, size, ndy)
        else:
            Y = np.empty((0, nx))
        t_reached = float(cy.c_get_t_now(ptr))
        if not a <= t_reached <= b:           # failed before a step
            t_reached = float(np.ctypeslib.as_array(
                cy.c_get_t_ptr(ptr), shape=(size,))[-1]) if size else a
        ynow = cy.c_get_y_now(ptr)
        if ynow:
            x = np.ctypeslib.as_array(ynow, shape=(nx,)).copy()
        else:                                 # pragma: no cover
            x = Y[-1].copy() if size else x0.copy()
        argp = ctypes.cast(cy.c_get_args_ptr(ptr),
                           ctypes.POINTER(ctypes.c_double))
        nfev = int(argp[_NFEV])
        buf = ctypes.create_string_buffer(512)
        cy.c_get_msg_buf(ptr, ctypes.addressof(buf), 512)
        message = buf.value.decode('utf-8', 'replace')
        if argp[_ERR]:
            status = _RAISED
            message = (f"a block raised an exception in the right-hand "
                       f"side at t = {argp[_ERRT]!r} (call rhs() there "
                       f"to see it); solver: {message}")
        return Y, nfev, status, message, t_reached, x

    def _xu(self, x, u):
        """``x``, ``u`` as C float vectors of the loop's sizes (the
        generated code reads them without bounds checks)."""
        x = np.ascontiguousarray(x, dtype=float).reshape(-1)
        u = np.ascontiguousarray(u, dtype=float).reshape(-1)
        for name, v, n in (('x', x, self.loop.nstates),
                           ('u', u, self.loop.ninputs)):
            if v.size != n:
                raise ValueError(f"{name} must have {n} entries, got "
                                 f"{v.size}")
        return x, u

    def _txu(self, times, X, U):
        """``times``, ``X`` (nstates, n), ``U`` (ninputs, n) as C float
        arrays for the compiled output functions."""
        times = np.ascontiguousarray(times, dtype=float).reshape(-1)
        n = times.size
        X = np.ascontiguousarray(np.asarray(X, dtype=float).reshape(
            self.loop.nstates, n))
        U = np.ascontiguousarray(np.asarray(U, dtype=float).reshape(
            self.loop.ninputs, n))
        return times, X, U
