"""The Model Exchange FMU behind a :func:`~nfblocks.fmu.fmu_plant` block.

:class:`FMUModel` holds one FMU instance, its value references and
buffers, the values it was given and its discrete-state bookkeeping; its
methods are the block's kernels (``update``, ``output``, ``jacobian``)
and event functions (``indicators``, ``event``, ``start``, ``step``).
Every call goes through ctypes, so the block runs them as Python.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ._fmi import ME, FMUCallError, FMUError, FMUValueError, Instance
from ._names import loop_name
from ..blocks._events import EventResult

__all__ = ['FMUModel']


def continuous_input(v):
    """A Real input of continuous variability: set at every evaluation (the
    others only in event mode)."""
    return v.type == 'Real' and v.variability == 'continuous'


def start_value(v):
    """The start value of an input as a float (0 when it declares none)."""
    if v.start is None:
        return 0.0
    if v.type == 'Boolean':
        return 1.0 if str(v.start).lower() in ('true', '1') else 0.0
    return float(v.start)


class FMUModel:
    """One Model Exchange instance of an FMU, instantiated and initialized,
    with the calls of its block.

    Between events the block is pure: every evaluation sets time, the
    continuous states and the continuous inputs, then reads derivatives,
    outputs or event indicators.  The discrete inputs, the scheduled
    parameters and the run-time params are set in event mode.

    Parameters
    ----------
    lib : nfblocks.fmu._fmi.Library
        The loaded FMU file (released by the caller: the instance holds its
        own use of it).
    name : str or None
        The block's name: the instance's name, and the one errors name.
    names : dict
        FMU variable name -> loop signal name (the resolved mapping).
    states, inputs, outputs : list
        The FMU's state variables, and the variables that are the block's
        inputs and outputs, in order.
    params : dict
        Run-time param name -> the FMU's Real parameter variable.
    values : dict
        Run-time param name -> its value to start from; kept as the values
        the FMU has (events and params update it).
    parameters, start_values : list of (variable, value)
        The checked ``parameters`` and ``start_values`` of
        :func:`~nfblocks.fmu.fmu_plant`.
    schedule : list of (float, dict)
        The checked schedule: time events setting tunable params.
    start_time : float
        Time passed to ``fmi2SetupExperiment``.

    Raises
    ------
    FMUCallError, FMUError
        As :func:`~nfblocks.fmu.fmu_plant` does when the FMU fails to
        instantiate or initialize (the instance is freed then).
    """

    def __init__(self, lib, name, names, states, inputs, outputs, params, values,
                 parameters, start_values, schedule, start_time):
        md = lib.md
        self.md, self.path, self.name, self.start_time = md, lib.path, name, start_time
        self.states, self.inputs, self.outputs = list(states), list(inputs), list(outputs)
        nx, nu, ny = self.nx, self.nu, self.ny = len(states), len(inputs), len(outputs)
        self.nz = nz = int(md.numberOfEventIndicators or 0)
        self.cis_needed = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.input_labels = [loop_name(names, v.name) for v in inputs]
        self.output_labels = [loop_name(names, v.name) for v in outputs]
        self.state_labels = [loop_name(names, v.name) for v in states]
        # continuous Real inputs are set at every evaluation; the others
        # (discrete Real, Integer, Enumeration, Boolean) only in event mode,
        # as FMI 2.0 allows
        cidx = [i for i, v in enumerate(inputs) if continuous_input(v)]
        didx = [i for i, v in enumerate(inputs) if not continuous_input(v)]
        self.cin, self.din = [inputs[i] for i in cidx], [inputs[i] for i in didx]
        self.discrete_labels = [loop_name(names, v.name) for v in self.din]
        self.cidx, self.didx = np.array(cidx, dtype=int), np.array(didx, dtype=int)
        self.ncu = ncu = len(cidx)
        # the FMU's Real parameters are the block's params: `current` holds
        # the values the FMU has now, `pmap` their variables
        self.pmap, self.current = params, values
        self.given, self.start_values = list(parameters), list(start_values)
        self.schedule = list(schedule)
        run = {w.name for w in params.values()}
        self.others = [(v, val) for v, val in parameters if v.name not in run]
        self.dlast = np.zeros(len(self.din))
        self.first_time_event = None    # the time event initialization scheduled
        self.fresh = True               # initialized and not run yet
        self.dirty = False              # an FMI call failed in event mode: reset next time
        self.synced = None              # the params tuple the FMU was last given
        self.term_asked = False         # fmi2CompletedIntegratorStep asked to stop

        self.inst = inst = Instance(lib, ME, name)
        try:
            self.x0 = self.initialize()
        except BaseException:
            inst.free()
            raise
        f = self.f = inst.f
        self.comp = inst.c
        self.live = inst.live             # [True] until the instance is freed
        self.set_time, self.set_states = f['fmi2SetTime'], f['fmi2SetContinuousStates']
        self.get_der, self.set_real = f['fmi2GetDerivatives'], f['fmi2SetReal']
        self.xbuf, self.ubuf, self.dxbuf = (np.zeros(max(n, 1)) for n in (nx, nu, nx))
        self.xp, self.up, self.dxp = (b.ctypes.data for b in (self.xbuf, self.ubuf,
                                                               self.dxbuf))
        # the value-reference arrays live as long as the model
        self.uvr = (ctypes.c_uint * ncu)(*[v.valueReference for v in self.cin]) \
            if ncu else None
        self.uvr_p = ctypes.addressof(self.uvr) if ncu else None
        self.xv, self.uv, self.dxv = self.xbuf[:nx], self.ubuf[:ncu], self.dxbuf[:nx]
        # v.dot(0) is 0 unless v has a NaN or an inf
        self.zx, self.zy = np.zeros(nx), np.zeros(ny)
        # events: state events (indicators), time events, and step events
        # (an event asked by fmi2CompletedIntegratorStep, or a discrete input
        # that changed: it can be set only in event mode); the params alone
        # need no events: the kernels give them to the FMU
        self.has_events = (bool(nz) or self.first_time_event is not None
                           or bool(self.din) or self.cis_needed or bool(self.schedule))
        self.cis_flags = np.zeros(2, dtype=np.intc)
        self.get_ind = f['fmi2GetEventIndicators'] if nz else None
        self.zbuf = np.zeros(max(nz, 1))
        self.zv, self.zp, self.zz = self.zbuf[:nz], self.zbuf.ctypes.data, np.zeros(nz)
        self.ind_labels = [f'event indicator {k}' for k in range(nz)]
        self._outputs_setup()
        get_dd = f.get('fmi2GetDirectionalDerivative')
        self.use_dd = (bool(md.modelExchange.providesDirectionalDerivative)
                       and get_dd is not None)
        if self.use_dd:
            self._directional_setup(get_dd)

    def _outputs_setup(self):
        """How the outputs are read, and the feedthrough they have."""
        md, out_v, in_v, ny = self.md, self.outputs, self.inputs, self.ny
        # outputs that are states are read from x directly (exact and pure)
        state_vr = {v.valueReference: i for i, v in enumerate(self.states)}
        out_idx = [state_vr.get(v.valueReference) for v in out_v]
        self.groups = []
        if ny and all(i is not None for i in out_idx) and all(v.type == 'Real'
                                                              for v in out_v):
            self.out_states = np.array(out_idx)
            self.feedthrough = False
            return
        self.out_states = None
        # Real outputs are read with fmi2GetReal, Integer, Enumeration and
        # Boolean ones with their own functions, and all given to the loop
        # as floats
        for fname, types, ctype in (('fmi2GetReal', ('Real',), ctypes.c_double),
                                    ('fmi2GetInteger', ('Integer', 'Enumeration'),
                                     ctypes.c_int),
                                    ('fmi2GetBoolean', ('Boolean',), ctypes.c_int)):
            sel = [i for i, v in enumerate(out_v) if v.type in types]
            if sel:
                vr = (ctypes.c_uint * len(sel))(*[out_v[i].valueReference for i in sel])
                buf = (ctype * len(sel))()
                self.groups.append((self.f[fname], fname, vr, buf, np.array(sel),
                                    len(sel)))
        # feedthrough from ModelStructure/Outputs dependencies (absent: all inputs)
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        ft = np.ones((ny, self.nu), dtype=bool)
        for i, v in enumerate(out_v):
            d = deps.get(v.name)
            if d is not None:
                names_d = {w.name for w in d}
                ft[i] = [w.name in names_d for w in in_v]
        self.feedthrough = ft if ft.any() else False

    def _directional_setup(self, get_dd):
        """The value references and buffers of fmi2GetDirectionalDerivative.

        Rows: the state derivatives, then the Real outputs; columns: the
        states, then the continuous inputs (discrete inputs and non-Real
        outputs have zero derivatives between events)."""
        md, nx, ncu, out_v = self.md, self.nx, self.ncu, self.outputs
        self.get_dd = get_dd
        der_vr = [d.variable.valueReference for d in md.derivatives]
        yreal = [i for i, v in enumerate(out_v) if v.type == 'Real']
        self.unk = (ctypes.c_uint * max(nx + len(yreal), 1))(
            *(der_vr + [out_v[i].valueReference for i in yreal]))
        self.kn = (ctypes.c_uint * max(nx + ncu, 1))(
            *([v.valueReference for v in self.states]
              + [v.valueReference for v in self.cin]))
        self.nunk, self.nkn = nx + len(yreal), nx + ncu
        self.seed = np.zeros(max(self.nkn, 1))
        self.col = np.zeros(max(self.nunk, 1))
        self.seed_p, self.col_p = self.seed.ctypes.data, self.col.ctypes.data
        self.ucols = np.concatenate([np.arange(nx), nx + self.cidx]).astype(int)
        self.yrows = np.array(yreal, dtype=int)

    # ------------------------------------------------------------ failures
    def failed(self, fname, status, t):
        """Raise the FMUCallError of ``fname`` returning ``status`` at ``t``."""
        raise self.inst.error(fname, status, float(t))

    def freed(self):
        """Raise: the instance was freed."""
        raise RuntimeError(f"fmu_plant: the FMU instance of block {self.name!r} was freed")

    def non_finite(self, t, x, u, what, values, labels):
        """Raise SimulationDiverged naming the non-finite ``values``."""
        from ..engine.simulation import SimulationDiverged
        bad = [lab for lab, v in zip(labels, values) if not np.isfinite(v)]
        raise SimulationDiverged(
            f"fmu_plant: the FMU {self.path!r} of block {self.name!r} returned non-finite "
            f"{what} {bad} at t = {float(t):.9g} (x = {np.asarray(x).tolist()}, u = "
            f"{np.asarray(u).tolist()}); the run cannot go on", float(t), None, bad)

    # ------------------------------------------------------ initialization
    def run_items(self):
        """``[(variable, value)]`` set before initialization: the given
        parameters, the run-time params that differ from their start value
        (or were given), the start values."""
        given = {v.name for v, _ in self.given}
        pmap, current = self.pmap, self.current
        return self.others + [(pmap[k], current[k]) for k in pmap
                              if current[k] != start_value(pmap[k])
                              or pmap[k].name in given] + self.start_values

    def initialize(self):
        """Set up and initialize the FMU with :meth:`run_items`, settle its
        discrete states and enter continuous-time mode; its initial states."""
        inst, spath, start_time = self.inst, self.path, self.start_time
        items = self.run_items()
        inst.setup_and_initialize(start_time, items)
        info = inst.event_iteration()
        if info.terminateSimulation:
            raise FMUError(
                f"fmu_plant: the FMU {spath!r} asks to terminate at initialization "
                f"(fmi2NewDiscreteStates set terminateSimulation at t = {start_time:g}); "
                "check its parameters and start values", path=spath)
        self.first_time_event = (float(info.nextEventTime) if info.nextEventTimeDefined
                                 else None)
        inst.call('fmi2EnterContinuousTimeMode')
        if self.cis_needed:
            enter, term = np.zeros(1, dtype=np.intc), np.zeros(1, dtype=np.intc)
            inst.call('fmi2CompletedIntegratorStep', 1, enter.ctypes.data, term.ctypes.data)
            if term[0]:
                raise FMUError(
                    f"fmu_plant: the FMU {spath!r} asks to terminate right after "
                    "initialization (fmi2CompletedIntegratorStep set terminateSimulation)",
                    path=spath)
        # the discrete inputs hold their start values until an event sets them
        given = {v.name: val for v, val in items}
        self.dlast[:] = [float(given[v.name]) if v.name in given else start_value(v)
                         for v in self.din]
        nx = self.nx
        x = np.empty(nx)
        if nx:
            inst.call('fmi2GetContinuousStates', x.ctypes.data, nx)
            if not np.all(np.isfinite(x)):
                bad = [v.name for v, xi in zip(self.states, x) if not np.isfinite(xi)]
                raise FMUError(f"fmu_plant: the FMU {spath!r} has non-finite initial "
                               f"states {bad}", path=spath)
        return x

    def reset(self):
        """fmi2Reset, then :meth:`initialize` again; the initial states."""
        self.inst.call('fmi2Reset')
        return self.initialize()

    # ------------------------------------------------------------- params
    def apply_params(self, t0, p, run_start):
        """Give the FMU the values of ``p``.

        A changed fixed parameter -- and, at the start of a run, an FMU
        whose discrete states may have moved (events), or one left in event
        mode by a failure -- need fmi2Reset and initialization again;
        changed tunable ones are set in event mode."""
        if not self.live[0]:
            self.freed()
        pmap, current, spath, name = self.pmap, self.current, self.path, self.name
        target = {k: float(getattr(p, k)) for k in pmap}
        changed = {k: v for k, v in target.items() if v != current[k]}
        fixed = [k for k in changed if pmap[k].variability != 'tunable']
        if fixed or self.dirty or (run_start and self.has_events
                                   and (changed or not self.fresh)):
            try:
                self.inst.call('fmi2Reset')
            except FMUCallError as exc:
                why = (f"its fixed parameters {fixed} changed" if fixed else
                       "it has events, so it must start each run from its initial "
                       "discrete states")
                raise FMUError(
                    f"fmu_plant: the FMU {spath!r} of block {name!r} needs fmi2Reset for "
                    f"this run ({why}), but its fmi2Reset failed ({exc}); make the block "
                    f"again with fmu_plant() for each run", path=spath) from None
            current.update(target)
            self.dirty = False
            self.initialize()
        elif changed:
            self.dirty = True
            st = self.set_time(self.comp, float(t0))
            if st > 1 or st < 0:
                self.failed('fmi2SetTime', st, t0)
            self.inst.call('fmi2EnterEventMode', time=t0)
            self.inst.set_values([(pmap[k], v) for k, v in changed.items()])
            current.update(changed)
            info = self.inst.event_iteration()
            if info.terminateSimulation:
                raise FMUError(f"fmu_plant: the FMU {spath!r} of block {name!r} asks to "
                               f"terminate after its parameters {sorted(changed)} were set",
                               path=spath)
            self.inst.call('fmi2EnterContinuousTimeMode', time=t0)
            self.dirty = False
        self.synced = p

    def sync(self, p):
        """Give the FMU the params ``p`` of a kernel call -- in a run (where
        an FMU with events already had them from :meth:`start`), a
        linearization, python-control's own runs; the tuple seen last is not
        compared again."""
        if p is not self.synced and self.pmap:
            start_time = self.start_time
            self.apply_params(0.0 if not np.isfinite(start_time) else start_time, p, False)

    # ----------------------------------------------------------- the calls
    def set_inputs(self, t, x, u):
        """Set time, continuous states and continuous inputs; each status is
        checked on its own, so the function named is the one that failed (an
        FMU in its error state fails every later call)."""
        if not self.live[0]:
            self.freed()
        comp, nx, ncu = self.comp, self.nx, self.ncu
        st = self.set_time(comp, t)
        if st > 1 or st < 0:
            self.failed('fmi2SetTime', st, t)
        if nx:
            self.xv[:] = x
            st = self.set_states(comp, self.xp, nx)
            if st > 1 or st < 0:
                self.failed('fmi2SetContinuousStates', st, t)
        if ncu:
            self.uv[:] = u[self.cidx] if ncu < self.nu else u
            st = self.set_real(comp, self.uvr_p, ncu, self.up)
            if st > 1 or st < 0:
                self.failed('fmi2SetReal', st, t)

    def fetch(self, fn, fname, ptr, n, view, zeros, what, labels, t, x, u):
        """One FMI getter at ``(t, x, u)`` set before: its status and its
        values checked (``view.dot(zeros)`` is 0 unless ``view`` has a NaN or
        an inf)."""
        st = fn(self.comp, ptr, n)
        if st > 1 or st < 0:
            self.failed(fname, st, t)
        if view.dot(zeros) != 0.0:
            self.non_finite(t, x, u, what, view, labels)

    def derivatives(self, t, x, u, dx):
        """The state derivatives at ``(t, x, u)`` into ``dx``."""
        self.set_inputs(t, x, u)
        self.fetch(self.get_der, 'fmi2GetDerivatives', self.dxp, self.nx, self.dxv,
                   self.zx, 'derivatives of the states', self.state_labels, t, x, u)
        dx[:] = self.dxv

    def output_values(self, t, x, u, y):
        """The outputs at ``(t, x, u)`` into ``y``."""
        if self.out_states is not None:
            y[:] = x[self.out_states]
            return
        self.set_inputs(t, x, u)
        comp = self.comp
        for fn, fname, vr, buf, sel, n in self.groups:
            st = fn(comp, vr, n, buf)
            if st > 1 or st < 0:
                self.failed(fname, st, t)
            y[sel] = np.ctypeslib.as_array(buf)
        if y.dot(self.zy) != 0.0:
            self.non_finite(t, x, u, 'outputs', y, self.output_labels)

    def central_differences(self, t, x, u):
        """``(A, B, C, D)``: central differences of the FMU's derivatives
        and outputs."""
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
                    self.output_values(t, xa, ua, y_p)
                    self.output_values(t, xb, ub, y_m)
                    (C if which == 'x' else D)[:, k] = (y_p - y_m) / (2 * h)
        return A, B, C, D

    def directional_derivatives(self, t, x, u):
        """``(A, B, C, D)`` from fmi2GetDirectionalDerivative, one call per
        state and continuous input."""
        nx, nunk, nkn, seed, col = self.nx, self.nunk, self.nkn, self.seed, self.col
        self.set_inputs(t, x, u)
        J = np.zeros((nx + self.ny, nx + self.nu))
        for j in range(nkn):
            seed[:] = 0.0
            seed[j] = 1.0
            st = self.get_dd(self.comp, self.unk, nunk, self.kn, nkn, self.seed_p,
                             self.col_p)
            if st > 1 or st < 0:
                self.failed('fmi2GetDirectionalDerivative', st, t)
            J[:nx, self.ucols[j]] = col[:nx]
            J[nx + self.yrows, self.ucols[j]] = col[nx:nunk]
        if not np.all(np.isfinite(J)):
            self.non_finite(t, x, u, 'directional derivatives', J.ravel(),
                            [f'J[{i}, {k}]' for i in range(J.shape[0])
                             for k in range(J.shape[1])])
        return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]

    def discrete_values(self, t, u):
        """The discrete inputs of ``u`` as the FMU takes them (checked)."""
        name, spath = self.name, self.path
        vals = np.asarray(u, dtype=float)[self.didx]
        for v, lab, val in zip(self.din, self.discrete_labels, vals):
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

    # ------------------------------------------------------- block kernels
    def update(self, t, x, u, p, dx):
        """The block's update kernel: the FMU's state derivatives."""
        self.sync(p)
        self.derivatives(t, x, u, dx)

    def output(self, t, x, u, p, y):
        """The block's output kernel: the FMU's outputs."""
        self.sync(p)
        self.output_values(t, x, u, y)

    def jacobian(self, t, x, u, p):
        """The block's Jacobian: the FMU's directional derivatives when it
        provides them, else central differences."""
        self.sync(p)
        if self.use_dd:
            return self.directional_derivatives(t, x, u)
        return self.central_differences(t, x, u)

    # ------------------------------------------------------ block events
    def indicators(self, t, x, u, p, z):
        """The FMU's event indicators into ``z``."""
        self.set_inputs(t, x, u)
        self.fetch(self.get_ind, 'fmi2GetEventIndicators', self.zp, self.nz, self.zv,
                   self.zz, 'event indicators', self.ind_labels, t, x, u)
        z[:] = self.zv

    def step(self, t, x, u, p):
        """After an accepted solver step: whether to have a step event (a
        discrete input that changed, which is set at the event, or
        fmi2CompletedIntegratorStep asking for one)."""
        want = bool(self.din) and bool(np.any(self.discrete_values(t, u) != self.dlast))
        if self.cis_needed:
            self.set_inputs(t, x, u)
            flags = self.cis_flags
            self.inst.call('fmi2CompletedIntegratorStep', 1, flags.ctypes.data,
                           flags[1:].ctypes.data, time=t)
            want = want or bool(flags[0])
            if flags[1]:
                self.term_asked = True
                want = True
        return want

    def event(self, t, x, u, p, info):
        """FMI 2.0 event mode at an event of the block.

        The values at the event (left limits) set, the discrete inputs and
        the scheduled tunable parameters set, the discrete states iterated
        until settled, the states read again."""
        inst, nx = self.inst, self.nx
        self.set_inputs(t, x, u)
        self.dirty = True
        inst.call('fmi2EnterEventMode', time=t)
        if info.time_event:
            for ts, vals in self.schedule:
                if abs(ts - t) <= 1e-12 * (1.0 + abs(t)):
                    inst.set_values([(self.pmap[k], val) for k, val in vals.items()])
                    self.current.update(vals)
        if self.din:
            vals = self.discrete_values(t, u)
            inst.set_values(zip(self.din, [bool(round(v)) if w.type == 'Boolean' else
                                           int(round(v)) if w.type != 'Real' else float(v)
                                           for v, w in zip(vals, self.din)]))
            self.dlast[:] = vals
        settled = inst.event_iteration()
        if settled.terminateSimulation or self.term_asked:
            return EventResult(terminate=True)
        inst.call('fmi2EnterContinuousTimeMode', time=t)
        self.dirty = False
        xnew = None
        if nx:
            st = self.f['fmi2GetContinuousStates'](self.comp, self.xp, nx)
            if st > 1 or st < 0:
                self.failed('fmi2GetContinuousStates', st, t)
            xnew = self.xv.copy()
        return EventResult(x=xnew, next_time=(float(settled.nextEventTime)
                                              if settled.nextEventTimeDefined else None))

    def start(self, t0, x0, p):
        """At the start of a run: the FMU's initial discrete states with the
        run's params (the first run finds the FMU just initialized); the
        first time event."""
        self.apply_params(t0, p, True)
        self.fresh = False
        self.term_asked = False
        return self.first_time_event
