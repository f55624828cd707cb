"""A Model Exchange FMU as a python-control block: :func:`fmu_plant`, its
argument handling, and :class:`FMUBlock` (the FMU itself, its calls and
events, are :class:`~nfblocks.fmu._model.FMUModel`)."""

from __future__ import annotations

import copy as _copy

import numpy as np

from ._fmi import FMULoadError, FMUValueError, load
from ._model import FMUModel
from ._names import (BoundedParam, article, bounds, loop_name, out_of_bounds,
                     resolve_mapping, settable)
from .._checks import real
from ..blocks._block import Block, ParamSpec
from ..blocks._events import Events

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


def _why_not(v, causality):
    """Why variable ``v`` cannot be a block signal (None: it can)."""
    if v.type not in _NUMERIC:
        return (f"{article(v.type)} {v.type} {causality}: only numeric (Real, Integer, "
                "Enumeration, Boolean) variables can be block signals")
    return None


def _pick(lib, names, given, causality, what, unexposed):
    """The variables of ``causality`` that are block signals: those named in
    ``given`` (FMU or mapped names), or by default every numeric one in the
    FMU's order (the others go into ``unexposed`` with the reason)."""
    spath = lib.path
    if given is None:
        vs = []
        for v in lib.md.modelVariables:
            if v.causality != causality or loop_name(names, v.name) is None:
                continue
            reason = _why_not(v, causality)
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
        reason = _why_not(lib.variables[key], causality)
        if reason is not None:
            raise FMUValueError(
                f"fmu_plant: {what}: {g!r} cannot be a block {causality} of the FMU "
                f"{spath!r}: it is {reason}"
                + ("; give its value in start_values instead" if causality == 'input'
                   else ""), path=spath)
        vs.append(lib.variables[key])
    return vs


def _make_block(lib, mapping, parameters, start_values, name, inputs, outputs, strict,
                start_time, schedule=None):
    """The :class:`FMUBlock` of a loaded FMU file, from the arguments of
    :func:`fmu_plant` (checked here, in this order)."""
    md = lib.md
    spath = lib.path
    if name is not None and (not isinstance(name, str) or not name):
        raise FMUValueError(f"fmu_plant: name must be a non-empty str, got {name!r}")
    start_time = _number('start_time', start_time)
    if md.modelExchange is None:
        _refuse(spath, "has no Model Exchange interface")
    if strict and md.modelExchange.needsCompletedIntegratorStep:
        _refuse(spath, "does not declare completedIntegratorStepNotNeeded=\"true\" "
                "(it may need fmi2CompletedIntegratorStep after every integrator step)")
    names = resolve_mapping(lib, mapping)
    states_v = [d.variable.derivative for d in md.derivatives]
    if any(s is None for s in states_v):
        raise FMULoadError(spath, "lists a derivative without a state", who='fmu_plant')
    unexposed = {}
    in_v = _pick(lib, names, inputs, 'input', 'inputs', unexposed)
    out_v = _pick(lib, names, outputs, 'output', 'outputs', unexposed)
    par_items = settable(lib, parameters, names, 'parameters')
    sv_items = settable(lib, start_values, names, 'start_values')
    pmap, current = _run_time_params(md, names, par_items)
    sched = _schedule(schedule, pmap, spath)
    model = FMUModel(lib, name, names, states_v, in_v, out_v, pmap, current, par_items,
                     sv_items, sched, start_time)
    # what it takes to make the block again from the file (copy, pickle)
    spec = {
        'path': spath, 'guid': md.guid, 'mapping': dict(names),
        'parameters': {v.name: val for v, val in par_items},
        'start_values': {v.name: val for v, val in sv_items},
        'name': name, 'inputs': [v.name for v in in_v], 'outputs': [v.name for v in out_v],
        'strict': bool(strict), 'start_time': start_time,
        'schedule': [(t, dict(vals)) for t, vals in sched]}
    try:
        return FMUBlock(model, spec, unexposed)
    except BaseException:
        model.inst.free()
        raise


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
        if not key.isidentifier() or key == 'fmu':     # 'fmu': reserved (the block's
            continue                                   # attribute is its instance)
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


#: FMI 2.0 types that can be block signals (given to the loop as floats)
_NUMERIC = ('Real', 'Integer', 'Enumeration', 'Boolean')


class FMUBlock(Block):
    """A Model Exchange FMU as an :class:`nfblocks.Block` (made by
    :func:`fmu_plant`).  Its kernels call the FMU through ctypes, so it
    declares ``compilable = False``: it runs on the scheduled and
    python-control backends, its kernels as Python (numba cannot compile
    them).

    Copies and pickles are made by loading the FMU file again with the same
    arguments (``copy.copy``, ``copy.deepcopy``, ``pickle``, and so
    :func:`control.interconnect`, which copies a system listed twice): each
    copy has its own FMU instance, keeps the block's name, signal names and
    ``x0``, and needs the FMU file to be still there, unchanged (same guid),
    when it is made or unpickled.

    Parameters
    ----------
    model : nfblocks.fmu._model.FMUModel
        The FMU instance, initialized; its methods are the block's kernels,
        Jacobian and events.
    spec : dict
        The checked arguments of :func:`fmu_plant` (path, guid, mapping,
        parameters, ...): what a copy is made from.
    unexposed : dict
        FMU inputs and outputs that are not block signals -> why.
    """

    compilable = False

    def __init__(self, model, spec, unexposed):
        self._fmu_model = model
        self._fmu_spec = spec
        self._fmu_unexposed = dict(unexposed)
        md, pmap = model.md, model.pmap
        notes = ''
        if unexposed:
            notes = 'not exposed as block signals: ' + '; '.join(
                f'{k} ({v})' for k, v in unexposed.items())
        super().__init__(
            model.update if model.nx else None, model.output,
            inputs=model.input_labels, outputs=model.output_labels,
            states=model.state_labels if model.nx else None,
            x0=model.x0, feedthrough=model.feedthrough,
            jacobian=model.jacobian, name=spec['name'],
            jacobian_kind='directional-derivative' if model.use_dd else 'central-difference',
            params={k: ParamSpec(v, BoundedParam(k, *bounds(pmap[k])),
                                 doc=(f"{pmap[k].description}; " if pmap[k].description
                                      else '') + f"{pmap[k].variability} FMU parameter")
                    for k, v in model.current.items()},
            events=Events(model.indicators if model.nz else None, n=model.nz,
                          update=model.event, start=model.start,
                          times=[t for t, _ in model.schedule],
                          step=model.step if (model.din or model.cis_needed) else None)
            if model.has_events else None,
            doc={'summary': f'Model Exchange FMU {md.modelName!r}',
                 'equations': 'the FMU\'s fmi2GetDerivatives / fmi2GetReal',
                 **({'notes': notes} if notes else {})})

    @property
    def fmu(self):
        """The FMU instance (``plant.fmu.free()`` releases it early;
        otherwise it is freed with the block)."""
        return self._fmu_model.inst

    @property
    def model_description(self):
        """fmpy's model description of the FMU."""
        return self._fmu_model.md

    @property
    def mapping(self):
        """FMU variable name -> loop signal name."""
        return dict(self._fmu_spec['mapping'])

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
        model = self._fmu_model
        return {lab: v.type for lab, v in zip(model.input_labels + model.output_labels,
                                              model.inputs + model.outputs)}

    @property
    def discrete_inputs(self):
        """The block inputs set only in event mode (discrete Real, Integer,
        Enumeration and Boolean inputs of the FMU): a change of one is
        taken at the end of the solver step that sees it (a step event), or
        at the event that made it."""
        return list(self._fmu_model.discrete_labels)

    def reset(self):
        """Reset the FMU (fmi2Reset) and initialize it again with the same
        values; returns (and declares) the FMU's initial state."""
        x0 = np.array(self._fmu_model.reset(), dtype=float)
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
