"""A Model Exchange FMU as a python-control block: its dynamics, events and parameters."""

from __future__ import annotations

import copy as _copy
import ctypes

import numpy as np

from ._fmi import ME, FMUCallError, FMUError, FMULoadError, FMUValueError, Instance, load
from ._names import (BoundedParam, article, bounds, loop_name, out_of_bounds,
                     resolve_mapping, settable)
from .._checks import real
from ..blocks._block import Block, Jitted, ParamSpec
from ..blocks._events import EventResult, Events

__all__ = ['fmu_plant']


def _refuse(path, why):
    raise FMULoadError(
        path, f"{why}. Simulate this FMU as a Co-Simulation FMU with "
        "nfblocks.cosimulate() instead, where the FMU handles its own integration "
        "and events",
        who='fmu_plant')


def fmu_plant(path, *, mapping=None, parameters=None, start_values=None, name='plant',
              inputs=None, outputs=None, strict=False, start_time=0.0, schedule=None):
    """Wrap a Model Exchange FMU (FMI 2.0 or 3.0) as a block, with its events.

    The block's dynamics are the FMU's state derivatives: every evaluation
    sets time, continuous states and inputs, then calls
    ``fmi2GetDerivatives`` (or ``fmi2GetReal`` for outputs), so between
    events the block is pure — the result depends only on ``(t, x, u)``
    and the FMU's discrete states, which change only at events.

    An FMU with event indicators (state events) or time events gets
    :class:`~nfblocks.Events`: its indicators are ``fmi2GetEventIndicators``
    (crossings either way, as FMI has no direction), and at each event
    :func:`nfblocks.simulate` runs the FMI event iteration
    (``fmi2EnterEventMode``, ``fmi2NewDiscreteStates`` until settled,
    ``fmi2EnterContinuousTimeMode``), reads the states again (always, as
    fmpy does, whatever ``valuesOfContinuousStatesChanged`` says), takes
    the next time event and stops the run when the FMU sets
    ``terminateSimulation``.  Each run starts from the FMU's initial
    discrete states: the first one from the block as made, each later one
    after ``fmi2Reset`` and initialization again (an FMU without a working
    ``fmi2Reset`` runs once: a second run raises :class:`FMUError`).  The
    outputs at each output time are read in the mode they belong to (a
    time at an event: after it).  Step events are supported: an FMU that
    does not declare ``completedIntegratorStepNotNeeded`` gets
    ``fmi2CompletedIntegratorStep`` after every accepted solver step, and
    an event there when it asks for one (``strict=True`` refuses such FMUs
    instead).

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (or a directory with an extracted FMU), e.g.
        :func:`nfblocks.fmu.bundled_arm_fmu`.
    mapping : dict or callable, optional
        FMU variable name -> loop signal name, applied to inputs, outputs and
        states.  An input mapped to ``None`` is not exposed: it stays at its
        start value.  The bundled arm FMU maps by default to
        ``tau[i], tau_d[i]`` (inputs) and ``q[i], dq[i]`` (states and
        outputs); other FMUs keep their own names unless mapped.
    parameters, start_values : dict, optional
        Values set before initialization, keyed by FMU variable name (or the
        mapped name), e.g. ``parameters={'m2': 0.8}``.  The FMU's Real
        parameters are also the block's run-time params (python-control's
        ``params``, under their mapped names; ``parameters`` sets their
        defaults): when the block is evaluated with other values (the start
        of a run, a linearization) a changed **tunable** one is set in event
        mode (no re-initialization), a changed **fixed** one makes the FMU
        reset (``fmi2Reset``) and initialize again, so
        ``nfblocks.simulate(loop, T, params={'m2': 0.5})``,
        :func:`nfblocks.sweep` and :func:`nfblocks.linearize_along` work on
        an FMU parameter.  Each value is checked against its
        variable's type before it reaches the FMU: a finite real number for
        a Real variable (NaN, infinities, bools and strings are refused), an
        integer for an Integer one, a bool for a Boolean one, a str for a
        String one.
    name : str, optional
        System name (default ``'plant'``).
    inputs, outputs : list of str, optional
        FMU variable names (or mapped names) to expose as block inputs and
        outputs, in this order.  Default: every Real, Integer, Enumeration
        and Boolean variable of causality input, and of causality output,
        in the FMU's order; their values are floats in the loop (types in
        :attr:`FMUBlock.signal_types`).  Continuous Real inputs are set at
        every evaluation; the others (:attr:`FMUBlock.discrete_inputs`) only
        in event mode, as FMI 2.0 allows: a change is a step event, taken
        at the end of the solver step that sees it (or at the event of
        another block that made it), and an Integer or Boolean input must
        be a whole number (0 or 1).  String variables are not exposed (an
        input keeps its start value); naming one here is refused.  The
        block lists them in :attr:`FMUBlock.unexposed` and in
        ``doc['notes']``.
    strict : bool, optional
        If True, refuse every FMU that does not declare
        ``completedIntegratorStepNotNeeded="true"``.  Default False: such an
        FMU gets ``fmi2CompletedIntegratorStep`` after every accepted solver
        step (the block's step events), and an event where it asks for one.
    start_time : float, optional
        Time passed to ``fmi2SetupExperiment`` (default 0).
    schedule : list of (float, dict), optional
        Tunable parameters that change during a run: ``[(t, {name:
        value}), ...]`` (increasing times) become time events of the block
        where the values are set in event mode, e.g. scenario 3's payload
        drop ``schedule=[(5.0, {'m2': 0.8})]``; every run starts from the
        params again (after a run the FMU keeps the last scheduled values
        until the next run, or a call with other params).  A fixed or
        unknown parameter is refused.

    Returns
    -------
    sys : FMUBlock
        An :class:`nfblocks.Block` declaring ``x0`` (the FMU's initial
        states), ``feedthrough`` (from the FMU's ModelStructure) and a
        Jacobian; also ``fmu`` (the instance; ``sys.fmu.free()`` releases it
        early, otherwise it is freed with the block), ``reset()``
        (re-initialize the FMU with the same parameters),
        ``model_description`` and ``mapping``.  The Jacobian is the FMU's own
        (``fmi2GetDirectionalDerivative``, one call per state and continuous
        input) when it declares ``providesDirectionalDerivative`` (the
        bundled arm FMU does), else central differences of its derivatives
        and outputs, accurate to about 1e-8 relative; ``jacobian_kind`` says
        which, and so does ``linearize_along(...).block_methods``.  The block copies and pickles by
        loading the FMU file again (see :class:`FMUBlock`).

    Raises
    ------
    FMULoadError
        The file is missing or is not a usable FMI 2.0 or 3.0 FMU (not a zip
        archive, no or broken ``modelDescription.xml``, an archive member
        outside the extraction folder, no binary for this platform), it has
        no Model Exchange interface, or (with ``strict``) it may need
        ``fmi2CompletedIntegratorStep``: the message names the file and
        says which, pointing to :func:`nfblocks.cosimulate`.  Also a
        ValueError.
    FMUValueError
        A parameter, start value, input or output is refused (unknown
        variable, wrong type, non-finite value, a discrete or non-Real
        input named in ``inputs``); the message names it.  Also a
        ValueError.
    FMUCallError
        An FMI call failed during instantiation or initialization (e.g. the
        FMU rejects a parameter value); the message names the function and
        has the FMU's log.  During a run, a failing call of the block
        raises it too, naming the call that failed.
    FMUError
        The FMU asks to terminate at initialization, or its initial states
        are not finite.

    Warnings
    --------
    An FMU is native code: loading it runs its shared library inside this
    Python process with your user's rights, with no sandbox.  Load only FMUs
    from sources you trust.

    Notes
    -----
    ==========  =================================  =========================
    kind        bundled FMU (default mapping)      any FMU
    ==========  =================================  =========================
    states      ``q[i]``, ``dq[i]``                its continuous states
    inputs      ``tau[i]``, ``tau_d[i]``           its continuous Real inputs
    outputs     ``q[i]``, ``dq[i]``                its Real outputs
    parameters  ``m1, m2, a1, a2, g`` (eq. 11)     its parameters
    ==========  =================================  =========================

    The FMU is extracted into a private temporary folder, refusing archive
    members that would land outside it; the folder is removed when the last
    block or instance using the file is freed or garbage-collected.  A
    non-finite derivative or output returned by the FMU stops a run with
    :class:`nfblocks.SimulationDiverged` naming the block and the time.

    Examples
    --------
    >>> from nfblocks.fmu import bundled_arm_fmu, fmu_plant
    >>> plant = fmu_plant(bundled_arm_fmu(), parameters={'m2': 0.8})
    >>> plant.input_labels
    ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']
    """
    lib = load(path)
    try:
        return _make_block(lib, mapping, parameters, start_values, name, inputs, outputs,
                           strict, start_time, schedule)
    finally:
        lib.release()        # the block's instance holds its own use of the file


def _number(what, value):
    """``value`` as a finite float, or an FMUValueError naming ``what``."""
    try:
        return real(f"fmu_plant: {what}", value)
    except (TypeError, ValueError) as exc:
        raise FMUValueError(str(exc)) from None


def _make_block(lib, mapping, parameters, start_values, name, inputs, outputs, strict,
                start_time, schedule=None):
    md = lib.md
    spath = lib.path
    if name is not None and (not isinstance(name, str) or not name):
        raise FMUValueError(f"fmu_plant: name must be a non-empty str, got {name!r}")
    start_time = _number('start_time', start_time)
    if md.modelExchange is None:
        _refuse(spath, "has no Model Exchange interface")
    nz = int(md.numberOfEventIndicators or 0)
    cis_needed = bool(md.modelExchange.needsCompletedIntegratorStep)
    if strict and cis_needed:
        _refuse(spath, "does not declare completedIntegratorStepNotNeeded=\"true\" "
                "(it may need fmi2CompletedIntegratorStep after every integrator step)")
    names = resolve_mapping(lib, mapping)
    states_v = [d.variable.derivative for d in md.derivatives]
    if any(s is None for s in states_v):
        raise FMULoadError(spath, "lists a derivative without a state", who='fmu_plant')
    nx = len(states_v)
    unexposed = {}

    def why_not(v, causality):
        """Why variable ``v`` cannot be a block signal (None: it can)."""
        if v.type not in _NUMERIC:
            return (f"{article(v.type)} {v.type} {causality}: only numeric (Real, Integer, "
                    "Enumeration, Boolean) variables can be block signals")
        return None

    def pick(given, causality, what):
        if given is None:
            vs = []
            for v in md.modelVariables:
                if v.causality != causality or loop_name(names, v.name) is None:
                    continue
                reason = why_not(v, causality)
                if reason is None:
                    vs.append(v)
                else:
                    unexposed[v.name] = reason + (
                        "; it keeps its start value" if causality == 'input' else "")
            return vs
        if isinstance(given, str):
            raise FMUValueError(f"fmu_plant: {what} must be a list of variable names, got "
                                f"the str {given!r}")
        rev = {loop_name(names, k): k for k in lib.variables}
        vs = []
        for g in given:
            key = g if g in lib.variables else rev.get(g)
            if key is None or lib.variables[key].causality != causality:
                raise FMUValueError(
                    f"fmu_plant: {what} must name {causality} variables of the FMU "
                    f"{spath!r}, got {g!r}", path=spath)
            reason = why_not(lib.variables[key], causality)
            if reason is not None:
                raise FMUValueError(
                    f"fmu_plant: {what}: {g!r} cannot be a block {causality} of the FMU "
                    f"{spath!r}: it is {reason}"
                    + ("; give its value in start_values instead" if causality == 'input'
                       else ""), path=spath)
            vs.append(lib.variables[key])
        return vs

    in_v = pick(inputs, 'input', 'inputs')
    out_v = pick(outputs, 'output', 'outputs')
    # continuous Real inputs are set at every evaluation; the others (discrete
    # Real, Integer, Enumeration, Boolean) only in event mode, as FMI 2.0 allows
    cidx = [i for i, v in enumerate(in_v) if _continuous_input(v)]
    didx = [i for i, v in enumerate(in_v) if not _continuous_input(v)]
    cin_v, din_v = [in_v[i] for i in cidx], [in_v[i] for i in didx]
    par_items = settable(lib, parameters, names, 'parameters')
    sv_items = settable(lib, start_values, names, 'start_values')
    # the FMU's Real parameters are the block's params: `current` holds the
    # values the FMU has now, `pmap` their variables
    pmap, current = _run_time_params(md, names, par_items)
    sched = _schedule(schedule, pmap, spath)
    others = [(v, val) for v, val in par_items
              if v.name not in {w.name for w in pmap.values()}]

    def run_items():
        return others + [(pmap[k], current[k]) for k in pmap
                         if current[k] != _start_value(pmap[k])
                         or pmap[k].name in {v.name for v, _ in par_items}] + sv_items

    inst = Instance(lib, ME, name)
    dlast = np.zeros(len(din_v))
    first_time_event = [None]     # the time event initialization scheduled
    fresh = [True]                # initialized and not run yet

    def initialize():
        items = run_items()
        inst.setup_and_initialize(start_time, items)
        info = inst.event_iteration()
        if info.terminateSimulation:
            raise FMUError(
                f"fmu_plant: the FMU {spath!r} asks to terminate at initialization "
                f"(fmi2NewDiscreteStates set terminateSimulation at t = {start_time:g}); "
                "check its parameters and start values", path=spath)
        first_time_event[0] = (float(info.nextEventTime) if info.nextEventTimeDefined
                               else None)
        inst.call('fmi2EnterContinuousTimeMode')
        if cis_needed:
            enter, term = np.zeros(1, dtype=np.intc), np.zeros(1, dtype=np.intc)
            inst.call('fmi2CompletedIntegratorStep', 1, enter.ctypes.data, term.ctypes.data)
            if term[0]:
                raise FMUError(
                    f"fmu_plant: the FMU {spath!r} asks to terminate right after "
                    "initialization (fmi2CompletedIntegratorStep set terminateSimulation)",
                    path=spath)
        # the discrete inputs hold their start values until an event sets them
        given = {v.name: val for v, val in items}
        dlast[:] = [float(given[v.name]) if v.name in given else _start_value(v)
                    for v in din_v]
        x = np.empty(nx)
        if nx:
            inst.call('fmi2GetContinuousStates', x.ctypes.data, nx)
            if not np.all(np.isfinite(x)):
                bad = [v.name for v, xi in zip(states_v, x) if not np.isfinite(xi)]
                raise FMUError(f"fmu_plant: the FMU {spath!r} has non-finite initial "
                               f"states {bad}", path=spath)
        return x

    try:
        x0 = initialize()
    except BaseException:
        inst.free()
        raise

    f = inst.f
    comp = inst.c
    set_time = f['fmi2SetTime']
    set_states = f['fmi2SetContinuousStates']
    get_der = f['fmi2GetDerivatives']
    set_real = f['fmi2SetReal']
    nu, ny, ncu = len(in_v), len(out_v), len(cin_v)
    cidx_a = np.array(cidx, dtype=int)
    didx_a = np.array(didx, dtype=int)
    xbuf = np.zeros(max(nx, 1))
    ubuf = np.zeros(max(nu, 1))
    dxbuf = np.zeros(max(nx, 1))
    xp, up, dxp = (b.ctypes.data for b in (xbuf, ubuf, dxbuf))
    uvr = (ctypes.c_uint * ncu)(*[v.valueReference for v in cin_v]) if ncu else None
    uvr_p = ctypes.addressof(uvr) if ncu else None
    state_labels = [loop_name(names, v.name) for v in states_v]
    output_labels = [loop_name(names, v.name) for v in out_v]

    live = inst.live   # [True] until the instance is freed

    def failed(fname, status, t):
        raise inst.error(fname, status, float(t))

    def freed():
        raise RuntimeError(f"fmu_plant: the FMU instance of block {name!r} was freed")

    def non_finite(t, x, u, what, values, labels):
        from ..engine.simulation import SimulationDiverged
        bad = [lab for lab, v in zip(labels, values) if not np.isfinite(v)]
        raise SimulationDiverged(
            f"fmu_plant: the FMU {spath!r} of block {name!r} returned non-finite {what} "
            f"{bad} at t = {float(t):.9g} (x = {np.asarray(x).tolist()}, u = "
            f"{np.asarray(u).tolist()}); the run cannot go on", float(t), None, bad)

    xv, uv, dxv = xbuf[:nx], ubuf[:ncu], dxbuf[:nx]
    zx, zy = np.zeros(nx), np.zeros(ny)   # v.dot(0) is 0 unless v has a NaN or an inf

    def set_inputs(t, x, u):
        # each status checked on its own, so the function named is the one
        # that failed (an FMU in its error state fails every later call)
        if not live[0]:
            freed()
        st = set_time(comp, t)
        if st > 1 or st < 0:
            failed('fmi2SetTime', st, t)
        if nx:
            xv[:] = x
            st = set_states(comp, xp, nx)
            if st > 1 or st < 0:
                failed('fmi2SetContinuousStates', st, t)
        if ncu:
            uv[:] = u[cidx_a] if ncu < nu else u
            st = set_real(comp, uvr_p, ncu, up)
            if st > 1 or st < 0:
                failed('fmi2SetReal', st, t)

    keep = (uvr,)       # the value-reference arrays must outlive the block
    # events: state events (indicators), time events, and step events (an
    # event asked by fmi2CompletedIntegratorStep, or a discrete input that
    # changed: it can be set only in event mode)
    # (the params alone need no events: the kernels give them to the FMU)
    has_events = (bool(nz) or first_time_event[0] is not None or bool(din_v) or cis_needed
                  or bool(sched))
    din_labels = [loop_name(names, v.name) for v in din_v]
    term_asked = [False]
    cis_flags = np.zeros(2, dtype=np.intc)
    get_ind = f['fmi2GetEventIndicators'] if nz else None
    zbuf = np.zeros(max(nz, 1))
    zv, zp, zz = zbuf[:nz], zbuf.ctypes.data, np.zeros(nz)
    ind_labels = [f'event indicator {k}' for k in range(nz)]

    def fetch(fn, fname, ptr, n, view, zeros, what, labels, t, x, u):
        # one FMI getter at (t, x, u) set before: its status and its values
        # checked (v.dot(0) is 0 unless v has a NaN or an inf)
        st = fn(comp, ptr, n)
        if st > 1 or st < 0:
            failed(fname, st, t)
        if view.dot(zeros) != 0.0:
            non_finite(t, x, u, what, view, labels)

    def indicators(t, x, u, z):
        set_inputs(t, x, u)
        fetch(get_ind, 'fmi2GetEventIndicators', zp, nz, zv, zz, 'event indicators',
              ind_labels, t, x, u)
        z[:] = zv

    def discrete_values(t, u):
        """The discrete inputs of ``u`` as the FMU takes them (checked)."""
        vals = np.asarray(u, dtype=float)[didx_a]
        for v, lab, val in zip(din_v, din_labels, vals):
            if not np.isfinite(val):
                raise FMUValueError(f"fmu_plant: the discrete input {lab!r} of block "
                                    f"{name!r} is {val} at t = {float(t):.9g}", path=spath)
            if v.type != 'Real' and abs(val - round(val)) > 1e-9:
                raise FMUValueError(
                    f"fmu_plant: the {v.type} input {lab!r} of block {name!r} must be a "
                    f"whole number" + (" (0 or 1)" if v.type == 'Boolean' else "")
                    + f", got {val!r} at t = {float(t):.9g}", path=spath)
            if v.type == 'Boolean' and round(val) not in (0, 1):
                raise FMUValueError(
                    f"fmu_plant: the Boolean input {lab!r} of block {name!r} must be 0 or "
                    f"1, got {val!r} at t = {float(t):.9g}", path=spath)
        return vals

    def step(t, x, u):
        # a step event: a discrete input that changed (it is set at the
        # event), or fmi2CompletedIntegratorStep asking for one
        want = bool(din_v) and bool(np.any(discrete_values(t, u) != dlast))
        if cis_needed:
            set_inputs(t, x, u)
            inst.call('fmi2CompletedIntegratorStep', 1, cis_flags.ctypes.data,
                      cis_flags[1:].ctypes.data, time=t)
            want = want or bool(cis_flags[0])
            if cis_flags[1]:
                term_asked[0] = True
                want = True
        return want

    def event(t, x, u, time_event=False):
        # FMI 2.0 event mode: the values at the event (left limits) set, the
        # discrete inputs and the scheduled tunable parameters set, the
        # discrete states iterated until settled, the states read again
        set_inputs(t, x, u)
        dirty[0] = True
        inst.call('fmi2EnterEventMode', time=t)
        if time_event:
            for ts, vals in sched:
                if abs(ts - t) <= 1e-12 * (1.0 + abs(t)):
                    inst.set_values([(pmap[k], val) for k, val in vals.items()])
                    current.update(vals)
        if din_v:
            vals = discrete_values(t, u)
            inst.set_values(zip(din_v, [bool(round(v)) if w.type == 'Boolean' else
                                        int(round(v)) if w.type != 'Real' else float(v)
                                        for v, w in zip(vals, din_v)]))
            dlast[:] = vals
        info = inst.event_iteration()
        if info.terminateSimulation or term_asked[0]:
            return EventResult(terminate=True)
        inst.call('fmi2EnterContinuousTimeMode', time=t)
        dirty[0] = False
        xnew = None
        if nx:
            st = f['fmi2GetContinuousStates'](comp, xp, nx)
            if st > 1 or st < 0:
                failed('fmi2GetContinuousStates', st, t)
            xnew = xv.copy()
        return EventResult(x=xnew, next_time=(float(info.nextEventTime)
                                              if info.nextEventTimeDefined else None))

    dirty = [False]               # an FMI call failed in event mode: reset next time
    synced = [None]               # the params tuple the FMU was last given

    def apply_params(t0, p, run_start):
        # give the FMU the values of p: a changed fixed parameter -- and, at
        # the start of a run, an FMU whose discrete states may have moved
        # (events), or one left in event mode by a failure -- need fmi2Reset
        # and initialization again; changed tunable ones are set in event mode
        if not live[0]:
            freed()
        target = {k: float(getattr(p, k)) for k in pmap}
        changed = {k: v for k, v in target.items() if v != current[k]}
        fixed = [k for k in changed if pmap[k].variability != 'tunable']
        if fixed or dirty[0] or (run_start and has_events and (changed or not fresh[0])):
            try:
                inst.call('fmi2Reset')
            except FMUCallError as exc:
                why = (f"its fixed parameters {fixed} changed" if fixed else
                       "it has events, so it must start each run from its initial "
                       "discrete states")
                raise FMUError(
                    f"fmu_plant: the FMU {spath!r} of block {name!r} needs fmi2Reset for "
                    f"this run ({why}), but its fmi2Reset failed ({exc}); make the block "
                    f"again with fmu_plant() for each run", path=spath) from None
            current.update(target)
            dirty[0] = False
            initialize()
        elif changed:
            dirty[0] = True
            st = set_time(comp, float(t0))
            if st > 1 or st < 0:
                failed('fmi2SetTime', st, t0)
            inst.call('fmi2EnterEventMode', time=t0)
            inst.set_values([(pmap[k], v) for k, v in changed.items()])
            current.update(changed)
            info = inst.event_iteration()
            if info.terminateSimulation:
                raise FMUError(f"fmu_plant: the FMU {spath!r} of block {name!r} asks to "
                               f"terminate after its parameters {sorted(changed)} were set",
                               path=spath)
            inst.call('fmi2EnterContinuousTimeMode', time=t0)
            dirty[0] = False
        synced[0] = p

    def sync(p):
        # the kernels give the FMU their params -- in a run (where an FMU
        # with events already had them from start), a linearization,
        # python-control's own runs; a tuple seen last is not compared again
        if p is not synced[0] and pmap:
            apply_params(0.0 if not np.isfinite(start_time) else start_time, p, False)

    def start(t0, p):
        # a run starts from the FMU's initial discrete states with the run's
        # params: the first one finds the FMU just initialized
        apply_params(t0, p, True)
        fresh[0] = False
        term_asked[0] = False
        return first_time_event[0]

    def derivatives(t, x, u, dx):
        set_inputs(t, x, u)
        fetch(get_der, 'fmi2GetDerivatives', dxp, nx, dxv, zx, 'derivatives of the states',
              state_labels, t, x, u)
        dx[:] = dxv

    # outputs that are states are read from x directly (exact and pure)
    state_vr = {v.valueReference: i for i, v in enumerate(states_v)}
    out_idx = [state_vr.get(v.valueReference) for v in out_v]
    if ny and all(i is not None for i in out_idx) and all(v.type == 'Real' for v in out_v):
        idx = np.array(out_idx)

        def outputs(t, x, u, y):
            y[:] = x[idx]
        feedthrough = False
    else:
        # Real outputs are read with fmi2GetReal, Integer, Enumeration and
        # Boolean ones with their own functions, and all given to the loop
        # as floats
        groups = []
        for fname, types, ctype in (('fmi2GetReal', ('Real',), ctypes.c_double),
                                    ('fmi2GetInteger', ('Integer', 'Enumeration'),
                                     ctypes.c_int),
                                    ('fmi2GetBoolean', ('Boolean',), ctypes.c_int)):
            sel = [i for i, v in enumerate(out_v) if v.type in types]
            if sel:
                vr = (ctypes.c_uint * len(sel))(*[out_v[i].valueReference for i in sel])
                buf = (ctype * len(sel))()
                groups.append((f[fname], fname, vr, buf, np.array(sel), len(sel)))
        keep = keep + tuple(groups)

        def outputs(t, x, u, y):
            set_inputs(t, x, u)
            for fn, fname, vr, buf, sel, n in groups:
                st = fn(comp, vr, n, buf)
                if st > 1 or st < 0:
                    failed(fname, st, t)
                y[sel] = np.ctypeslib.as_array(buf)
            if y.dot(zy) != 0.0:
                non_finite(t, x, u, 'outputs', y, output_labels)
    if not (ny and all(i is not None for i in out_idx)
            and all(v.type == 'Real' for v in out_v)):
        # feedthrough from ModelStructure/Outputs dependencies (absent: all inputs)
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        ft = np.ones((ny, nu), dtype=bool)
        for i, v in enumerate(out_v):
            d = deps.get(v.name)
            if d is not None:
                names_d = {w.name for w in d}
                ft[i] = [w.name in names_d for w in in_v]
        feedthrough = ft if ft.any() else False

    notes = ''
    if unexposed:
        notes = 'not exposed as block signals: ' + '; '.join(
            f'{k} ({v})' for k, v in unexposed.items())
    calls = _FMUCalls(derivatives, outputs, nx, nu, ny, keep)
    calls.sync = sync
    get_dd = f.get('fmi2GetDirectionalDerivative')
    use_dd = bool(md.modelExchange.providesDirectionalDerivative) and get_dd is not None
    if use_dd:
        # rows: the state derivatives, then the Real outputs; columns: the
        # states, then the continuous inputs (discrete inputs and non-Real
        # outputs have zero derivatives between events)
        der_vr = [d.variable.valueReference for d in md.derivatives]
        yreal = [i for i, v in enumerate(out_v) if v.type == 'Real']
        unk = (ctypes.c_uint * max(nx + len(yreal), 1))(
            *(der_vr + [out_v[i].valueReference for i in yreal]))
        kn = (ctypes.c_uint * max(nx + ncu, 1))(
            *([v.valueReference for v in states_v] + [v.valueReference for v in cin_v]))
        nunk, nkn = nx + len(yreal), nx + ncu
        seed = np.zeros(max(nkn, 1))
        col = np.zeros(max(nunk, 1))
        seed_p, col_p = seed.ctypes.data, col.ctypes.data
        ucols = np.concatenate([np.arange(nx), nx + cidx_a]).astype(int)
        yrows = np.array(yreal, dtype=int)

        def dd_jacobian(t, x, u):
            set_inputs(t, x, u)
            J = np.zeros((nx + ny, nx + nu))
            for j in range(nkn):
                seed[:] = 0.0
                seed[j] = 1.0
                st = get_dd(comp, unk, nunk, kn, nkn, seed_p, col_p)
                if st > 1 or st < 0:
                    failed('fmi2GetDirectionalDerivative', st, t)
                J[:nx, ucols[j]] = col[:nx]
                J[nx + yrows, ucols[j]] = col[nx:nunk]
            if not np.all(np.isfinite(J)):
                non_finite(t, x, u, 'directional derivatives', J.ravel(),
                           [f'J[{i}, {k}]' for i in range(J.shape[0])
                            for k in range(J.shape[1])])
            return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]
        calls.jacobian = dd_jacobian
        keep = keep + (unk, kn)
        calls._keep = keep
    if has_events:
        calls.indicators, calls.event, calls.start = indicators, event, start
        calls.step = step
    try:
        sys = FMUBlock(
            _fmu_update if nx else None, _fmu_output,
            inputs=[loop_name(names, v.name) for v in in_v],
            outputs=output_labels,
            states=state_labels if nx else None,
            constants={'fmu': calls}, x0=x0, feedthrough=feedthrough,
            jacobian=_fmu_jacobian, name=name,
            jacobian_kind='directional-derivative' if use_dd else 'central-difference',
            params={k: ParamSpec(v, BoundedParam(k, *bounds(pmap[k])),
                                 doc=(f"{pmap[k].description}; " if pmap[k].description
                                      else '') + f"{pmap[k].variability} FMU parameter")
                    for k, v in current.items()},
            events=Events(_fmu_indicators if nz else None, n=nz, update=_fmu_event,
                          start=_fmu_start, times=[t for t, _ in sched],
                          step=_fmu_step if (din_v or cis_needed) else None)
            if has_events else None,
            doc={'summary': f'Model Exchange FMU {md.modelName!r}',
                 'equations': 'the FMU\'s fmi2GetDerivatives / fmi2GetReal',
                 **({'notes': notes} if notes else {})})
    except BaseException:
        inst.free()
        raise
    sys._fmu_instance = inst
    sys._fmu_md = md
    sys._fmu_mapping = dict(names)
    sys._fmu_init = initialize
    sys._fmu_unexposed = dict(unexposed)
    sys._fmu_types = {loop_name(names, v.name): v.type for v in list(in_v) + list(out_v)}
    sys._fmu_discrete = list(din_labels)
    # what it takes to make the block again from the file (copy, pickle)
    sys._fmu_spec = {
        'path': spath, 'guid': md.guid, 'mapping': dict(names),
        'parameters': {v.name: val for v, val in par_items},
        'start_values': {v.name: val for v, val in sv_items},
        'name': name, 'inputs': [v.name for v in in_v], 'outputs': [v.name for v in out_v],
        'strict': bool(strict), 'start_time': start_time,
        'schedule': [(t, dict(vals)) for t, vals in sched]}
    return sys


def _rebuild_fmu_block(spec, extras=None):
    """An :class:`FMUBlock` made again from its FMU file (copy and unpickle)."""
    spec = dict(spec)
    path, guid = spec.pop('path'), spec.pop('guid', None)
    lib = load(path)
    try:
        if guid is not None and lib.md.guid != guid:
            raise FMULoadError(
                path, f"has changed since the block was made (its guid is now "
                f"{lib.md.guid!r}, was {guid!r}); make the block again with fmu_plant()",
                who='fmu_plant')
        block = _make_block(lib, spec['mapping'], spec['parameters'], spec['start_values'],
                            spec['name'], spec['inputs'], spec['outputs'], spec['strict'],
                            spec['start_time'], spec.get('schedule'))
    finally:
        lib.release()
    for key, value in (extras or {}).items():
        if key == 'x0':
            value = np.array(value, dtype=float).reshape(-1)
            if value.shape != block.x0.shape:
                continue
            value.setflags(write=False)
        setattr(block, key, value)
    return block


def _no_sync(p):
    pass


class _FMUCalls:
    """The FMU's right-hand side and outputs on plain arrays (Python only:
    the calls go through ctypes)."""

    def __init__(self, derivatives, outputs, nx, nu, ny, keep):
        self.derivatives, self.outputs = derivatives, outputs
        self.indicators = self.event = self.start = self.step = None
        self.sync = _no_sync
        self.nx, self.nu, self.ny = nx, nu, ny
        self._keep = keep

    def jacobian(self, t, x, u):
        """Central differences of the FMU's derivatives and outputs."""
        nx, nu, ny = self.nx, self.nu, self.ny
        eps = np.finfo(float).eps ** (1 / 3)
        dx_p, dx_m = np.empty(nx), np.empty(nx)
        y_p, y_m = np.empty(ny), np.empty(ny)
        A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
        C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
        for which, z, n in (('x', x, nx), ('u', u, nu)):
            for k in range(n):
                h = eps * max(1.0, abs(z[k]))
                zp, zm = z.copy(), z.copy()
                zp[k] += h
                zm[k] -= h
                xa, ua = (zp, u) if which == 'x' else (x, zp)
                xb, ub = (zm, u) if which == 'x' else (x, zm)
                if nx:
                    self.derivatives(t, xa, ua, dx_p)
                    self.derivatives(t, xb, ub, dx_m)
                    (A if which == 'x' else B)[:, k] = (dx_p - dx_m) / (2 * h)
                if ny:
                    self.outputs(t, xa, ua, y_p)
                    self.outputs(t, xb, ub, y_m)
                    (C if which == 'x' else D)[:, k] = (y_p - y_m) / (2 * h)
        return A, B, C, D


def _fmu_update(t, x, u, p, dx):
    p.fmu.sync(p)
    p.fmu.derivatives(t, x, u, dx)


def _fmu_output(t, x, u, p, y):
    p.fmu.sync(p)
    p.fmu.outputs(t, x, u, y)


def _fmu_jacobian(t, x, u, p):
    p.fmu.sync(p)
    return p.fmu.jacobian(t, x, u)


def _fmu_indicators(t, x, u, p, z):
    p.fmu.indicators(t, x, u, z)


def _fmu_event(t, x, u, p, info):
    return p.fmu.event(t, x, u, info.time_event)


def _fmu_start(t0, x0, p):
    return p.fmu.start(t0, p)


def _run_time_params(md, names, par_items):
    """``({param name: variable}, {param name: value})``: the FMU's Real
    parameters under their loop names (those that are identifiers), at the
    values given in ``parameters`` or their start values."""
    given = {v.name: val for v, val in par_items}
    pmap, values = {}, {}
    for v in md.modelVariables:
        if v.causality != 'parameter' or v.type != 'Real':
            continue
        key = loop_name(names, v.name) or v.name
        if not key.isidentifier() or key == 'fmu':
            continue
        if v.name in given:
            val = float(given[v.name])
        elif v.start is not None:
            val = float(v.start)
        else:
            continue
        pmap[key], values[key] = v, val
    return pmap, values


def _schedule(schedule, pmap, spath):
    """``[(time, {param: value})]`` checked: sorted finite times, tunable
    Real parameters with finite values."""
    if schedule is None:
        return []
    try:
        entries = [(t, vals) for t, vals in schedule]
    except (TypeError, ValueError):
        raise FMUValueError(f"fmu_plant: schedule must be a list of (time, {{parameter: "
                            f"value}}) pairs, got {schedule!r}", path=spath) from None
    out = []
    for t, vals in entries:
        t = _number('a schedule time', t)
        if not isinstance(vals, dict) or not vals:
            raise FMUValueError(f"fmu_plant: schedule entry at t = {t:g} must give a "
                                f"non-empty dict of parameter values, got {vals!r}",
                                path=spath)
        checked = {}
        for key, val in vals.items():
            v = pmap.get(key)
            if v is None:
                raise FMUValueError(f"fmu_plant: schedule at t = {t:g}: {key!r} is not a "
                                    f"Real parameter of the FMU {spath!r} (they are "
                                    f"{sorted(pmap)})", path=spath)
            if v.variability != 'tunable':
                raise FMUValueError(
                    f"fmu_plant: schedule at t = {t:g}: parameter {key!r} of the FMU "
                    f"{spath!r} is {v.variability}, so it cannot change during a run (only "
                    f"tunable parameters can; give it in params= of simulate for a whole "
                    f"run)", path=spath)
            checked[key] = _number(f'schedule[{t:g}][{key!r}]', val)
            outside = out_of_bounds(v, checked[key])
            if outside:
                raise FMUValueError(f"fmu_plant: schedule at t = {t:g}: {key!r} is "
                                    f"{outside}", path=spath)
        out.append((t, checked))
    times = [t for t, _ in out]
    if times != sorted(times) or len(set(times)) != len(times):
        raise FMUValueError(f"fmu_plant: schedule times must increase, got {times}",
                            path=spath)
    return out


def _fmu_step(t, x, u, p):
    return p.fmu.step(t, x, u)


#: FMI 2.0 types that can be block signals (given to the loop as floats)
_NUMERIC = ('Real', 'Integer', 'Enumeration', 'Boolean')


def _continuous_input(v):
    """A Real input of continuous variability: set at every evaluation (the
    others only in event mode)."""
    return v.type == 'Real' and v.variability == 'continuous'


def _start_value(v):
    """The start value of an input as a float (0 when it declares none)."""
    if v.start is None:
        return 0.0
    if v.type == 'Boolean':
        return 1.0 if str(v.start).lower() in ('true', '1') else 0.0
    return float(v.start)


class FMUBlock(Block):
    """A Model Exchange FMU as an :class:`nfblocks.Block` (made by
    :func:`fmu_plant`).  Its kernels call the FMU through ctypes, so it runs
    on the scheduled and python-control backends (numba cannot compile
    it).

    Copies and pickles are made by loading the FMU file again with the same
    arguments (``copy.copy``, ``copy.deepcopy``, ``pickle``, and so
    :func:`control.interconnect`, which copies a system listed twice): each
    copy has its own FMU instance, keeps the block's name, signal names and
    ``x0``, and needs the FMU file to be still there, unchanged (same guid),
    when it is made or unpickled.
    """

    compilable = False

    @property
    def fmu(self):
        """The FMU instance (``plant.fmu.free()`` releases it early;
        otherwise it is freed with the block)."""
        return self._fmu_instance

    @property
    def model_description(self):
        """fmpy's model description of the FMU."""
        return self._fmu_md

    @property
    def mapping(self):
        """FMU variable name -> loop signal name."""
        return dict(self._fmu_mapping)

    @property
    def path(self):
        """The FMU file (absolute path)."""
        return self._fmu_spec['path']

    @property
    def unexposed(self):
        """FMU inputs and outputs that are not block signals -> why (String
        variables: an input keeps its start value)."""
        return dict(self._fmu_unexposed)

    @property
    def signal_types(self):
        """Block input and output label -> the FMU variable's type
        (``'Real'``, ``'Integer'``, ``'Enumeration'``, ``'Boolean'``); all are
        floats in the loop (a Boolean is 0.0 or 1.0)."""
        return dict(self._fmu_types)

    @property
    def discrete_inputs(self):
        """The block inputs set only in event mode (discrete Real, Integer,
        Enumeration and Boolean inputs of the FMU): a change of one is
        taken at the end of the solver step that sees it (a step event), or
        at the event that made it."""
        return list(self._fmu_discrete)

    def _jitted(self):
        # the kernels call the FMU through ctypes closures, which numba
        # cannot compile: the Python kernels, without a compile attempt
        # (whose error would keep the block's frames, and so the FMU, alive)
        if self._jit is None:
            self._jit = Jitted(self._kernel_update, self._kernel_output, False,
                               'an FMU block calls its FMU through ctypes, which numba '
                               'cannot compile')
        return self._jit

    def reset(self):
        """Reset the FMU (fmi2Reset) and initialize it again with the same
        values; returns (and declares) the FMU's initial state."""
        self._fmu_instance.call('fmi2Reset')
        x0 = self._fmu_init()
        x0 = np.array(x0, dtype=float)
        x0.setflags(write=False)
        self.x0 = x0
        return x0

    # ------------------------------------------------------ copy and pickle
    def _fmu_extras(self):
        """What a copy keeps of this block beyond the constructor arguments."""
        return {'name': self.name, 'x0': np.array(self.x0),
                'input_index': dict(self.input_index),
                'output_index': dict(self.output_index),
                'state_index': dict(self.state_index)}

    def __reduce__(self):
        return (_rebuild_fmu_block, (dict(self._fmu_spec), self._fmu_extras()))

    def __copy__(self):
        return _rebuild_fmu_block(self._fmu_spec, self._fmu_extras())

    def __deepcopy__(self, memo):
        new = _rebuild_fmu_block(_copy.deepcopy(self._fmu_spec, memo),
                                 _copy.deepcopy(self._fmu_extras(), memo))
        memo[id(self)] = new
        return new
