"""One simulation front end: :func:`simulate`, for every backend.

:func:`simulate` takes python-control's arguments (``timepts``, ``inputs``
/ ``U``, ``initial_state`` / ``X0``, ``params``, ``solve_ivp_method``,
``solve_ivp_kwargs``) in python-control's order, parses them once, and
hands the integration to a backend:

================  ============================================================
backend           evaluates the loop's right-hand side with
================  ============================================================
``'compiled'``    the loop's evaluation plan (:mod:`nfblocks.engine.plan`),
                  executed by one compiled driver that calls each block's
                  kernel entry (compiled once per block kind,
                  :mod:`nfblocks.engine.kernelcode`), integrated by CyRK's
                  compiled solvers
``'compiled-``    one generated numba module per loop with every kernel
inline'``         inlined (:mod:`nfblocks.engine.compiled`): faster per
                  evaluation, but compiled anew for each loop shape
``'scheduled'``   an explicit block order worked out once from the loop's
                  graph, each block's (jitted) kernel called from Python,
                  integrated by :func:`scipy.integrate.solve_ivp`
                  (:mod:`nfblocks.engine.scheduled`)
``'python-``      python-control's own ``_rhs`` (its fixed-point settling of
control'``        the internal signals), integrated by ``solve_ivp``
================  ============================================================

``backend='auto'`` (the default) runs compiled when numba is installed and
every block has a kernel numba compiles, and otherwise the scheduled
backend, saying once which block kept the loop from compiling.  Every
backend integrates segment by segment between the blocks' breakpoints, with
the same solver settings, and returns the same ``TimeResponseData`` with
``resp.backend``, ``resp.nfev`` and ``resp.wall_time``.

The pieces of the front end: what the blocks declare (params, breakpoints,
step bounds) is read in ``_declared.py``; the time grids, initial states,
inputs, segments and progress line are ``_grids.py``'s; the backends that
run in Python and the events they locate are in ``_python_backends.py``;
which backend runs a loop (``backend='auto'``) is decided in
``_backend_choice.py``.
"""

from __future__ import annotations

import functools
import math
import sys as _sys
import time as _time
import warnings

import numpy as np
import scipy.integrate
import control as ct

from . import fixed_step as _fixed_step
from . import hybrid as _hybrid
from ._backend_choice import (BackendNotice, _BACKEND_CACHE_ATTR,
                              _compiled_method, _hybrid_of, _select_backend)
from ._declared import (ParamCollisionWarning, _check_param_names,
                        param_collisions, solver_hints)
from ._grids import (_Progress, _initial_state, _inputs, _output_grid,
                     _segments, _sized, _time_grid, input_function)
from ._python_backends import _Events, _IMPLICIT, _SOLVERS
from .limits import (RunInfo, SimulationDiverged, SimulationError,
                     SimulationInterrupted, SimulationTimeout, _Stopped)

__all__ = ['simulate', 'solver_hints', 'BackendNotice', 'SimulationError',
           'SimulationDiverged', 'SimulationTimeout',
           'SimulationInterrupted', 'RunInfo',
           'ParamCollisionWarning', 'param_collisions', 'DEFAULT_RTOL',
           'DEFAULT_ATOL', 'DEFAULT_DT', 'BACKENDS']

#: Default relative tolerance of :func:`simulate`.
DEFAULT_RTOL = 1e-7
#: Default absolute tolerance of :func:`simulate`.
DEFAULT_ATOL = 1e-9
#: Default output grid spacing (s) when ``timepts`` is a horizon.
DEFAULT_DT = 0.01
#: Accepted values of ``backend``.
BACKENDS = ('auto', 'compiled', 'compiled-inline', 'scheduled',
            'python-control')


#: python-control's keyword aliases of ``input_output_response``: name ->
#: (alias, legacy alias; the legacy one warns PendingDeprecationWarning).
_ALIASES = {'timepts': ('T', None), 'inputs': ('U', 'u'),
            'initial_state': ('X0', 'x0'),
            'return_states': ('return_x', None),
            'evaluation_times': ('t_eval', None)}


def _given(value, default):
    """Whether an argument was given (differs from its default)."""
    if value is default:
        return False
    try:
        return not (np.ndim(value) == 0 and np.ndim(default) == 0
                    and bool(value == default))
    except (TypeError, ValueError):
        return True


def _keywords(kwargs, args, defaults):
    """Fold python-control's aliases in ``kwargs`` into ``args`` (in place)
    and return the integration method named by ``solve_ivp_method`` or
    ``method``; anything left is an unrecognized keyword, as in
    python-control."""
    for name, (alias, legacy) in _ALIASES.items():
        for kw in (legacy, alias):
            if kw is None or kw not in kwargs:
                continue
            if kw == legacy:
                warnings.warn(f"alias `{kw}` is legacy name; use `{name}` "
                              f"instead", PendingDeprecationWarning,
                              stacklevel=3)
            value = kwargs.pop(kw)
            if _given(args[name], defaults[name]) and \
                    value is not args[name]:
                raise TypeError(f"multiple values for parameter `{name}` "
                                f"(via {kw})")
            args[name] = value
    method, alias = kwargs.pop('solve_ivp_method', None), \
        kwargs.pop('method', None)
    if method is not None and alias is not None:
        raise ValueError("ivp_method specified more than once "
                         "(solve_ivp_method and method)")
    if kwargs:
        raise TypeError(f"simulate() got unrecognized keyword(s): "
                        f"{', '.join(sorted(kwargs))}")
    return alias if method is None else method


def _solver_options(solve_ivp_kwargs, method, given):
    """Split ``solve_ivp_kwargs`` as python-control does: ``method`` and
    ``t_eval`` are its own (``solve_ivp_method`` and ``evaluation_times``
    win over them), ``rtol``, ``atol``, ``max_step`` and ``events`` are
    simulate()'s keywords (``given``: their values, None when not given;
    naming one in both places is an error), ``dense_output`` has no effect
    on the response; the rest go to the scipy solver.  Returns
    ``(method, given, options)``."""
    if solve_ivp_kwargs is None:
        return method, given, {}
    if not isinstance(solve_ivp_kwargs, dict):
        raise TypeError(f"solve_ivp_kwargs must be a dict, got "
                        f"{solve_ivp_kwargs!r}")
    options, given = dict(solve_ivp_kwargs), dict(given)
    inner = options.pop('method', None)
    method = inner if method is None else method
    for key in ('rtol', 'atol', 'max_step', 'events', 't_eval'):
        if key not in options:
            continue
        value = options.pop(key)
        if key == 't_eval':
            if _given(given['evaluation_times'], 'T'):
                raise ValueError("t_eval specified more than once "
                                 "(evaluation_times and solve_ivp_kwargs)")
            given['evaluation_times'] = value
        elif given[key] is not None:
            raise TypeError(f"{key} given twice (as a keyword of simulate() "
                            f"and in solve_ivp_kwargs)")
        else:
            given[key] = value
    options.pop('dense_output', None)
    for key in ('args', 'vectorized'):
        if key in options:
            raise TypeError(f"solve_ivp_kwargs: simulate() does not take "
                            f"{key!r} (params go in params=; the blocks are "
                            f"evaluated one time point at a time)")
    return method, given, options


def simulate(sys, timepts=None, inputs=0.0, initial_state=None, params=None,
             ignore_errors=False, transpose=False, return_states=False,
             squeeze=None, solve_ivp_kwargs=None, evaluation_times='T', *,
             backend='auto', rtol=None, atol=None, max_step=None,
             breakpoints=None, dt=DEFAULT_DT, progress=False,
             max_state='auto', max_wall_time=None, max_nfev=None,
             events=None, **kwargs):
    """Simulate a (closed-loop) system and return its time response.

    :func:`control.input_output_response` with every one of its arguments
    (in its order, with its meanings and aliases), on faster backends, and
    in addition: (1) solver defaults suited to the paper's loops, (2)
    restarts of the integrator at the blocks' breakpoints (a disturbance
    window opening or closing, a payload switch), so that no step
    straddles a discontinuity (within an interval the blocks are evaluated
    at most at the left limit of its end), (3) a step bound from the
    blocks' ``max_step`` (a tenth of the period of a fast sinusoidal
    disturbance), (4) run limits, (5) the blocks' events and (6) the choice
    of backend.

    Parameters
    ----------
    sys : control.NonlinearIOSystem or list of them
        Any python-control I/O system (not only nfblocks'): continuous
        time, with or without states, or discrete time (stepped as
        python-control steps it).  A list gives a
        ``control.TimeResponseList``, one response per system.
    timepts : float or array_like
        The time points (finite, strictly increasing) at which ``inputs``
        are given and, by default, the response is returned; or a horizon
        (s), giving the grid ``0, dt, ..., T``.  Strictly decreasing time
        points run the system backwards in time from ``initial_state`` at
        ``timepts[0]``, as solve_ivp does (on the scipy backends, without
        events; implicit methods then difference their Jacobian).  Alias
        ``T``.
    inputs : float, array_like or list, optional
        External inputs: a constant (scalar or one value per input) or an
        array of shape (ninputs, len(timepts)), interpolated linearly
        between the time points; or, as in python-control, a list of
        parts stacked in order (a number or a vector: constant rows; an
        array with len(timepts) columns: its rows).  Alias ``U`` (legacy
        ``u``).
    initial_state : array_like or list, optional
        Initial state; default the blocks' declared ``x0`` (zero for
        systems that are not :class:`~nfblocks.Block`).  As in
        python-control, a scalar fills every state, a list of arrays and
        numbers is flattened and concatenated, and a vector shorter than
        the state is padded with zeros (with a ``UserWarning`` when its
        last entry is not zero).  Alias ``X0`` (legacy ``x0``, with
        python-control's ``PendingDeprecationWarning``).
    params : dict, optional
        Parameters passed to the blocks (python-control's params: one dict
        for every block; each :class:`~nfblocks.Block` takes the names it
        declares).  One built loop serves a whole sweep.  When every
        nonlinear block is a :class:`~nfblocks.Block`, a name that no block
        declares is an error.
    ignore_errors : bool, optional
        If True, a run that cannot finish (diverged, a limit reached, the
        solver failed) returns the response up to the last time point
        reached, with ``response.success`` False and the reason in
        ``response.message`` (worded as python-control words it,
        ``'solve_ivp failed: ...'``, whichever backend ran), instead of
        raising.  Ctrl-C still raises.
    transpose : bool, optional
        Return the arrays of the response (and of its tuple form) with time
        as the first axis (MATLAB's and ``scipy.signal.lsim``'s layout).
    return_states : bool, optional
        The response unpacks as ``(t, y, x)`` instead of ``(t, y)``; the
        states are in ``response.states`` either way.  Alias ``return_x``.
    squeeze : bool, optional
        True: the outputs of a single-output system as a 1-D array; False:
        always 2-D; None (default): python-control's setting
        ``config.defaults['control.squeeze_time_response']``.
    solve_ivp_kwargs : dict, optional
        Keywords for :func:`scipy.integrate.solve_ivp`, as in
        python-control: ``method``, ``t_eval``, ``rtol``, ``atol``,
        ``max_step`` and ``events`` mean what the arguments of the same
        names here mean (naming one in both places is an error;
        ``solve_ivp_method`` and ``evaluation_times`` win over ``method``
        and ``t_eval``); ``dense_output`` changes nothing in the
        response; any other (``first_step``, ``jac``, ``min_step``, ...)
        goes to the scipy solver, so ``backend='auto'`` then runs the
        scheduled backend.
    evaluation_times : array_like, optional
        The times at which the response is returned (default ``'T'``: the
        time points ``timepts``), within ``[timepts[0], timepts[-1]]``; the
        run starts at ``timepts[0]`` either way.  Alias ``t_eval``.
    backend : {'auto', 'compiled', 'compiled-inline', 'scheduled', \
'python-control'}
        See the module docstring.  ``'auto'`` runs ``'compiled'`` when every
        block compiles and the solver settings are CyRK's, else
        ``'scheduled'``; it never picks ``'compiled-inline'``.  When it
        cannot use the compiled backend it says why in one
        :class:`BackendNotice` per loop and reason, for a loop with at
        least one :class:`~nfblocks.Block` (naming a backend silences
        it).  A discrete-time system is stepped by python-control's
        evaluation (``'auto'`` or ``'python-control'``).
    solve_ivp_method : str or scipy.integrate.OdeSolver, optional
        Integration method: scipy's ``'RK45'`` (default: the loops are not
        stiff at the paper's gains), ``'RK23'``, ``'DOP853'``, ``'Radau'``,
        ``'BDF'``, ``'LSODA'``, the fixed-step ``'Euler'``, ``'Heun'`` and
        ``'RK4'`` (Simulink's ode1, ode2 and ode4,
        :mod:`nfblocks.engine.fixed_step`), or an OdeSolver class;
        python-control's keyword.  Implicit methods (``'Radau'``,
        ``'BDF'``, ``'LSODA'``) get the loop Jacobian assembled from the
        blocks' Jacobians on the scheduled and python-control backends.
        A fixed-step method steps by ``max_step`` exactly (required: given,
        or declared by a block), ignores ``rtol`` and ``atol``, and runs on
        the scheduled and python-control backends (``backend='auto'`` runs
        it on the scheduled one; the compiled backends run CyRK's methods
        only).  Its steps start afresh at the start of each integration
        interval: at ``timepts[0]``, at every breakpoint and after every
        block event, the steps are ``h`` from there, and the last one
        before the next restart is shortened to end on it (so with
        breakpoints the steps are not one grid ``timepts[0] + k h``).
        Alias ``method``.
    rtol, atol : float, optional
        Tolerances, default 1e-7 and 1e-9 (:data:`DEFAULT_RTOL`,
        :data:`DEFAULT_ATOL`): the scenarios' MSE then agree with a run at
        rtol 1e-10, atol 1e-12 to 1e-4 relative.  These are tighter than
        python-control's (scipy's 1e-3 and 1e-6), which is why nfblocks'
        answers are closer to the exact ones;
        ``simulate(..., rtol=1e-3, atol=1e-6)`` runs at python-control's.
    max_step : float, optional
        Step bound (the step of a fixed-step method); default the smallest
        ``max_step`` declared by the blocks (none: unbounded, an error for
        a fixed-step method).
    breakpoints : sequence of float, optional
        Extra restart times, added to those the blocks declare.
    dt : float, optional
        Output grid spacing when ``timepts`` is a horizon (default 0.01 s;
        for a discrete-time system its sampling time); when it does not
        divide the horizon the last interval is shorter: the grid always
        ends exactly at ``T``.
    progress : bool or str, optional
        Print progress to stderr (a string is used as the label).
    max_state : float, None or 'auto', optional
        The run stops with :class:`SimulationDiverged` when a state becomes
        non-finite or larger than this in magnitude.  ``'auto'`` (default):
        1e8 for a continuous-time system (past it, a blow-up only stalls the
        solver), no check for a discrete-time one (stepped exactly, as by
        python-control).  None: no bound, but for a continuous-time system
        non-finite states, and a solver failure at a state larger than
        1e100, still stop the run as diverged.
    max_wall_time, max_nfev : float, optional
        Stop with :class:`SimulationTimeout` after this many seconds or
        right-hand-side evaluations (default: no limit).  The scipy
        backends check every limit after each step.  The compiled
        backends integrate in CyRK calls of at most as many steps as the
        ``max_nfev`` left pays for (so a run stops after that many
        accepted steps, plus the evaluations of the steps rejected on the
        way), 1000 steps with ``max_wall_time``
        (``nfblocks.engine.compiled.DEADLINE_STEPS``), else 10000
        (``SLICE_STEPS``), and check the limits, ``max_state`` and Ctrl-C
        between calls and at the end of each interval; each call starts
        with a fresh step size, so a run with limits agrees with one
        without to the solver's tolerance.
    events : callable or list of callables, optional
        :func:`scipy.integrate.solve_ivp`'s events: functions
        ``event(t, x)`` of the time and the loop's state vector (in
        ``sys.state_labels`` order) whose zero crossings are located (to
        ``4 * eps`` in time, on the solver's dense output), with optional
        attributes ``terminal`` (True, or the number of crossings after
        which the run ends) and ``direction`` (> 0: only upward
        crossings, < 0: only downward).  Crossings are located across
        breakpoints; an event that is zero at the start is not counted.
        A terminal event ends the run there: the response then stops at
        the last output time before it, with ``resp.terminated_at``
        set.  The crossings are in ``resp.t_events`` and ``resp.x_events``
        (one array per event, as in solve_ivp).  The compiled backend does
        not locate events: ``backend='auto'`` then runs the scheduled
        one.

        The blocks' own events (:class:`~nfblocks.Events`: state events,
        time events, an update of the states at each) are located and
        applied whether or not ``events`` is given; see
        :mod:`nfblocks.engine.hybrid`.  A loop with them runs on the
        scheduled backend when ``backend='auto'``.

    Returns
    -------
    response : control.TimeResponseData
        With states, inputs and the system's signal names, and
        python-control's title, ``success`` and ``message``.  Extra
        attributes, the same whatever ran: ``run_info`` (a
        :class:`~nfblocks.engine.limits.RunInfo`: backend, evaluations,
        wall time, compile time, where the compiled code came from), and
        of it on their own ``backend`` (the backend's
        name), ``nfev`` (right-hand-side evaluations), ``wall_time`` (s),
        ``segments`` (integration intervals), ``solver`` (the settings
        used), ``params``, ``t_events`` and ``x_events`` (with
        ``events``; else None), ``block_events`` (the blocks' events
        applied, a list of :class:`~nfblocks.engine.hybrid.BlockEvent`;
        empty without them) and ``terminated_at`` (the time of a terminal
        event, or of a block's request to stop; else None).

    Raises
    ------
    SimulationDiverged, SimulationTimeout, SimulationError
        The run could not finish (diverged, a limit reached, the solver
        failed), unless ``ignore_errors``; ``err.response`` is the response
        up to the last output time reached and ``err.time`` the time the
        solver reached.  They are ``RuntimeError`` s, as python-control's.
    SimulationInterrupted
        Ctrl-C during the run (a ``KeyboardInterrupt``), with the partial
        response in ``err.response``.
    RuntimeError
        A system that is not a :class:`~nfblocks.Block` returns more or
        fewer outputs (or derivatives) than it declares.
    TypeError
        An unrecognized keyword, or a keyword given twice (as itself and
        an alias).

    Notes
    -----
    The backends are built once per loop object and kept on it (a loop
    seen again compiles nothing); they hold buffers, so do not simulate one
    loop object from several threads at once: give each thread its own
    copy (``copy.deepcopy(loop)`` or a pickle round trip, which drop the
    kept backends; :func:`nfblocks.sweep` does this for its workers).

    A system without states is evaluated at the output times (its time
    events and the blocks' events are applied in between, by the scipy
    backends); one whose ``evaluation_times`` start after ``timepts[0]``
    is integrated from ``timepts[0]``, as in python-control.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 2.0, backend='scheduled')
    >>> resp.outputs.shape, resp.backend
    ((12, 201), 'scheduled')
    >>> bool(abs(resp.outputs[loop.output_labels.index('e[1]'), -1]) < 1e-3)
    True

    The same call as python-control's, with its keywords:

    >>> import control as ct, numpy as np
    >>> lag = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs=1, states=1)
    >>> t, y, x = nfb.simulate(lag, np.linspace(0, 1, 11), 1.0, [0],
    ...                        return_x=True, rtol=1e-3, atol=1e-6)
    >>> y.shape, x.shape, bool(abs(y[-1] - (1 - np.exp(-1))) < 1e-3)
    ((11,), (1, 11), True)
    """
    start = _time.perf_counter()
    args = dict(timepts=timepts, inputs=inputs, initial_state=initial_state,
                return_states=return_states,
                evaluation_times=evaluation_times)
    method = _keywords(kwargs, args, _SIGNATURE_DEFAULTS)
    if isinstance(sys, (list, tuple)):
        return ct.TimeResponseList([simulate(
            each, args['timepts'], args['inputs'], args['initial_state'],
            params, ignore_errors, transpose, args['return_states'], squeeze,
            solve_ivp_kwargs, args['evaluation_times'], backend=backend,
            rtol=rtol, atol=atol, max_step=max_step, breakpoints=breakpoints,
            dt=dt, progress=progress, max_state=max_state,
            max_wall_time=max_wall_time, max_nfev=max_nfev, events=events,
            solve_ivp_method=method) for each in sys])
    method, given, options = _solver_options(
        solve_ivp_kwargs, method,
        dict(rtol=rtol, atol=atol, max_step=max_step, events=events,
             evaluation_times=args['evaluation_times']))
    rtol, atol, max_step, events, t_eval = (
        given[k] for k in ('rtol', 'atol', 'max_step', 'events',
                           'evaluation_times'))
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    method = method or 'RK45'
    if not (method in _SOLVERS if isinstance(method, str) else isinstance(
            method, type) and issubclass(method, scipy.integrate.OdeSolver)):
        raise ValueError(f"solve_ivp_method must be one of "
                         f"{sorted(_SOLVERS)} or an OdeSolver class, got "
                         f"{method!r}")
    timepts = args['timepts']
    if timepts is None:
        raise TypeError("simulate() needs timepts (a horizon or time points)")
    if not isinstance(sys, ct.NonlinearIOSystem):
        raise TypeError(
            f"sys must be a control.NonlinearIOSystem (a StateSpace, an "
            f"nlsys, an interconnect; control.ss converts a transfer "
            f"function), got {sys!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got "
                         f"{backend!r}")
    discrete = sys.isdtime(strict=True)
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {params!r}")
    if params:
        _check_param_names(sys, params)
    if discrete:
        if backend not in ('auto', 'python-control'):
            raise ValueError(
                f"backend={backend!r}: {sys.name!r} is a discrete-time "
                f"system, stepped by python-control's evaluation (pass "
                f"backend='auto' or 'python-control')")
        if events is not None or _hybrid_of(sys) is not None:
            raise ValueError(f"{sys.name!r} is a discrete-time system: "
                             f"events are located in continuous time only")
        if sys.dt is not True:
            dt = sys.dt
    timepts = _time_grid(timepts, dt)
    sys = _sized(sys, args['initial_state'], args['inputs'], timepts)
    X0 = _initial_state(sys, args['initial_state'])
    ugrid, uvals = _inputs(sys, args['inputs'], timepts)
    # a run backwards in time (decreasing time points) integrates in
    # s = -t: dx/ds = -f(-s, x, u), on the scipy backends
    sign = -1.0 if timepts[-1] < timepts[0] else 1.0
    if sign < 0:
        if discrete:
            raise ValueError(f"Time steps `T` must be equal to sampling "
                             f"time: {sys.name!r} is a discrete-time system, "
                             f"stepped forward only")
        if backend in ('compiled', 'compiled-inline'):
            raise ValueError(f"backend={backend!r} integrates forward in "
                             f"time only; pass backend='scheduled' for "
                             f"decreasing time points")
        if events is not None or _hybrid_of(sys) is not None:
            raise ValueError("events are located forward in time only: "
                             "give increasing time points")
        backend = 'auto-scheduled' if backend == 'auto' else backend
        timepts, ugrid = -timepts, -ugrid     # increasing in s
        if not (isinstance(t_eval, str) and t_eval == 'T'):
            t_eval = -np.asarray(t_eval, dtype=float)
    grid, skip = _output_grid(sys, timepts, t_eval, discrete)
    t0, tf = grid[0], grid[-1]
    for name, value in (('rtol', rtol), ('atol', atol)):
        arr = np.asarray(value, dtype=float)
        if not np.all(arr > 0) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be > 0 and finite, got {value!r}")
    bps, hint = solver_hints(sys)
    if breakpoints is not None:
        extra = np.asarray(list(breakpoints), dtype=float).reshape(-1)
        if not np.all(np.isfinite(extra)):
            raise ValueError(f"breakpoints must be finite, got "
                             f"{breakpoints!r}")
        bps = tuple(sorted(set(bps) | set(extra.tolist())))
    bps = tuple(sorted(sign * b for b in bps))
    if discrete:
        if breakpoints is not None:
            raise ValueError(f"{sys.name!r} is a discrete-time system: it "
                             f"is stepped at its sample times, without "
                             f"breakpoints")
        bps = ()
    fixed = _SOLVERS.get(method) if isinstance(method, str) else method
    if not discrete and issubclass(fixed, _fixed_step.FixedStep):
        # its step, checked before anything runs (None: none given and
        # no block declares one)
        max_step = fixed.step_of(hint if max_step is None and
                                 hint < math.inf else max_step)
    if max_step is None:
        max_step = hint
    evs = None if events is None else _Events(events)
    hyb = _hybrid_of(sys)
    if (evs is not None or hyb is not None) and \
            backend in ('auto', 'compiled', 'compiled-inline'):
        if backend != 'auto':
            raise ValueError(
                f"backend={backend!r} does not locate events" + (
                    f" (blocks {hyb.names} declare events)" if hyb is not None
                    else "") + "; pass backend='scheduled' (or 'auto')")
        backend = 'auto-scheduled'
    if backend in ('compiled', 'compiled-inline') and \
            not _compiled_method(method):
        from .compiled import METHODS
        what = f"the fixed-step method {fixed.__name__!r}" if issubclass(
            fixed, _fixed_step.FixedStep) else f"method {method!r}"
        raise ValueError(f"backend={backend!r} integrates with CyRK's "
                         f"methods {METHODS} only, not {what}; pass "
                         f"backend='scheduled' (or 'auto')")
    if backend == 'auto' and (options or not _compiled_method(method)):
        backend = 'auto-scheduled'    # scipy's solvers, scipy's options
    t_build = _time.perf_counter()
    known = [id(b) for b in sys.__dict__.get(_BACKEND_CACHE_ATTR,
                                             {}).values()]
    be = _select_backend(sys, 'discrete' if discrete else backend)
    if sign < 0:
        be = be.reversed()
    t_build = _time.perf_counter() - t_build
    built = id(be) not in known
    if progress and t_build > 1.0:
        label = progress if isinstance(progress, str) else sys.name
        print(f'{label}: prepared the {be.name} backend in {t_build:.1f} s '
              f'(compiled code is cached per block kind: known blocks in a '
              f'new loop compile nothing)', file=_sys.stderr, flush=True)
    be.prepare(params, ugrid, uvals)
    prog = None
    if progress:
        prog = _Progress(progress if isinstance(progress, str)
                         else sys.name, t0, tf)
    try:
        X = np.empty((sys.nstates, grid.size))
    except MemoryError:
        raise MemoryError(
            f"{grid.size:.3g} time points of {sys.nstates} states do not fit "
            f"in memory; choose a larger dt or fewer time points") from None
    x = X0
    segments = []
    nfev = 0
    extra = {'prog': prog}
    if not be.name.startswith('compiled'):
        extra['use_jac'] = method in _IMPLICIT and sign > 0
        extra['events'] = evs
        extra.update(options)
    elif options:
        raise ValueError(f"the compiled backend takes no solve_ivp_kwargs "
                         f"(got {sorted(options)}); pass "
                         f"backend='scheduled'")
    if isinstance(max_state, str) and max_state == 'auto':
        max_state = None if discrete else 1e8
    for name, value in (('max_state', max_state),
                        ('max_wall_time', max_wall_time),
                        ('max_nfev', max_nfev)):
        if value is not None and (isinstance(value, (bool, str, bytes))
                                  or not (np.ndim(value) == 0
                                          and float(value) > 0)):
            raise ValueError(f"{name} must be a positive number or None, got "
                             f"{value!r}")
    max_state = math.inf if max_state is None else float(max_state)
    deadline = math.inf if max_wall_time is None else \
        start + float(max_wall_time)
    nfev_limit = math.inf if max_nfev is None else float(max_nfev)
    ufun = input_function(ugrid, uvals)
    done = 0                          # grid points filled so far
    def inputs_at(times):
        """The system inputs (ninputs, len(times)) at ``times``."""
        Us = np.empty((sys.ninputs, len(times)))
        for i, tt in enumerate(times):
            Us[:, i] = ufun(tt)
        return Us

    if hyb is None:
        run = be.integrate
    else:
        hyb.ufun = ufun
        hyb.outputs = lambda times, Xs: be.outputs(
            np.asarray(times, dtype=float), Xs, inputs_at(times))
        hyb.start(t0, X0)
        run = functools.partial(_hybrid.integrate, be, hyb)

    def response(message=None):
        """The response at the output times of the grid points reached
        (all of them unless ``message`` says why the run stopped)."""
        times, Xs = grid[skip:done], X[:, skip:done]
        Us = inputs_at(times)
        Ys = hyb.recorded(grid[:done], X[:, :done]) if hyb is not None \
            else None
        if Ys is not None:
            Ys = Ys[:, skip:]
        elif times.size:
            Ys = be.outputs(times, Xs, Us)
        else:
            Ys = np.empty((sys.noutputs, 0))
        resp = ct.TimeResponseData(
            sign * times, Ys, Xs, Us, output_labels=sys.output_labels,
            state_labels=sys.state_labels, input_labels=sys.input_labels,
            title=f'Input/output response for {sys.name}',
            sysname=sys.name, issiso=sys.issiso(), transpose=transpose,
            return_x=args['return_states'], squeeze=squeeze, params=params,
            plot_inputs=sys.ninputs > 0, success=message is None,
            message=message)
        _set_run_info(resp, be, nfev, start, t_build if built else 0.0,
                      built)
        resp.segments = [(sign * a, sign * b) for a, b in segments]
        resp.solver = dict(options, method=method, rtol=rtol, atol=atol,
                           max_step=max_step)
        _attach_events(resp, evs, sys.nstates, hyb)
        return resp

    def stop(kind, when, message, Ypart, signals=()):
        nonlocal done
        k = Ypart.shape[1]
        idx = np.flatnonzero(sel)[:k]
        X[:, idx] = Ypart[:, :idx.size]
        done = int(idx[-1]) + 1 if idx.size else done
        names = [sys.state_labels[i] for i in signals]
        text = (f"nfblocks.simulate of {sys.name!r} stopped at t = "
                f"{sign * when:.6g} s ({be.name} backend): {message}"
                + (f"; states {names[:8]}" if names else ''))
        if kind == 'timeout' and when > t0:
            pace = (_time.perf_counter() - start) / (when - t0)
            text += (f"; at this pace the whole run would take about "
                     f"{pace * (tf - t0):.3g} s (a stiff loop, one whose "
                     f"step size collapsed, may run faster with "
                     f"solve_ivp_method='Radau' or 'BDF')")
        resp = response(f"solve_ivp failed: {text}")
        if ignore_errors and kind != 'interrupted':
            return resp
        text += (f"; err.response holds the run up to t = "
                 f"{sign * (grid[done - 1] if done else t0):.6g} s")
        if kind == 'diverged':
            raise SimulationDiverged(text, sign * when, resp, names)
        if kind == 'timeout':
            raise SimulationTimeout(text, sign * when, resp)
        if kind == 'interrupted':
            raise SimulationInterrupted(text, sign * when, resp)
        raise SimulationError(text, sign * when, resp)

    extra['limits'] = (max_state, deadline, nfev_limit)
    if grid.size == 1 or (sys.nstates == 0 and evs is None and hyb is None):
        # nothing to integrate: the outputs at the output times
        X[:, :] = X0[:, None]
        done = grid.size
    for a, b, sel, teval, last in (() if done else _segments(grid, bps)):
        tcap = float(np.nextafter(b, a)) if not last or b in bps \
            else math.inf
        if hyb is not None:
            hyb.nrecord = teval.size if last else teval.size - 1
        try:
            ys, nf, ok, message, reached = run(
                a, b, x, teval, tcap, method, rtol, atol, max_step, **extra)
        except _Stopped as exc:
            nfev += exc.nfev
            return stop(exc.kind, exc.time, str(exc), exc.Y, exc.signals)
        nfev += nf
        if not ok:
            return stop('failed', reached, f"the solver failed on the "
                        f"interval [{a}, {b}] s: {message}", ys)
        if (evs is not None and evs.terminated is not None) or (
                hyb is not None and hyb.terminated is not None):
            idx = np.flatnonzero(sel)[:ys.shape[1]]
            X[:, idx] = ys[:, :idx.size]
            done = int(idx[-1]) + 1 if idx.size else done
            segments.append((a, reached))
            break
        x = np.ascontiguousarray(ys[:, -1])
        X[:, sel] = ys if last else ys[:, :-1]
        done = int(np.flatnonzero(sel)[-1]) + 1 if sel.any() else done
        segments.append((a, b))
        if not last and (nfev > nfev_limit
                         or _time.perf_counter() > deadline):
            return stop('timeout', b, 'the run exceeded max_nfev or '
                        'max_wall_time', np.empty((sys.nstates, 0)))
    if prog is not None:
        prog.done()
    resp = response()
    finite = np.isfinite(resp.y).all(axis=0) if resp.y.size else ()
    if discrete or all(finite):
        return resp
    # finite states, non-finite outputs: a block's output function returned
    # NaN or inf; the response is cut at the first such time
    k = int(np.argmin(finite))
    names = [sys.output_labels[i]
             for i in np.flatnonzero(~np.isfinite(resp.y[:, k]))]
    when = grid[skip + k]
    text = (f"nfblocks.simulate of {sys.name!r}: outputs {names[:8]} are "
            f"not finite at t = {sign * when:.6g} s although the states "
            f"are ({be.name} backend): an output function returned NaN or "
            f"inf there")
    done = skip + k
    part = response(f"solve_ivp failed: {text}")
    if ignore_errors:
        return part
    raise SimulationDiverged(
        text + (f"; err.response holds the run up to t = "
                f"{sign * grid[done - 1]:.6g} s" if done else
                "; err.response holds no time point"), sign * when, part,
        names)


_SIGNATURE_DEFAULTS = {'timepts': None, 'inputs': 0.0, 'initial_state': None,
                       'return_states': False, 'evaluation_times': 'T'}


def _set_run_info(resp, be, nfev, start, compile_time, built):
    """``resp.run_info`` (and its fields ``backend``, ``nfev``,
    ``wall_time`` as attributes of their own, as before)."""
    info = RunInfo(backend=be.name, nfev=int(nfev),
                   wall_time=_time.perf_counter() - start,
                   compile_time=float(compile_time),
                   cache=getattr(be, 'cache', None) if built else None)
    resp.run_info = info
    resp.backend, resp.nfev, resp.wall_time = (info.backend, info.nfev,
                                               info.wall_time)


def _attach_events(resp, evs, nx, hyb=None):
    resp.t_events = resp.x_events = resp.terminated_at = None
    resp.block_events = [] if hyb is None else list(hyb.events)
    if evs is not None:
        resp.t_events, resp.x_events = evs.results(nx)
        resp.terminated_at = evs.terminated
    if hyb is not None and hyb.terminated is not None:
        resp.terminated_at = hyb.terminated
