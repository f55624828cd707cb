"""A fixed-step co-simulation master: Co-Simulation FMUs in a loop of
python-control blocks."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import control as ct

from ._fmi import CS, FMUError, Instance, load
from ._names import loop_name, resolve_mapping, settable
from ..blocks._block import initial_state

__all__ = ['cosimulate', 'Cosimulation']


class _Slave:
    """One Co-Simulation FMU of the master."""

    def __init__(self, name, path, mapping=None, parameters=None, start_values=None):
        lib = self.lib = load(path)
        md = lib.md
        if md.coSimulation is None:
            raise ValueError(
                f"cosimulate: the FMU {lib.path!r} has no Co-Simulation interface; wrap a "
                "Model Exchange FMU with nfblocks.fmu_plant() and simulate the loop instead")
        self.name = name
        self.names = names = resolve_mapping(lib, mapping)
        self.items = settable(lib, parameters, names, 'parameters') + \
            settable(lib, start_values, names, 'start_values')
        real = lambda v: v.type == 'Real' and loop_name(names, v.name) is not None  # noqa: E731
        self.in_v = [v for v in md.modelVariables if v.causality == 'input' and real(v)]
        self.out_v = [v for v in md.modelVariables if v.causality == 'output' and real(v)]
        self.inputs = [loop_name(names, v.name) for v in self.in_v]
        self.outputs = [loop_name(names, v.name) for v in self.out_v]
        self.states_v = [d.variable.derivative for d in md.derivatives
                         if d.variable.derivative is not None]
        self.states = [loop_name(names, v.name) for v in self.states_v]
        self.variable_step = bool(md.coSimulation.canHandleVariableCommunicationStepSize)
        self.inst = None

    def start(self, t0, extra_items):
        if self.inst is not None:
            try:
                self.inst.call('fmi2Reset')
            except (FMUError, KeyError):
                # no usable fmi2Reset: start from a fresh instance instead
                self.free()
        if self.inst is None:
            self.inst = Instance(self.lib, CS, self.name)
        self.inst.setup_and_initialize(t0, self.items + extra_items)

    def free(self):
        if self.inst is not None:
            self.inst.free()
            self.inst = None


def check_wired_by_name(loop):
    """Raise ValueError unless ``loop``'s internal wiring is exactly the one
    that connecting its blocks by signal name gives.

    :func:`cosimulate` and :func:`replace_subsystem` rebuild a loop from its
    blocks by signal name; a loop with explicit connections that differ
    (a gain such as ``-1``, a signal connected under another name, an input
    left unconnected although an output of that name exists, or only some
    of several same-named outputs summed) would silently become another
    system, so it is refused.
    """
    in_names = [(s.name, sig) for s in loop.syslist for sig in s.input_labels]
    out_names = [(s.name, sig) for s in loop.syslist for sig in s.output_labels]
    C = np.asarray(loop.connect_map)
    bad = []
    for i, (blk, sig) in enumerate(in_names):
        by_name = {j for j, (_, o) in enumerate(out_names) if o == sig}
        wired = set(np.flatnonzero(C[i]).tolist())
        if wired != by_name or any(C[i, j] != 1 for j in wired):
            srcs = ', '.join(f'{C[i, j]:g} * {out_names[j][0]}.{out_names[j][1]}'
                             for j in sorted(wired)) or 'nothing'
            bad.append(f'{blk}.{sig} <- {srcs}')
    if bad:
        raise ValueError(
            "the loop is not wired by signal name (the blocks can only be "
            "rewired by name, which would change it): " + '; '.join(bad[:5])
            + (' ...' if len(bad) > 5 else ''))


def _blocks_of(system, replaced):
    """The python-control blocks of the rest of the loop, and the full loop (or None)."""
    if isinstance(system, ct.InterconnectedSystem) and \
            any(s.name in replaced for s in system.syslist):
        check_wired_by_name(system)
        return [s for s in system.syslist if s.name not in replaced], system
    if isinstance(system, ct.NonlinearIOSystem):
        return [system], None
    if isinstance(system, (list, tuple)) and all(isinstance(s, ct.InputOutputSystem)
                                                 for s in system):
        return list(system), None
    raise TypeError(
        "cosimulate: system must be the closed loop (an interconnected system with a "
        f"subsystem named {sorted(replaced)}), a python-control system or a list of them; "
        f"got {type(system).__name__}")


class Cosimulation:
    """Fixed-step co-simulation master (see :func:`cosimulate` for the scheme).

    See :func:`cosimulate` for the arguments; an instance keeps the FMU
    instances so that :meth:`run` can be called again (each run resets the
    FMUs with ``fmi2Reset``, or re-instantiates an FMU whose reset fails,
    and initializes them afresh, so reruns reproduce a run exactly).  Call
    :meth:`close` (or use ``with``) to free the FMUs.
    """

    def __init__(self, fmu, system, *, step, mapping=None, parameters=None,
                 start_values=None, name='plant', method='RK4', substeps=1,
                 solve_ivp_kwargs=None, interpolate=True, hold='extrapolate'):
        if isinstance(fmu, Mapping):
            specs = {}
            for k, v in fmu.items():
                specs[k] = dict(v) if isinstance(v, Mapping) else {'path': v}
        else:
            specs = {name: {'path': fmu, 'mapping': mapping, 'parameters': parameters,
                            'start_values': start_values}}
        try:
            step = float(step)
        except (TypeError, ValueError):
            raise TypeError(f"cosimulate: step must be a positive number, got {step!r}") from None
        if not (step > 0 and math.isfinite(step)):
            raise ValueError(f"cosimulate: step must be a positive number, got {step!r}")
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"cosimulate: substeps must be a positive int, got {substeps!r}")
        self.step = step
        self.interpolate = bool(interpolate)
        if hold not in ('sample', 'extrapolate'):
            raise ValueError(f"cosimulate: hold must be 'sample' or 'extrapolate', got {hold!r}")
        self.hold = hold
        if not isinstance(method, str):
            raise TypeError(f"cosimulate: method must be a str, got {method!r}")
        self.method = method
        self.substeps = substeps
        self.solve_ivp_kwargs = dict(solve_ivp_kwargs or {})
        self.slaves = []
        try:
            for k, spec in specs.items():
                spec = dict(spec)
                path = spec.pop('path')
                unknown = set(spec) - {'mapping', 'parameters', 'start_values'}
                if unknown:
                    raise ValueError(f"cosimulate: unknown FMU option(s) {sorted(unknown)} for {k!r}")
                self.slaves.append(_Slave(k, path, **spec))
        except BaseException:
            self.close()
            raise
        blocks, self.loop = _blocks_of(system, set(specs))
        fmu_out = [s for sl in self.slaves for s in sl.outputs]
        produced = [s for b in blocks for s in b.output_labels]
        ext = []
        for b in blocks:
            for s in b.input_labels:
                if s not in produced and s not in ext:
                    ext.append(s)
        missing = [s for s in ext if s not in fmu_out]
        if missing:
            raise ValueError(
                f"cosimulate: the inputs {missing} of the rest of the loop are neither an "
                f"output of another block nor of the FMU(s) (FMU outputs: {fmu_out}); "
                "adjust the mapping")
        outs = list(dict.fromkeys(produced))
        self.rest = ct.interconnect(blocks, inputs=ext, outputs=outs, name='rest',
                                    check_unused=False)
        self.rest_inputs = ext
        self.rest_outputs = outs

    # ---------------------------------------------------------------- run
    def _evaluators(self):
        """(rhs, out) of the rest of the loop: nfblocks' scheduled evaluator when it
        applies, else python-control's own."""
        rest = self.rest
        try:
            from ..engine.scheduled import compile_interconnect
            fs = compile_interconnect(rest, warn=False)
        except Exception:   # pragma: no cover - fall back to python-control
            fs = None
        if fs is not None:
            return fs.rhs, fs.out
        rest._update_params(None)
        return rest._rhs, rest._out

    def close(self):
        """Free the FMU instances."""
        for s in self.slaves:
            s.free()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _grid(self, T, timepts, t0):
        T = float(T)
        if not (T > t0 and math.isfinite(T)):
            raise ValueError(f"cosimulate: T must be a finite stop time > {t0}, got {T!r}")
        n = int(round((T - t0) / self.step))
        if abs(t0 + n * self.step - T) > 1e-9 * max(1.0, abs(T)):
            n = int(math.ceil((T - t0) / self.step))
        comm = t0 + self.step * np.arange(n + 1)
        comm[-1] = T
        if timepts is None:
            return comm, np.arange(comm.size)
        out = np.asarray(timepts, dtype=float).ravel()
        if out.size == 0 or np.any(np.diff(out) < 0) or out[0] < t0 - 1e-12 or \
                out[-1] > T + 1e-12:
            raise ValueError(
                f"cosimulate: timepts must be increasing and within [{t0}, {T}]")
        tol = 1e-9 * max(1.0, abs(T))
        allt = np.union1d(comm, out)
        keep = np.concatenate(([True], np.diff(allt) > tol))
        allt = allt[keep]
        idx = np.clip(np.searchsorted(allt, out - tol), 0, allt.size - 1)
        if not all(s.variable_step for s in self.slaves) and allt.size != comm.size:
            raise ValueError(
                "cosimulate: timepts off the communication grid need an FMU with "
                "canHandleVariableCommunicationStepSize")
        return allt, idx

    def run(self, T, *, X0=None, timepts=None, t0=0.0):
        """Co-simulate from ``t0`` to ``T``; returns ``control.TimeResponseData``."""
        rest, loop = self.rest, self.loop
        delim = ct.config.defaults['iosys.state_name_delim']
        t0 = float(t0)
        grid, out_idx = self._grid(T, timepts, t0)

        # initial states
        xr = np.zeros(rest.nstates)
        extra = {s.name: [] for s in self.slaves}
        if loop is not None:
            labels = loop.state_labels
        else:
            labels = list(rest.state_labels) + [f"{s.name}{delim}{x}" for s in self.slaves
                                                for x in s.states]
        if X0 is None and loop is not None:
            X0 = initial_state(loop)    # as nfblocks.simulate does
        if X0 is None:              # the blocks' own initial states, FMUs' start values
            xr[:] = initial_state(self.rest)
        else:
            x0 = np.asarray(X0, dtype=float).ravel()
            if x0.size == 1:
                x0 = np.full(len(labels), x0[0])
            if x0.size != len(labels):
                raise ValueError(
                    f"cosimulate: X0 must have {len(labels)} entries (states {labels}), "
                    f"got {x0.size}")
            rpos = {lab: i for i, lab in enumerate(rest.state_labels)}
            for lab, val in zip(labels, x0):
                if lab in rpos:
                    xr[rpos[lab]] = val
                    continue
                for s in self.slaves:
                    pre = s.name + delim
                    if lab.startswith(pre) and lab[len(pre):] in s.states:
                        v = s.states_v[s.states.index(lab[len(pre):])]
                        extra[s.name].append((v, val))
                        break
                else:
                    if val != 0:
                        raise ValueError(
                            f"cosimulate: X0 sets state {lab!r} = {val}, but no FMU state "
                            "variable maps to it (map the FMU's states, or pass start_values)")
        out_labels = list(loop.output_labels) if loop is not None else \
            list(dict.fromkeys([o for s in self.slaves for o in s.outputs] + self.rest_outputs))
        known = set(self.rest_outputs).union(*[s.outputs for s in self.slaves])
        unknown = [lab for lab in out_labels if lab not in known]
        if unknown:
            raise ValueError(
                f"cosimulate: the loop outputs {unknown} are neither outputs of its other "
                "blocks nor (mapped) FMU outputs")
        for s in self.slaves:
            s.start(t0, extra[s.name])

        # signal plumbing
        sig = {}
        fmu_sources = [(s, np.array([v.valueReference for v in s.out_v], dtype=np.uint32))
                       for s in self.slaves]
        for s in self.slaves:
            missing = [n for n in s.inputs if n not in self.rest_outputs and
                       not any(n in o.outputs for o in self.slaves)]
            driven = [(v.valueReference, n) for v, n in zip(s.in_v, s.inputs)
                      if n not in missing]
            s.driven = bool(driven)
            s.driven_vr = [vr for vr, _ in driven]
            s.driven_names = [n for _, n in driven]
        # what to record
        st_src = []
        rpos = {lab: i for i, lab in enumerate(rest.state_labels)}
        for lab in labels:
            if lab in rpos:
                st_src.append(('r', rpos[lab]))
                continue
            src = ('nan', None)
            for s in self.slaves:
                pre = s.name + delim
                if lab.startswith(pre) and lab[len(pre):] in s.states:
                    src = ('f', (s, s.states_v[s.states.index(lab[len(pre):])].valueReference))
            st_src.append(src)
        in_labels = list(loop.input_labels) if loop is not None else []

        nrec = len(out_idx)
        Y = np.full((len(out_labels), nrec), np.nan)
        X = np.full((len(labels), nrec), np.nan)
        rec_at = {}
        for j, k in enumerate(out_idx):
            rec_at.setdefault(int(k), []).append(j)

        def read_fmus():
            for s, vrs in fmu_sources:
                vals = s.inst.get_real(vrs)
                sig.update(zip(s.outputs, vals))

        def record(k):
            for j in rec_at.get(k, ()):
                for i, lab in enumerate(out_labels):
                    Y[i, j] = sig[lab]
                for i, (kind, src) in enumerate(st_src):
                    if kind == 'r':
                        X[i, j] = xr[src]
                    elif kind == 'f':
                        X[i, j] = src[0].inst.get_real([src[1]])[0]

        dyn, outf = self._evaluators()
        m = self.substeps
        rk4 = self.method.upper() == 'RK4'
        interpolate = self.interpolate

        def advance(t, h, ur0, ur1):
            """Integrate the rest over [t, t+h]; FMU outputs ur0 -> ur1 (linear or held)."""
            nonlocal xr
            if rest.nstates == 0:
                return
            if interpolate:
                slope = (ur1 - ur0) / h
                uf = lambda tt: ur0 + (tt - t) * slope  # noqa: E731
            else:
                uf = lambda tt: ur0  # noqa: E731
            if rk4:
                hs = h / m
                x = xr
                for i in range(m):
                    ts = t + i * hs
                    um = uf(ts + hs / 2)
                    k1 = dyn(ts, x, uf(ts))
                    k2 = dyn(ts + hs / 2, x + hs / 2 * k1, um)
                    k3 = dyn(ts + hs / 2, x + hs / 2 * k2, um)
                    k4 = dyn(ts + hs, x + hs * k3, uf(ts + hs))
                    x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                xr = x
            else:
                from scipy.integrate import solve_ivp
                sol = solve_ivp(lambda tt, x: dyn(tt, x, uf(tt)), (t, t + h), xr,
                                method=self.method, **self.solve_ivp_kwargs)
                if not sol.success:
                    raise RuntimeError(f"cosimulate: integrating the rest of the loop failed "
                                       f"at t = {t:g}: {sol.message}")
                xr = sol.y[:, -1].copy()

        def result(upto, success=True, message=None):
            n = upto
            return ct.TimeResponseData(
                grid[out_idx][:n], Y[:, :n], X[:, :n], np.zeros((len(in_labels), n)),
                output_labels=out_labels, state_labels=labels, input_labels=in_labels,
                sysname=loop.name if loop is not None else 'cosim', return_x=True,
                title=f"Co-simulation, step {self.step:g} s", success=success,
                message=message, transpose=False, squeeze=False, issiso=False)

        nsteps = grid.size - 1
        extrapolate = self.hold == 'extrapolate'
        from ..engine.simulation import solver_hints
        jumps = np.asarray(solver_hints(rest)[0], dtype=float)

        def _jump_between(a, b):
            """Whether a block of the rest declares a breakpoint in (a, b]:
            then the last two points straddle a jump and give no slope."""
            i = np.searchsorted(jumps, a, side='right')
            return i < jumps.size and jumps[i] <= b

        for s in self.slaves:
            s.prev = None
        read_fmus()
        ur = np.array([sig[n] for n in self.rest_inputs])
        for k in range(grid.size):
            t = grid[k]
            yr = outf(t, xr, ur) if rest.noutputs else np.zeros(0)
            sig.update(zip(self.rest_outputs, np.atleast_1d(yr)))
            record(k)
            if k == nsteps:
                break
            h = grid[k + 1] - t
            for s in self.slaves:
                if s.driven:
                    val = np.array([sig[n] for n in s.driven_names])
                    if extrapolate:
                        # hold the step average predicted from the slope of the
                        # last two points; a slope from an interval shorter
                        # than h/2 (an off-grid output time) is not trusted:
                        # the previous slope is kept; across a declared jump
                        # there is no slope (the sampled value is held)
                        prev = s.prev
                        slope = None
                        if prev is not None and not _jump_between(prev[0], t):
                            dt_prev = t - prev[0]
                            slope = (val - prev[1]) / dt_prev \
                                if dt_prev >= 0.5 * h else prev[2]
                        s.prev = (t, val, slope)
                        if slope is not None:
                            val = val + slope * (0.5 * h)
                    s.inst.set_real(s.driven_vr, val)
            for s in self.slaves:
                status = s.inst.f['fmi2DoStep'](s.inst.c, t, h, 1)
                if status > 1:
                    done = int(np.searchsorted(out_idx, k, side='right'))
                    err = FMUError('fmi2DoStep', status, float(t), s.inst.log, s.inst.name)
                    err.result = result(done, False, str(err))
                    raise err
            read_fmus()
            ur1 = np.array([sig[n] for n in self.rest_inputs])
            advance(t, h, ur, ur1)
            ur = ur1
        return result(nrec, True, None)


def cosimulate(fmu, system, T, step, *, X0=None, timepts=None, mapping=None,
               parameters=None, start_values=None, name='plant', method='RK4',
               substeps=1, solve_ivp_kwargs=None, interpolate=True, hold='extrapolate',
               t0=0.0):
    """Co-simulate Co-Simulation FMU(s) in a loop of python-control blocks.

    A fixed-step master.  At each communication point ``t_k`` it reads the
    FMU outputs, evaluates the rest of the loop's outputs, sets the FMU
    inputs and holds them constant over ``[t_k, t_k + step]`` while every
    FMU advances with ``fmi2DoStep``; then the rest of the loop (continuous
    python-control blocks) is integrated over the same interval with the
    FMU outputs interpolated linearly between their values at ``t_k`` and
    ``t_k + step`` (FMUs first, then the rest: a Gauss-Seidel order; the
    FMUs among themselves are Jacobi).  There is no iteration at a
    communication point: an FMU output with direct feedthrough from its
    inputs is read before the new inputs are set.

    **Reading** (the value held): with ``hold='extrapolate'`` (default)
    the FMU input held over a step is the value predicted for the middle of
    the step by linear extrapolation from the last two communication points,
    which makes the coupling error second order in ``step`` (on scenario 1,
    3.1e-4 rad at 1 ms, 8.5e-5 rad at 0.5 ms); ``hold='sample'`` holds the
    value sampled at ``t_k`` (first order: 2.0e-3 rad at 1 ms).  Either way
    the FMU sees a piecewise-constant input.  The slope is not trusted
    across a breakpoint declared by a block of the rest (a disturbance
    window, a payload switch: the sampled value is held for that step) nor
    from an interval shorter than half a step (an off-grid output time: the
    previous slope is kept).

    The loop is rebuilt from its blocks by signal name, so a loop whose
    internal wiring is not that (an explicit ``-1`` gain, say) is refused
    with a ValueError rather than silently changed.

    Parameters
    ----------
    fmu : path, or dict
        A Co-Simulation FMU (e.g. :func:`nfblocks.fmu.bundled_arm_fmu`), or
        several as ``{name: path or {'path':, 'mapping':, 'parameters':,
        'start_values':}}``.
    system : InterconnectedSystem, NonlinearIOSystem or list of them
        Either the closed loop of the pure-Python run, whose subsystem
        called ``name`` (default ``'plant'``) the FMU replaces — the rest of
        its subsystems are rewired by signal name and the result carries
        the loop's output and state names — or the rest of the loop itself
        (its inputs must be FMU outputs by mapped name).
    T : float
        Stop time.
    step : float
        Communication step size (s).  The last step is shortened to end at
        ``T``; output times off the grid are added as communication points.
    X0 : array_like, optional
        Initial state of ``system`` (the loop's state vector, as for the
        pure-Python run); the entries of the replaced plant become the FMU's
        start values of the matching state variables.  Default: zeros for
        the blocks, the FMU's own start values for the FMU.
    timepts : array_like, optional
        Output grid (default: every communication point).
    mapping, parameters, start_values : dict, optional
        As for :func:`nfblocks.fmu_plant` (single-FMU form).  FMU inputs that
        no signal drives (e.g. ``tau_d`` without a disturbance block) keep
        their start values.
    method : str, optional
        Integrator of the rest of the loop: ``'RK4'`` (default; fixed step,
        ``substeps`` per communication step) or a :func:`scipy.integrate.solve_ivp`
        method, restarted at every communication point with
        ``solve_ivp_kwargs``.  The rest is evaluated with nfblocks' scheduled
        evaluator (:mod:`nfblocks.engine.scheduled`) when it applies.
    hold : {'extrapolate', 'sample'}, optional
        The value of the FMU inputs held over each step (see above).
    interpolate : bool, optional
        Interpolate the FMU outputs linearly over each step for the rest of
        the loop (default True); False holds them at their ``t_k`` values.
    t0 : float, optional
        Start time (default 0).

    Returns
    -------
    control.TimeResponseData
        Same output, state and input names as the pure-Python run of
        ``system``; FMU states that the FMU does not expose are NaN.

    Raises
    ------
    FMUError
        An FMI call returned Discard, Error or Fatal; ``.time`` and
        ``.status`` say when and what, ``.result`` holds the response up to
        that time.
    """
    master = Cosimulation(fmu, system, step=step, mapping=mapping, parameters=parameters,
                          start_values=start_values, name=name, method=method,
                          substeps=substeps, solve_ivp_kwargs=solve_ivp_kwargs,
                          interpolate=interpolate, hold=hold)
    try:
        return master.run(T, X0=X0, timepts=timepts, t0=t0)
    finally:
        master.close()


def replace_subsystem(loop, block, name=None):
    """The interconnected ``loop`` with its subsystem ``name`` replaced by ``block``.

    The blocks are rewired by signal name (the nfblocks convention), keeping
    the loop's external inputs, outputs and name, so that e.g. a scenario's
    Python plant can be swapped for :func:`nfblocks.fmu_plant`::

        loop = replace_subsystem(scenario.system, fmu_plant(bundled_arm_fmu()))

    Parameters
    ----------
    loop : control.InterconnectedSystem
    block : control.InputOutputSystem
    name : str, optional
        The subsystem to replace (default ``block.name``).

    Returns
    -------
    control.InterconnectedSystem
        With ``x0`` gathered from the blocks' declared ``x0`` (zero for
        blocks that are not :class:`nfblocks.Block`), as
        :func:`nfblocks.closed_loop` does.
    """
    if not isinstance(loop, ct.InterconnectedSystem):
        raise TypeError(f"loop must be a control.InterconnectedSystem, got {type(loop).__name__}")
    if not isinstance(block, ct.InputOutputSystem):
        raise TypeError(f"block must be a control.InputOutputSystem, got {type(block).__name__}")
    name = block.name if name is None else name
    names = [s.name for s in loop.syslist]
    if name not in names:
        raise ValueError(f"loop has no subsystem named {name!r}; its subsystems are {names}")
    check_wired_by_name(loop)
    syslist = [block if s.name == name else s for s in loop.syslist]
    new = ct.interconnect(syslist, inputs=list(loop.input_labels),
                          outputs=list(loop.output_labels), name=loop.name, check_unused=False)
    new.x0 = initial_state(new)
    return new
