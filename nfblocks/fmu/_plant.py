"""A Model Exchange FMU as a continuous python-control block."""

from __future__ import annotations

import ctypes

import numpy as np

from ._fmi import ME, FMUError, Instance, load
from ._names import loop_name, resolve_mapping, settable
from ..blocks._block import Block

__all__ = ['fmu_plant']


def _refuse(path, why):
    raise ValueError(
        f"fmu_plant: the FMU {path!r} {why}. fmu_plant() wraps only Model Exchange FMUs "
        "without events (a pure right-hand side); simulate this FMU as a Co-Simulation "
        "FMU with nfblocks.cosimulate() instead, where the FMU handles its own events")


def fmu_plant(path, *, mapping=None, parameters=None, start_values=None, name='plant',
              inputs=None, outputs=None, strict=False, start_time=0.0):
    """Wrap a Model Exchange FMU (FMI 2.0, no events) as a continuous block.

    The block's dynamics are the FMU's state derivatives: every evaluation
    sets time, continuous states and inputs, then calls
    ``fmi2GetDerivatives`` (or ``fmi2GetReal`` for outputs), so the block is
    pure — the result depends only on ``(t, x, u)`` and nothing the FMU keeps
    changes between calls.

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
        mapped name), e.g. ``parameters={'m2': 0.8}``.  Parameters are fixed
        for the life of the block.
    name : str, optional
        System name (default ``'plant'``).
    inputs, outputs : list of str, optional
        FMU variable names (or mapped names) to expose as block inputs and
        outputs, in this order.  Default: every variable of causality input
        (output) in the FMU's order.
    strict : bool, optional
        If True, refuse every FMU that does not declare
        ``completedIntegratorStepNotNeeded="true"``.  Default False: such an
        FMU is accepted when a probe call of ``fmi2CompletedIntegratorStep``
        after initialization asks for no event (**Reading**: many tools
        leave the flag at its default although their models do not need the
        call; a pure block cannot make that call during integration).
    start_time : float, optional
        Time passed to ``fmi2SetupExperiment`` (default 0).

    Returns
    -------
    sys : FMUBlock
        An :class:`nfblocks.Block` declaring ``x0`` (the FMU's initial
        states), ``feedthrough`` (from the FMU's ModelStructure) and a
        Jacobian; also ``fmu`` (the instance; ``sys.fmu.free()`` releases it
        early, otherwise it is freed with the block), ``reset()``
        (re-initialize the FMU with the same parameters),
        ``model_description`` and ``mapping``.  **Reading:** the Jacobian is taken by central
        differences of the FMU's derivatives and outputs (the FMU's own
        directional derivatives, optional in FMI 2.0, are not used), so it is
        accurate to about 1e-8 relative, not to round-off like the analytic
        Jacobians of the Python blocks.

    Raises
    ------
    ValueError
        Not an FMI 2.0 Model Exchange FMU, or one that needs events (event
        indicators, time events, completedIntegratorStep): the message says
        which and points to :func:`nfblocks.cosimulate`.

    Notes
    -----
    ==========  =================================  =========================
    kind        bundled FMU (default mapping)      any FMU
    ==========  =================================  =========================
    states      ``q[i]``, ``dq[i]``                its continuous states
    inputs      ``tau[i]``, ``tau_d[i]``           its Real inputs
    outputs     ``q[i]``, ``dq[i]``                its Real outputs
    parameters  ``m1, m2, a1, a2, g`` (eq. 11)     its parameters
    ==========  =================================  =========================

    Examples
    --------
    >>> from nfblocks.fmu import bundled_arm_fmu, fmu_plant
    >>> plant = fmu_plant(bundled_arm_fmu(), parameters={'m2': 0.8})
    >>> plant.input_labels
    ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']
    """
    lib = load(path)
    md = lib.md
    spath = lib.path
    if md.modelExchange is None:
        _refuse(spath, "has no Model Exchange interface")
    if md.numberOfEventIndicators:
        _refuse(spath, f"has {md.numberOfEventIndicators} event indicator(s) (state events)")
    cis_needed = bool(md.modelExchange.needsCompletedIntegratorStep)
    if strict and cis_needed:
        _refuse(spath, "does not declare completedIntegratorStepNotNeeded=\"true\" "
                "(it may need fmi2CompletedIntegratorStep after every integrator step)")
    names = resolve_mapping(lib, mapping)
    states_v = [d.variable.derivative for d in md.derivatives]
    if any(s is None for s in states_v):
        raise ValueError(f"fmu_plant: the FMU {spath!r} lists a derivative without a state")
    nx = len(states_v)

    def pick(given, causality, what):
        if given is None:
            vs = [v for v in md.modelVariables if v.causality == causality
                  and loop_name(names, v.name) is not None]
        else:
            rev = {loop_name(names, k): k for k in lib.variables}
            vs = []
            for g in given:
                key = g if g in lib.variables else rev.get(g)
                if key is None or lib.variables[key].causality != causality:
                    raise ValueError(
                        f"fmu_plant: {what} must name {causality} variables of the FMU, got {g!r}")
                vs.append(lib.variables[key])
        bad = [v.name for v in vs if v.type != 'Real']
        if bad:
            raise ValueError(
                f"fmu_plant: {what} {bad} are not Real; only Real inputs and outputs can "
                "be block signals (map them to None to leave them at their start values)")
        return vs

    in_v = pick(inputs, 'input', 'inputs')
    out_v = pick(outputs, 'output', 'outputs')
    items = settable(lib, parameters, names, 'parameters') + \
        settable(lib, start_values, names, 'start_values')

    inst = Instance(lib, ME, name)

    def initialize():
        inst.setup_and_initialize(start_time, items)
        info = inst.event_iteration()
        if info.terminateSimulation:
            raise FMUError('fmi2NewDiscreteStates', 3, start_time,
                           ['the FMU asked to terminate at initialization'], inst.name)
        if info.nextEventTimeDefined:
            _refuse(spath, f"schedules a time event (at t = {info.nextEventTime:g})")
        inst.call('fmi2EnterContinuousTimeMode')
        if cis_needed:
            enter, term = np.zeros(1, dtype=np.intc), np.zeros(1, dtype=np.intc)
            inst.call('fmi2CompletedIntegratorStep', 1, enter.ctypes.data, term.ctypes.data)
            if enter[0] or term[0]:
                _refuse(spath, "asks for an event from fmi2CompletedIntegratorStep")
        x = np.empty(nx)
        if nx:
            inst.call('fmi2GetContinuousStates', x.ctypes.data, nx)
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
    get_real = f['fmi2GetReal']
    nu, ny = len(in_v), len(out_v)
    xbuf = np.zeros(max(nx, 1))
    ubuf = np.zeros(max(nu, 1))
    dxbuf = np.zeros(max(nx, 1))
    ybuf = np.zeros(max(ny, 1))
    xp, up, dxp, yp = (b.ctypes.data for b in (xbuf, ubuf, dxbuf, ybuf))
    uvr = (ctypes.c_uint * nu)(*[v.valueReference for v in in_v]) if nu else None
    yvr = (ctypes.c_uint * ny)(*[v.valueReference for v in out_v]) if ny else None
    uvr_p = ctypes.addressof(uvr) if nu else None
    yvr_p = ctypes.addressof(yvr) if ny else None

    live = inst.live   # [True] until the instance is freed

    def fail(t, x, u, what):
        """Find the failing call (the block is pure, so the calls can be repeated)."""
        if not live[0]:
            raise RuntimeError(f"fmu_plant: the FMU instance of block {name!r} was freed")
        xbuf[:nx] = x
        if nu:
            ubuf[:nu] = u
        calls = [('fmi2SetTime', lambda: set_time(comp, t)),
                 ('fmi2SetContinuousStates', lambda: set_states(comp, xp, nx) if nx else 0),
                 ('fmi2SetReal', lambda: set_real(comp, uvr_p, nu, up) if nu else 0)]
        calls.append(('fmi2GetDerivatives', lambda: get_der(comp, dxp, nx)) if what == 'der'
                     else ('fmi2GetReal', lambda: get_real(comp, yvr_p, ny, yp) if ny else 0))
        for fname, call in calls:
            st = call()
            if st > 1:
                raise FMUError(fname, st, float(t), inst.log, inst.name)
        raise FMUError(what, 3, float(t), inst.log, inst.name)  # pragma: no cover

    keep = (uvr, yvr)   # the value-reference arrays must outlive the block

    def derivatives(t, x, u, dx):
        xbuf[:nx] = x
        if nu:
            ubuf[:nu] = u
        if not live[0] or (set_time(comp, t) | set_states(comp, xp, nx)
                           | (set_real(comp, uvr_p, nu, up) if nu else 0)
                           | get_der(comp, dxp, nx)) > 1:
            fail(t, x, u, 'der')
        dx[:] = dxbuf[:nx]

    # outputs that are states are read from x directly (exact and pure)
    state_vr = {v.valueReference: i for i, v in enumerate(states_v)}
    out_idx = [state_vr.get(v.valueReference) for v in out_v]
    if ny and all(i is not None for i in out_idx):
        idx = np.array(out_idx)

        def outputs(t, x, u, y):
            y[:] = x[idx]
        feedthrough = False
    else:
        def outputs(t, x, u, y):
            xbuf[:nx] = x
            if nu:
                ubuf[:nu] = u
            if not live[0] or (set_time(comp, t) | (set_states(comp, xp, nx) if nx else 0)
                               | (set_real(comp, uvr_p, nu, up) if nu else 0)
                               | (get_real(comp, yvr_p, ny, yp) if ny else 0)) > 1:
                fail(t, x, u, 'out')
            y[:] = ybuf[:ny]
        # feedthrough from ModelStructure/Outputs dependencies (absent: all inputs)
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        ft = np.ones((ny, nu), dtype=bool)
        for i, v in enumerate(out_v):
            d = deps.get(v.name)
            if d is not None:
                names_d = {w.name for w in d}
                ft[i] = [w.name in names_d for w in in_v]
        feedthrough = ft if ft.any() else False

    calls = _FMUCalls(derivatives, outputs, nx, nu, ny, keep)
    sys = FMUBlock(
        _fmu_update if nx else None, _fmu_output,
        inputs=[loop_name(names, v.name) for v in in_v],
        outputs=[loop_name(names, v.name) for v in out_v],
        states=[loop_name(names, v.name) for v in states_v] if nx else None,
        constants={'fmu': calls}, x0=x0, feedthrough=feedthrough,
        jacobian=_fmu_jacobian, name=name,
        doc={'summary': f'Model Exchange FMU {md.modelName!r}',
             'equations': 'the FMU\'s fmi2GetDerivatives / fmi2GetReal'})
    sys._fmu_instance = inst
    sys._fmu_md = md
    sys._fmu_mapping = dict(names)
    sys._fmu_init = initialize
    return sys


class _FMUCalls:
    """The FMU's right-hand side and outputs on plain arrays (Python only:
    the calls go through ctypes)."""

    def __init__(self, derivatives, outputs, nx, nu, ny, keep):
        self.derivatives, self.outputs = derivatives, outputs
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
    p.fmu.derivatives(t, x, u, dx)


def _fmu_output(t, x, u, p, y):
    p.fmu.outputs(t, x, u, y)


def _fmu_jacobian(t, x, u, p):
    return p.fmu.jacobian(t, x, u)


class FMUBlock(Block):
    """A Model Exchange FMU as an :class:`nfblocks.Block` (made by
    :func:`fmu_plant`).  Its kernels call the FMU through ctypes, so it runs
    on the scheduled and python-control backends (numba cannot compile
    it)."""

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

    def reset(self):
        """Reset the FMU (fmi2Reset) and initialize it again with the same
        values; returns (and declares) the FMU's initial state."""
        self._fmu_instance.call('fmi2Reset')
        x0 = self._fmu_init()
        x0 = np.array(x0, dtype=float)
        x0.setflags(write=False)
        self.x0 = x0
        return x0
