"""A fixed-step co-simulation master: Co-Simulation FMUs in a loop of
python-control blocks."""

from __future__ import annotations

import math
import numbers
import warnings
import weakref
from collections.abc import Mapping

import numpy as np
import control as ct

from ._fmi import CS, FMUError, FMULoadError, FMUTerminated, Instance, load
from ._names import loop_name, resolve_mapping, settable
from ..blocks._block import initial_state
from ..engine.graph import check_wired_by_name

__all__ = ['cosimulate', 'Cosimulation']


class _Slave:
    """One Co-Simulation FMU of the master (holds one use of the FMU file
    until :meth:`release` or garbage collection)."""

    def __init__(self, name, path, mapping=None, parameters=None, start_values=None):
        lib = self.lib = load(path)
        self._release = weakref.finalize(self, lib.release)
        self.inst = None
        try:
            self._setup(name, mapping, parameters, start_values)
        except BaseException:
            self.release()
            raise

    def _setup(self, name, mapping, parameters, start_values):
        lib = self.lib
        md = lib.md
        if md.coSimulation is None:
            raise FMULoadError(
                lib.path, "has no Co-Simulation interface; wrap a Model Exchange FMU with "
                "nfblocks.fmu_plant() and simulate the loop instead", who='cosimulate')
        lib.functions(CS)     # the binary is there and loads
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

    def release(self):
        """Free the instance and give back the use of the FMU file (idempotent)."""
        self.free()
        self._release()


def _real(name, value, *, positive=False):
    """``value`` as a finite float, or ValueError/TypeError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"cosimulate: {name} must be a real number"
                        + (" > 0" if positive else "") + f", got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (positive and not v > 0):
        raise ValueError(f"cosimulate: {name} must be a finite number"
                         + (" > 0" if positive else "") + f", got {value!r}")
    return v


def _bad(labels, values):
    """The labels of the non-finite values."""
    return [lab for lab, v in zip(labels, np.atleast_1d(values)) if not np.isfinite(v)]


_SOLVE_IVP_METHODS = ('RK23', 'RK45', 'DOP853', 'Radau', 'BDF', 'LSODA')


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
    :meth:`close` (or use ``with``) to free the FMUs and give back their
    files (the extracted folders are removed when nothing else uses them);
    a closed master cannot run again.  A master that fails to build frees
    what it had loaded before raising.
    """

    def __init__(self, fmu, system, *, step, mapping=None, parameters=None,
                 start_values=None, name='plant', method='RK4', substeps=1,
                 solve_ivp_kwargs=None, interpolate=True, hold='extrapolate'):
        self.slaves = []
        self.closed = False
        if isinstance(fmu, Mapping):
            if not fmu:
                raise ValueError("cosimulate: fmu is an empty dict; expected {name: path} "
                                 "or {name: {'path': ...}}")
            specs = {}
            for k, v in fmu.items():
                if not isinstance(k, str) or not k:
                    raise TypeError(f"cosimulate: the FMU names (keys of fmu) must be "
                                    f"non-empty str, got {k!r}")
                specs[k] = dict(v) if isinstance(v, Mapping) else {'path': v}
                if 'path' not in specs[k]:
                    raise ValueError(f"cosimulate: fmu[{k!r}] has no 'path'; expected "
                                     "{'path': file, 'mapping': ..., 'parameters': ..., "
                                     "'start_values': ...}")
        else:
            if not isinstance(name, str) or not name:
                raise TypeError(f"cosimulate: name must be a non-empty str, got {name!r}")
            specs = {name: {'path': fmu, 'mapping': mapping, 'parameters': parameters,
                            'start_values': start_values}}
        self.step = _real('step (the communication step, s)', step, positive=True)
        if isinstance(substeps, (bool, np.bool_)) or not isinstance(
                substeps, numbers.Integral) or substeps < 1:
            raise ValueError(f"cosimulate: substeps must be a positive int, got {substeps!r}")
        if not isinstance(interpolate, (bool, np.bool_)):
            raise TypeError(f"cosimulate: interpolate must be True or False, got "
                            f"{interpolate!r}")
        self.interpolate = bool(interpolate)
        if hold not in ('sample', 'extrapolate'):
            raise ValueError(f"cosimulate: hold must be 'sample' or 'extrapolate', got {hold!r}")
        self.hold = hold
        if not isinstance(method, str):
            raise TypeError(f"cosimulate: method must be a str, got {method!r}")
        if method.upper() != 'RK4' and method not in _SOLVE_IVP_METHODS:
            raise ValueError(f"cosimulate: method must be 'RK4' or a solve_ivp method "
                             f"{list(_SOLVE_IVP_METHODS)}, got {method!r}")
        self.method = method
        self.substeps = int(substeps)
        if solve_ivp_kwargs is not None and not isinstance(solve_ivp_kwargs, Mapping):
            raise TypeError(f"cosimulate: solve_ivp_kwargs must be a dict or None, got "
                            f"{solve_ivp_kwargs!r}")
        self.solve_ivp_kwargs = dict(solve_ivp_kwargs or {})
        try:
            for k, spec in specs.items():
                spec = dict(spec)
                path = spec.pop('path')
                unknown = set(spec) - {'mapping', 'parameters', 'start_values'}
                if unknown:
                    raise ValueError(f"cosimulate: unknown FMU option(s) {sorted(unknown)} for {k!r}")
                self.slaves.append(_Slave(k, path, **spec))
            self._connect(system, specs)
        except BaseException:
            self.close()
            raise

    def _connect(self, system, specs):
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
        """Free the FMU instances and give back the FMU files (their extracted
        folders are removed when nothing else uses them); the master cannot
        run after that."""
        self.closed = True
        for s in self.slaves:
            s.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _grid(self, T, timepts, t0):
        T = _real('T (the stop time, s)', T)
        if not T > t0:
            raise ValueError(f"cosimulate: T must be a stop time > t0 = {t0:g}, got {T!r}")
        if self.step > (T - t0) * (1 + 1e-12):
            raise ValueError(
                f"cosimulate: step = {self.step:g} is longer than the horizon T - t0 = "
                f"{T - t0:g}; expected 0 < step <= T - t0")
        n = int(round((T - t0) / self.step))
        if abs(t0 + n * self.step - T) > 1e-9 * max(1.0, abs(T)):
            n = int(math.ceil((T - t0) / self.step))
        comm = t0 + self.step * np.arange(n + 1)
        comm[-1] = T
        if timepts is None:
            return comm, np.arange(comm.size)
        try:
            out = np.asarray(timepts, dtype=float).ravel()
        except (TypeError, ValueError):
            raise TypeError(f"cosimulate: timepts must be an array of times, got "
                            f"{timepts!r}") from None
        if not np.all(np.isfinite(out)):
            raise ValueError(f"cosimulate: timepts must be finite, got {timepts!r}")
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
        """Co-simulate from ``t0`` to ``T``; returns ``control.TimeResponseData``
        (see :func:`cosimulate` for the arguments, the warnings and the errors)."""
        if self.closed:
            raise RuntimeError("cosimulate: this Cosimulation was closed (its FMUs are "
                               "freed); make a new one")
        rest, loop = self.rest, self.loop
        delim = ct.config.defaults['iosys.state_name_delim']
        t0 = _real('t0 (the start time, s)', t0)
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
            try:
                x0 = np.asarray(X0, dtype=float).ravel()
            except (TypeError, ValueError):
                raise TypeError(f"cosimulate: X0 must be an array of numbers, got "
                                f"{X0!r}") from None
            if not np.all(np.isfinite(x0)):
                bad = [lab for lab, v in zip(labels, np.broadcast_to(x0, (len(labels),)))
                       if not np.isfinite(v)] if x0.size in (1, len(labels)) else []
                raise ValueError("cosimulate: X0 must be finite, got non-finite entries"
                                 + (f" for the states {bad}" if bad else f" in {X0!r}"))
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

        def read_fmus(k, t_from):
            for s, vrs in fmu_sources:
                vals = s.inst.get_real(vrs)
                if not np.isfinite(vals).all():
                    diverged(k, float(grid[k + 1] if k >= 0 else grid[0]),
                             f"the FMU {s.name!r} ({s.lib.path!r}) returned non-finite "
                             "outputs", _bad(s.outputs, vals),
                             f" (after fmi2DoStep from t = {t_from:.9g})"
                             if t_from is not None else " (at the start)")
                sig.update(zip(s.outputs, vals))

        def record(k):
            for j in rec_at.get(k, ()):
                for i, lab in enumerate(out_labels):
                    Y[i, j] = sig[lab]
                for i, (kind, src) in enumerate(st_src):
                    if kind == 'r':
                        X[i, j] = xr[src]
                    elif kind == 'f':
                        val = src[0].inst.get_real([src[1]])[0]
                        if not math.isfinite(val):
                            diverged(k - 1, float(grid[k]),
                                     f"the FMU {src[0].name!r} ({src[0].lib.path!r}) "
                                     "returned a non-finite state", [labels[i]])
                        X[i, j] = val

        def rest_diverged(k, t, yr):
            diverged(k - 1, float(t), "the rest of the loop has non-finite outputs",
                     _bad(self.rest_outputs, yr))

        def diverged(k_good, t, what, bad, detail=''):
            """Stop with SimulationDiverged; the response keeps the records up
            to communication point ``k_good``."""
            from ..engine.simulation import SimulationDiverged
            done = int(np.searchsorted(out_idx, k_good, side='right')) if k_good >= 0 else 0
            last = f"t = {grid[out_idx][done - 1]:.9g}" if done else "no time point"
            text = (f"cosimulate: {what} {bad} at t = {t:.9g}{detail}; the run stops "
                    f"there (err.response holds the run up to {last})")
            resp = result(done, False, text)
            err = SimulationDiverged(text, t, resp, bad)
            err.result = resp
            raise err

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
        read_fmus(-1, None)
        ur = np.array([sig[n] for n in self.rest_inputs])
        for k in range(grid.size):
            t = grid[k]
            yr = np.atleast_1d(outf(t, xr, ur)) if rest.noutputs else np.zeros(0)
            yr_ok = np.isfinite(yr).all()
            sig.update(zip(self.rest_outputs, yr))
            record(k)
            if k == nsteps:
                if not yr_ok:
                    rest_diverged(k, t, yr)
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
                if status not in (0, 1):
                    done = int(np.searchsorted(out_idx, k, side='right'))
                    err = s.inst.error('fmi2DoStep', status, float(t))   # the log as it is
                    if status == 2 and s.inst.terminated():
                        # the FMU asks to end the simulation: a normal end, earlier
                        t_end = s.inst.last_successful_time()
                        when = f"t = {t_end:.9g}" if t_end is not None else \
                            f"the step from t = {float(t):.9g} to {float(t + h):.9g}"
                        text = (f"cosimulate: the FMU {s.name!r} ({s.lib.path!r}) asked to "
                                f"terminate at {when} (fmi2DoStep returned fmi2Discard with "
                                f"fmi2Terminated set); the run ends at t = {float(t):.9g} "
                                f"instead of T = {float(grid[-1]):.9g}")
                        resp = result(done, True, text)
                        resp.terminated = True
                        warnings.warn(text, FMUTerminated, stacklevel=3)
                        return resp
                    err.result = err.response = result(done, False, str(err))
                    raise err
            if not yr_ok:
                # checked after the FMUs' step, so that an FMU that refuses the
                # value says so itself (an FMUCallError naming fmi2DoStep)
                rest_diverged(k, t, yr)
            read_fmus(k, float(t))
            ur1 = np.array([sig[n] for n in self.rest_inputs])
            advance(t, h, ur, ur1)
            if not np.isfinite(xr).all():
                diverged(k, float(grid[k + 1]), "the states of the rest of the loop became "
                         "non-finite", _bad(rest.state_labels, xr))
            ur = ur1
        resp = result(nrec, True, None)
        resp.terminated = False
        return resp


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
        Communication step size (s), a finite number with
        ``0 < step <= T - t0``.  The last step is shortened to end at
        ``T``; output times off the grid are added as communication points.
    X0 : array_like, optional
        Initial state of ``system`` (the loop's state vector, as for the
        pure-Python run); the entries of the replaced plant become the FMU's
        start values of the matching state variables.  Default: zeros for
        the blocks, the FMU's own start values for the FMU.
    timepts : array_like, optional
        Output grid (default: every communication point).
    mapping, parameters, start_values : dict, optional
        As for :func:`nfblocks.fmu_plant` (single-FMU form), values checked
        the same way.  FMU inputs that no signal drives (e.g. ``tau_d``
        without a disturbance block) keep their start values.  Only Real
        inputs and outputs are exchanged with the loop (discrete Real inputs
        too: FMI 2.0 lets a Co-Simulation FMU's inputs change between
        steps); Integer, Boolean and String variables keep their start
        values.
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
        ``resp.terminated`` is True when an FMU asked to end the simulation
        before ``T`` (see Warns).

    Raises
    ------
    FMULoadError
        An FMU file is missing or not a usable FMI 2.0 Co-Simulation FMU
        (the message names the file and the problem); also a ValueError.
    FMUValueError
        A parameter or start value is refused before it reaches the FMU
        (unknown variable, wrong type, non-finite value); also a ValueError.
    FMUCallError
        An FMI call returned Discard, Error or Fatal; ``.function``,
        ``.time`` and ``.status`` say which, when and what, ``.result``
        (also ``.response``) holds the response up to that time.
    nfblocks.SimulationDiverged
        An FMU output or state, or a state or output of the rest of the
        loop, became non-finite; ``.response`` (also ``.result``) holds the
        response up to the last communication point where all were finite,
        ``.signals`` names the offending signals.
    ValueError, TypeError
        A bad argument (e.g. ``step`` not in ``(0, T - t0]``, a non-finite
        ``T``, ``t0``, ``X0`` or ``timepts``); the message names it, its value
        and what was expected.

    Warns
    -----
    FMUTerminated
        An FMU asked to end the simulation (``fmi2DoStep`` returned
        ``fmi2Discard`` with the ``fmi2Terminated`` status set): the run
        ends at the last communication point before, and the response
        (``success`` True, ``terminated`` True) says so in its message.

    Warnings
    --------
    An FMU is native code: loading it runs its shared library inside this
    Python process with your user's rights, with no sandbox.  Load only FMUs
    from sources you trust.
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
