"""A co-simulation master: Co-Simulation FMUs in a loop of python-control
blocks, with a fixed or an adaptive communication step."""

from __future__ import annotations

import ctypes
import math
import numbers
import warnings
import weakref
from collections.abc import Mapping

import numpy as np
import control as ct

from ._fmi import (CS, FMUError, FMULoadError, FMUTerminated, FMUValueError, Instance, load,
                   _vr_array)
from ._names import loop_name, resolve_mapping, settable
from .._checks import real
from ..blocks._block import initial_state
from ..engine import fixed_step as _fixed_step
from ..engine.graph import check_wired_by_name

__all__ = ['cosimulate', 'Cosimulation', 'CouplingErrorWarning', 'CouplingLoopWarning',
           'CouplingLoopError']


class CouplingErrorWarning(UserWarning):
    """The estimated coupling error of a co-simulation exceeds ``tol``.

    Issued by :func:`cosimulate` once per run: with a fixed ``step`` when
    the error estimate of some step exceeds ``tol`` (the message gives the
    largest estimate, its time and a step that should meet ``tol``), with
    ``step='auto'`` when ``tol`` cannot be met even at ``min_step``.  Turn
    it into an error with ``warnings.simplefilter('error',
    CouplingErrorWarning)``.
    """


class CouplingLoopWarning(UserWarning):
    """The algebraic loop through FMU outputs with direct feedthrough did
    not converge at a communication point (the message names the FMU(s),
    the time and the residual); the run goes on with the last iterate.
    ``strict=True`` raises :class:`CouplingLoopError` instead."""


class CouplingLoopError(RuntimeError):
    """The algebraic loop through FMU outputs with direct feedthrough did
    not converge (``strict=True``).

    Attributes
    ----------
    time : float
        The communication point.
    residual : float
        The largest residual ``|y_new - y|`` of the feedthrough outputs.
    fmus : list of str
        The FMUs in the loop.
    signals : list of str
        The feedthrough outputs iterated on.
    response : control.TimeResponseData
        The run up to the last communication point before (also ``result``).
    """

    def __init__(self, message, time=None, residual=None, fmus=(), signals=(),
                 response=None):
        super().__init__(message)
        self.time, self.residual = time, residual
        self.fmus, self.signals = list(fmus), list(signals)
        self.response = self.result = response


#: the FMU variable types exchanged with the loop
_EXCHANGED = ('Real', 'Integer', 'Enumeration', 'Boolean')
_STATE_FUNCS = ('fmi2GetFMUstate', 'fmi2SetFMUstate', 'fmi2FreeFMUstate')


def _is_discrete(v):
    """Whether an FMU variable only changes at events (FMI 2.0: every
    non-Real variable, and Real ones not declared continuous)."""
    return v.type != 'Real' or (v.variability or 'continuous') != 'continuous'


def _groups(variables):
    """(type, positions, value references) for each exchanged type present."""
    out = []
    for kind in ('Real', 'Integer', 'Boolean'):
        pos = [i for i, v in enumerate(variables)
               if (v.type == kind or kind == 'Integer' and v.type == 'Enumeration')]
        if pos:
            out.append((kind, np.array(pos, dtype=int),
                        [variables[i].valueReference for i in pos]))
    return out


class _Slave:
    """One Co-Simulation FMU of the master (holds one use of the FMU file
    until :meth:`release` or garbage collection)."""

    def __init__(self, name, path, mapping=None, parameters=None, start_values=None):
        lib = self.lib = load(path)
        self._release = weakref.finalize(self, lib.release)
        self.inst = None
        self._states = {}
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
        funcs = lib.functions(CS)     # the binary is there and loads
        self.name = name
        self.names = names = resolve_mapping(lib, mapping)
        self.items = settable(lib, parameters, names, 'parameters') + \
            settable(lib, start_values, names, 'start_values')
        ex = lambda v: v.type in _EXCHANGED and loop_name(names, v.name) is not None  # noqa: E731
        self.in_v = [v for v in md.modelVariables if v.causality == 'input' and ex(v)]
        self.out_v = [v for v in md.modelVariables if v.causality == 'output' and ex(v)]
        self.inputs = [loop_name(names, v.name) for v in self.in_v]
        self.outputs = [loop_name(names, v.name) for v in self.out_v]
        self.in_types = [v.type for v in self.in_v]
        self.out_types = [v.type for v in self.out_v]
        self.in_discrete = np.array([_is_discrete(v) for v in self.in_v], dtype=bool)
        self.out_discrete = np.array([_is_discrete(v) for v in self.out_v], dtype=bool)
        # ModelStructure/Outputs: the variables each output depends on (None:
        # not declared, which FMI 2.0 reads as "depends on every known")
        deps = {}
        for u in md.outputs:
            if u.variable is not None:
                deps[u.variable.name] = None if u.dependencies is None else \
                    {d.name for d in u.dependencies}
        self.out_deps = [deps.get(v.name) for v in self.out_v]
        self._out_groups = _groups(self.out_v)
        self._out_real_only = all(t == 'Real' for t in self.out_types)
        self._out_vr = [v.valueReference for v in self.out_v]
        self.states_v = [d.variable.derivative for d in md.derivatives
                         if d.variable.derivative is not None]
        self.states = [loop_name(names, v.name) for v in self.states_v]
        self.variable_step = bool(md.coSimulation.canHandleVariableCommunicationStepSize)
        self.can_rollback = bool(md.coSimulation.canGetAndSetFMUstate) and \
            all(f in funcs for f in _STATE_FUNCS)
        self.set_driven([])

    # ------------------------------------------------------------ lifetime
    def begin(self, t0, extra_items):
        """A fresh or reset instance in initialization mode at ``t0``."""
        self.free_states()
        if self.inst is not None:
            try:
                self.inst.call('fmi2Reset')
            except (FMUError, KeyError):
                # no usable fmi2Reset: start from a fresh instance instead
                self.free()
        if self.inst is None:
            self.inst = Instance(self.lib, CS, self.name)
        self.inst.call('fmi2SetupExperiment', 0, 0.0, float(t0), 0, 0.0)
        self.inst.set_values(self.items + extra_items)
        self.inst.call('fmi2EnterInitializationMode')

    def end_init(self):
        self.inst.call('fmi2ExitInitializationMode')

    def free_states(self):
        """Free the FMU states taken by :meth:`save_state` (idempotent)."""
        states, self._states = self._states, {}
        inst = self.inst
        if inst is None or not inst.live[0]:
            return
        for st in states.values():
            if st:
                inst.f['fmi2FreeFMUstate'](inst.c, ctypes.byref(st))

    def free(self):
        self.free_states()
        if self.inst is not None:
            self.inst.free()
            self.inst = None

    def release(self):
        """Free the instance and give back the use of the FMU file (idempotent)."""
        self.free()
        self._release()

    # ------------------------------------------------------------ values
    def read_outputs(self):
        """The exchanged outputs as floats, in :attr:`outputs` order."""
        if self._out_real_only:
            return self.inst.get_real(self._out_vr)
        out = np.empty(len(self.out_v))
        for kind, pos, vrs in self._out_groups:
            if kind == 'Real':
                out[pos] = self.inst.get_real(vrs)
                continue
            n = len(vrs)
            buf = (ctypes.c_int * n)()
            self.inst.call('fmi2GetInteger' if kind == 'Integer' else 'fmi2GetBoolean',
                           _vr_array(vrs), n, buf)
            out[pos] = buf[:] if kind == 'Integer' else [1.0 if b else 0.0 for b in buf]
        return out

    def set_driven(self, idx):
        """Remember which inputs (indices into :attr:`in_v`) the loop drives."""
        self.driven_idx = list(idx)
        self.driven = bool(self.driven_idx)
        self.driven_names = [self.inputs[i] for i in self.driven_idx]
        self.driven_vr = [self.in_v[i].valueReference for i in self.driven_idx]
        self.driven_cont = np.array([not self.in_discrete[i] for i in self.driven_idx],
                                    dtype=bool)
        self._in_groups = _groups([self.in_v[i] for i in self.driven_idx])
        self._in_real_only = all(self.in_types[i] == 'Real' for i in self.driven_idx)

    def _integer(self, pos, value, t, kind):
        i = self.driven_idx[pos]
        v = float(value)
        name, var = self.inputs[i], self.in_v[i]
        label = repr(name) if name == var.name else f"{name!r} (FMU variable {var.name!r})"
        near = round(v) if math.isfinite(v) else None
        if near is None or abs(v - near) > 1e-9 * max(1.0, abs(v)) or \
                (kind == 'Boolean' and near not in (0, 1)) or not -2 ** 31 <= near < 2 ** 31:
            want = "0 or 1 (False or True)" if kind == 'Boolean' else \
                "an integer (within 1e-9, in the 32-bit range)"
            raise FMUValueError(
                f"cosimulate: the {var.type} input {label} of the FMU {self.name!r} "
                f"({self.lib.path!r}) must be {want}, got {v!r} at t = {t:.9g}",
                path=self.lib.path)
        return int(near)

    def set_inputs(self, values, t):
        """Set the driven inputs to ``values`` (Integer and Boolean ones
        rounded, FMUValueError naming the input for a value that is not)."""
        if self._in_real_only:
            self.inst.set_real(self.driven_vr, values)
            return
        for kind, pos, vrs in self._in_groups:
            if kind == 'Real':
                self.inst.set_real(vrs, np.asarray(values)[pos])
                continue
            n = len(vrs)
            buf = (ctypes.c_int * n)(*[self._integer(p, values[p], t, kind) for p in pos])
            self.inst.call('fmi2SetInteger' if kind == 'Integer' else 'fmi2SetBoolean',
                           _vr_array(vrs), n, buf)

    # ------------------------------------------------------------ rollback
    def save_state(self, slot):
        st = self._states.get(slot)
        if st is None:
            st = self._states[slot] = ctypes.c_void_p()
        self.inst.call('fmi2GetFMUstate', ctypes.byref(st))

    def restore_state(self, slot):
        self.inst.call('fmi2SetFMUstate', self._states[slot])


def _real(name, value, *, positive=False):
    """``value`` as a finite float, or ValueError/TypeError naming ``name``."""
    return real(f"cosimulate: {name}", value, positive=positive)


def _optional_real(name, value):
    return None if value is None else _real(name, value, positive=True)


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
    """Co-simulation master (see :func:`cosimulate` for the scheme and the
    arguments).

    An instance keeps the FMU instances so that :meth:`run` can be called
    again (each run resets the FMUs with ``fmi2Reset``, or re-instantiates
    an FMU whose reset fails, and initializes them afresh, so reruns
    reproduce a run exactly).  Call :meth:`close` (or use ``with``) to free
    the FMUs and give back their files (the extracted folders are removed
    when nothing else uses them); a closed master cannot run again.  A
    master that fails to build frees what it had loaded before raising.

    Attributes
    ----------
    step : float or 'auto'
    tol : float or None
    estimator : {'doubling', 'defect'} or None
        The coupling-error estimator used (None: no ``tol``, no estimate).
    slaves : list
        The FMUs (internal objects; ``.name``, ``.inputs``, ``.outputs``,
        ``.can_rollback``).

    Examples
    --------
    >>> import nfblocks as nfb
    >>> from nfblocks.fmu import Cosimulation, bundled_arm_fmu
    >>> from nfblocks.paper.scenarios import build
    >>> sc = build(1, 'nfn', T=0.2)
    >>> with Cosimulation(bundled_arm_fmu(), sc.system, step='auto', tol=1e-4) as m:
    ...     resp = m.run(sc.T)
    >>> m.estimator, bool(resp.nsteps > 0)
    ('doubling', True)
    """

    def __init__(self, fmu, system, *, step, mapping=None, parameters=None,
                 start_values=None, name='plant', method='RK4', substeps=1,
                 solve_ivp_kwargs=None, interpolate=True, hold='extrapolate',
                 tol=None, min_step=None, max_step=None, first_step=None, estimator=None,
                 error_signals=None, loop_tol=1e-10, loop_maxiter=100, strict=False):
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
        if isinstance(step, str):
            if step != 'auto':
                raise ValueError(f"cosimulate: step must be a number > 0 (s) or 'auto', "
                                 f"got {step!r}")
            self.step = 'auto'
        else:
            self.step = _real('step (the communication step, s)', step, positive=True)
        self.tol = _optional_real('tol (the coupling-error tolerance)', tol)
        self.min_step = _optional_real('min_step (s)', min_step)
        self.max_step = _optional_real('max_step (s)', max_step)
        self.first_step = _optional_real('first_step (s)', first_step)
        if self.step == 'auto':
            if self.tol is None:
                raise ValueError("cosimulate: step='auto' needs tol (the coupling-error "
                                 "tolerance, in the units of the compared signals)")
            if self.min_step is not None and self.max_step is not None and \
                    self.min_step > self.max_step:
                raise ValueError(f"cosimulate: min_step = {self.min_step:g} is larger than "
                                 f"max_step = {self.max_step:g}")
        else:
            given = [k for k, v in (('min_step', min_step), ('max_step', max_step),
                                    ('first_step', first_step)) if v is not None]
            if given:
                raise ValueError(f"cosimulate: {', '.join(given)} apply to step='auto' only "
                                 f"(the step is fixed at {self.step:g} s)")
        if estimator not in (None, 'doubling', 'defect'):
            raise ValueError(f"cosimulate: estimator must be None, 'doubling' or 'defect', "
                             f"got {estimator!r}")
        if error_signals is not None:
            if isinstance(error_signals, str) or not all(
                    isinstance(s, str) for s in error_signals) or not len(error_signals):
                raise TypeError(f"cosimulate: error_signals must be a non-empty list of "
                                f"signal names, got {error_signals!r}")
            error_signals = list(error_signals)
        if error_signals is not None and self.tol is None:
            raise ValueError("cosimulate: error_signals needs tol (there is no estimate "
                             "without it)")
        self.error_signals = error_signals
        self.loop_tol = _real('loop_tol (the algebraic-loop tolerance)', loop_tol,
                              positive=True)
        if isinstance(loop_maxiter, (bool, np.bool_)) or not isinstance(
                loop_maxiter, numbers.Integral) or loop_maxiter < 1:
            raise ValueError(f"cosimulate: loop_maxiter must be a positive int, got "
                             f"{loop_maxiter!r}")
        self.loop_maxiter = int(loop_maxiter)
        if not isinstance(strict, (bool, np.bool_)):
            raise TypeError(f"cosimulate: strict must be True or False, got {strict!r}")
        self.strict = bool(strict)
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
            self._choose_estimator(estimator)
        except BaseException:
            self.close()
            raise

    def _choose_estimator(self, estimator):
        if self.step == 'auto':
            fixed = [s.name for s in self.slaves if not s.variable_step]
            if fixed:
                raise ValueError(
                    f"cosimulate: step='auto' needs FMUs that accept a variable communication "
                    f"step; {fixed} do not declare canHandleVariableCommunicationStepSize")
        cannot = [s.name for s in self.slaves if not s.can_rollback]
        if estimator == 'doubling' and cannot:
            raise ValueError(
                f"cosimulate: estimator='doubling' needs FMUs that can save and restore "
                f"their state (canGetAndSetFMUstate and fmi2GetFMUstate/fmi2SetFMUstate); "
                f"{cannot} cannot: use estimator='defect'")
        if self.tol is None:
            self.estimator = None
        elif estimator is None:
            self.estimator = 'defect' if cannot else 'doubling'
        else:
            self.estimator = estimator
        if self.estimator == 'doubling' and not all(s.variable_step for s in self.slaves):
            raise ValueError(
                "cosimulate: the step-doubling error estimate takes half steps, which needs "
                "FMUs with canHandleVariableCommunicationStepSize; use estimator='defect'")

    def _connect(self, system, specs):
        blocks, self.loop = _blocks_of(system, set(specs))
        from ..engine.graph import flatten
        from ..engine.hybrid import events_of
        evented = [name for b in blocks for blk, name in flatten(b).leaves
                   if events_of(blk) is not None]
        if evented:
            raise ValueError(
                f"cosimulate: the blocks {evented} of the rest of the loop declare events "
                f"(nfblocks.Events), which the co-simulation master does not locate; run "
                f"the loop with nfblocks.simulate instead, the FMU as a Model Exchange "
                f"block (nfblocks.fmu_plant)")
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

    @staticmethod
    def _output_times(timepts, t0, T):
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
        return out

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
        out = self._output_times(timepts, t0, T)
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

    def _auto_times(self, T, timepts, t0):
        """Stop time and requested output times (None: every accepted point)."""
        T = _real('T (the stop time, s)', T)
        if not T > t0:
            raise ValueError(f"cosimulate: T must be a stop time > t0 = {t0:g}, got {T!r}")
        if timepts is None:
            return T, None
        return T, self._output_times(timepts, t0, T)

    def run(self, T, *, X0=None, timepts=None, t0=0.0):
        """Co-simulate from ``t0`` to ``T``.

        Parameters
        ----------
        T : float
            Stop time.
        X0, timepts, t0
            As for :func:`cosimulate`.

        Returns
        -------
        control.TimeResponseData
            See :func:`cosimulate`.

        Raises
        ------
        RuntimeError
            The master was closed.
        FMUError, nfblocks.SimulationDiverged, CouplingLoopError, ValueError, TypeError
            See :func:`cosimulate`.
        """
        if self.closed:
            raise RuntimeError("cosimulate: this Cosimulation was closed (its FMUs are "
                               "freed); make a new one")
        r = _Run(self, T, X0, timepts, t0)
        try:
            return r.go()
        finally:
            for s in self.slaves:
                s.free_states()


class _StepFailed(Exception):
    """Internal: a trial step failed in a way that a rollback undoes (an
    fmi2Discard, a non-finite value): reject it."""


class _Ended(Exception):
    """Internal: an FMU asked to terminate; ``.response`` ends the run."""

    def __init__(self, response):
        super().__init__()
        self.response = response


#: step-size control: safety factor, bounds of the change per step
_SAFETY, _GROW, _SHRINK = 0.9, 2.0, 0.2


class _Run:
    """One run of a :class:`Cosimulation` (its mutable state)."""

    def __init__(self, master, T, X0, timepts, t0):
        self.m = m = master
        rest, loop = self.rest, self.loop = m.rest, m.loop
        self.slaves = slaves = m.slaves
        delim = ct.config.defaults['iosys.state_name_delim']
        self.t0 = t0 = _real('t0 (the start time, s)', t0)
        self.auto = m.step == 'auto'
        if self.auto:
            self.T, self.out_times = m._auto_times(T, timepts, t0)
        else:
            self.grid, self.out_idx = m._grid(T, timepts, t0)
            self.T = float(self.grid[-1])

        # initial states
        xr = np.zeros(rest.nstates)
        extra = {s.name: [] for s in slaves}
        if loop is not None:
            labels = loop.state_labels
        else:
            labels = list(rest.state_labels) + [f"{s.name}{delim}{x}" for s in slaves
                                                for x in s.states]
        if X0 is None and loop is not None:
            X0 = initial_state(loop)    # as nfblocks.simulate does
        if X0 is None:              # the blocks' own initial states, FMUs' start values
            xr[:] = initial_state(rest)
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
                for s in slaves:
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
        self.xr, self.extra, self.labels = xr, extra, labels
        out_labels = list(loop.output_labels) if loop is not None else \
            list(dict.fromkeys([o for s in slaves for o in s.outputs] + m.rest_outputs))
        known = set(m.rest_outputs).union(*[s.outputs for s in slaves])
        unknown = [lab for lab in out_labels if lab not in known]
        if unknown:
            raise ValueError(
                f"cosimulate: the loop outputs {unknown} are neither outputs of its other "
                "blocks nor (mapped) FMU outputs")
        self.out_labels = out_labels
        types = {}
        for s in slaves:
            types.update(zip(s.outputs, s.out_types))
        self.signal_types = {lab: types.get(lab, 'Real') for lab in out_labels}

        # signal plumbing: which FMU inputs the loop drives, which FMU
        # outputs feed through from them
        disc = {}
        for s in slaves:
            missing = [n for n in s.inputs if n not in m.rest_outputs and
                       not any(n in o.outputs for o in slaves)]
            s.set_driven([i for i, n in enumerate(s.inputs) if n not in missing])
            driven_fmu = {s.in_v[i].name for i in s.driven_idx}
            s.ft_idx = [j for j, d in enumerate(s.out_deps)
                        if s.driven and (d is None or d & driven_fmu)]
            disc.update(zip(s.outputs, s.out_discrete))
        self.ft = [s for s in slaves if s.ft_idx]
        self.ft_names = [s.outputs[j] for s in self.ft for j in s.ft_idx]
        self.ft_cont = np.array([not s.out_discrete[j] for s in self.ft for j in s.ft_idx],
                                dtype=bool)
        self.ft_into_rest = any(n in m.rest_inputs for n in self.ft_names)
        # discrete FMU outputs are held over a step for the rest, not interpolated
        self.ur_disc = np.array([bool(disc.get(n, False)) for n in m.rest_inputs], dtype=bool)

        # what to record
        st_src = []
        rpos = {lab: i for i, lab in enumerate(rest.state_labels)}
        for lab in labels:
            if lab in rpos:
                st_src.append(('r', rpos[lab]))
                continue
            src = ('nan', None)
            for s in slaves:
                pre = s.name + delim
                if lab.startswith(pre) and lab[len(pre):] in s.states:
                    src = ('f', (s, s.states_v[s.states.index(lab[len(pre):])].valueReference))
            st_src.append(src)
        self.st_src = st_src
        self.in_labels = list(loop.input_labels) if loop is not None else []
        self.records = []          # (communication point index, time, Y row, X row)
        if not self.auto:
            self.rec_at = {}
            for j, k in enumerate(self.out_idx):
                self.rec_at.setdefault(int(k), []).append(j)

        # the coupling-error estimate
        self.estimator = m.estimator
        self.p = 2 if m.hold == 'extrapolate' else 1
        if self.estimator == 'doubling':
            cands = list(dict.fromkeys(
                [n for s in slaves for n, d in zip(s.outputs, s.out_discrete) if not d]
                + m.rest_outputs))
            default = [n for s in slaves for n, d in zip(s.outputs, s.out_discrete) if not d]
            what = "FMU outputs and outputs of the rest of the loop"
        elif self.estimator == 'defect':
            cands = [n for s in slaves for n, c in zip(s.driven_names, s.driven_cont) if c]
            default = cands
            what = "continuous Real FMU inputs driven by the loop (the defect estimate " \
                "compares the held inputs)"
        else:
            cands = default = []
        if m.error_signals is not None and self.estimator is not None:
            bad = [n for n in m.error_signals if n not in cands]
            if bad:
                raise ValueError(f"cosimulate: error_signals {bad} are not among the {what}: "
                                 f"{cands}")
            self.err_names = list(m.error_signals)
        else:
            self.err_names = default
        if self.estimator == 'defect':
            self.err_pos = [(s, [i for i, n in enumerate(s.driven_names)
                                 if s.driven_cont[i] and n in self.err_names])
                            for s in slaves]
        self.errs, self.err_times, self.err_signals = [], [], []
        self.err_signal = None
        self.steps, self.nrejected, self.ndosteps = [], 0, 0
        self.loop_evals, self.loop_failures = 0, 0
        self.at_min_over = 0
        import time
        self.t_start = time.perf_counter()

        self.dyn, self.outf = m._evaluators()
        self.rk4 = m.method.upper() == 'RK4'
        self.extrapolate = m.hold == 'extrapolate'
        from ..engine.simulation import solver_hints
        self.jumps = np.asarray(solver_hints(rest)[0], dtype=float)
        self.sig = {}
        self.yr = np.zeros(0)
        self.yr_ok = True

    # ------------------------------------------------------------ records
    def row(self, k, t, trial=False):
        """The output and state values at the current point ``t``."""
        sig = self.sig
        Y = np.array([sig[lab] for lab in self.out_labels], dtype=float)
        X = np.full(len(self.labels), np.nan)
        for i, (kind, src) in enumerate(self.st_src):
            if kind == 'r':
                X[i] = self.xr[src]
            elif kind == 'f':
                val = src[0].inst.get_real([src[1]])[0]
                if not math.isfinite(val):
                    if trial:
                        raise _StepFailed()
                    self.diverged(k - 1, float(t),
                                  f"the FMU {src[0].name!r} ({src[0].lib.path!r}) "
                                  "returned a non-finite state", [self.labels[i]])
                X[i] = val
        return Y, X

    def record_fixed(self, k):
        js = self.rec_at.get(k, ())
        if js:
            t = float(self.grid[k])
            Y, X = self.row(k, t)
            for _ in js:
                self.records.append((k, t, Y, X))

    def record_auto(self, k, t, rowdata):
        out = self.out_times
        if out is None:
            self.records.append((k, t, *rowdata))
            return
        tol = 1e-9 * max(1.0, abs(self.T))
        while self._optr < out.size and out[self._optr] <= t + tol:
            if out[self._optr] >= t - tol:
                self.records.append((k, t, *rowdata))
            self._optr += 1

    def wanted(self, t):
        """Whether the point ``t`` is recorded (auto mode)."""
        out = self.out_times
        if out is None:
            return True
        tol = 1e-9 * max(1.0, abs(self.T))
        i = np.searchsorted(out, t - tol)
        return i < out.size and out[i] <= t + tol

    def result(self, upto=None, success=True, message=None):
        recs = self.records if upto is None else [r for r in self.records if r[0] <= upto]
        n = len(recs)
        t = np.array([r[1] for r in recs], dtype=float)
        Y = np.array([r[2] for r in recs], dtype=float).T.reshape(len(self.out_labels), n)
        X = np.array([r[3] for r in recs], dtype=float).T.reshape(len(self.labels), n)
        m = self.m
        title = "Co-simulation, " + (f"adaptive step (tol {m.tol:g})" if self.auto
                                     else f"step {m.step:g} s")
        resp = ct.TimeResponseData(
            t, Y, X, np.zeros((len(self.in_labels), n)),
            output_labels=self.out_labels, state_labels=self.labels,
            input_labels=self.in_labels,
            sysname=self.loop.name if self.loop is not None else 'cosim', return_x=True,
            title=title, success=success, message=message, transpose=False,
            squeeze=False, issiso=False)
        resp.signal_types = dict(self.signal_types)
        resp.steps = np.array(self.steps, dtype=float)
        resp.nsteps = len(self.steps)
        resp.nrejected = self.nrejected
        resp.ndosteps = self.ndosteps
        resp.estimator = self.estimator
        resp.tol = m.tol
        if self.estimator is not None:
            resp.coupling_error = np.array(self.errs, dtype=float)
            resp.coupling_error_times = np.array(self.err_times, dtype=float)
            resp.coupling_error_signals = list(self.err_signals)
            ok = resp.coupling_error[np.isfinite(resp.coupling_error)]
            resp.max_coupling_error = float(ok.max()) if ok.size else float('nan')
        else:
            resp.coupling_error = resp.coupling_error_times = None
            resp.coupling_error_signals = None
            resp.max_coupling_error = None
        resp.loop_evaluations = self.loop_evals
        resp.loop_failures = self.loop_failures
        resp.terminated = False
        import time
        from ..engine.limits import RunInfo
        resp.run_info = RunInfo(backend='cosimulation', nfev=self.ndosteps,
                                wall_time=time.perf_counter() - self.t_start)
        return resp

    # ------------------------------------------------------------ errors
    def hint(self):
        """Why a run may blow up, and what to do."""
        m = self.m
        h = f"{m.step:g} s" if not self.auto else \
            (f"{self.steps[-1]:g} s" if self.steps else "the first step")
        text = (f"; if the loop is stable in continuous time, the communication step "
                f"({h}) is probably too large for this explicit coupling: try a smaller step, "
                f"or step='auto' with a tol")
        ok = [(e, t) for e, t in zip(self.errs, self.err_times) if np.isfinite(e)]
        if ok:
            e, t = max(ok)
            text += f" (the largest coupling-error estimate so far was {e:.3g} at t = {t:.6g})"
        return text

    def diverged(self, k_good, t, what, bad, detail=''):
        """Stop with SimulationDiverged; the response keeps the records up
        to communication point ``k_good``."""
        from ..engine.simulation import SimulationDiverged
        recs = [r for r in self.records if r[0] <= k_good]
        last = f"t = {recs[-1][1]:.9g}" if recs else "no time point"
        text = (f"cosimulate: {what} {bad} at t = {t:.9g}{detail}; the run stops "
                f"there (err.response holds the run up to {last})" + self.hint())
        resp = self.result(k_good, False, text)
        err = SimulationDiverged(text, t, resp, bad)
        err.result = resp
        raise err

    def rest_diverged(self, k, t):
        self.diverged(k - 1, float(t), "the rest of the loop has non-finite outputs",
                      _bad(self.m.rest_outputs, self.yr))

    def step_failed(self, s, status, k, t, h, trial):
        err = s.inst.error('fmi2DoStep', status, float(t))   # the log as it is
        if status == 2 and s.inst.terminated():
            # the FMU asks to end the simulation: a normal end, earlier
            t_end = s.inst.last_successful_time()
            when = f"t = {t_end:.9g}" if t_end is not None else \
                f"the step from t = {float(t):.9g} to {float(t + h):.9g}"
            text = (f"cosimulate: the FMU {s.name!r} ({s.lib.path!r}) asked to "
                    f"terminate at {when} (fmi2DoStep returned fmi2Discard with "
                    f"fmi2Terminated set); the run ends at t = {float(t):.9g} "
                    f"instead of T = {self.T:.9g}")
            resp = self.result(k, True, text)
            resp.terminated = True
            warnings.warn(text, FMUTerminated, stacklevel=5)
            raise _Ended(resp)
        if trial and status == 2:
            raise _StepFailed()
        if status == 2:
            err.args = (str(err) + self.hint(),)
        err.result = err.response = self.result(k, False, str(err))
        raise err

    # ------------------------------------------------------------ signals
    def rest_in(self):
        sig = self.sig
        return np.array([sig[n] for n in self.m.rest_inputs], dtype=float)

    def read_fmus(self, k, t_from, t_at, trial=False):
        for s in self.slaves:
            vals = s.read_outputs()
            if not np.isfinite(vals).all():
                if trial:
                    raise _StepFailed()
                self.diverged(k, float(t_at),
                              f"the FMU {s.name!r} ({s.lib.path!r}) returned non-finite "
                              "outputs", _bad(s.outputs, vals),
                              f" (after fmi2DoStep from t = {t_from:.9g})"
                              if t_from is not None else " (at the start)")
            self.sig.update(zip(s.outputs, vals))

    def eval_rest(self, t):
        rest = self.rest
        if rest.noutputs:
            self.yr = np.atleast_1d(self.outf(t, self.xr, self.rest_in()))
            self.sig.update(zip(self.m.rest_outputs, self.yr))
        self.yr_ok = bool(np.isfinite(self.yr).all())

    def _loop_map(self, t, z):
        """One pass around the algebraic loop: the feedthrough outputs ``z``
        -> the rest's outputs -> the FMU inputs (sampled) -> the FMUs'
        feedthrough outputs."""
        sig = self.sig
        sig.update(zip(self.ft_names, z))
        self.eval_rest(t)
        out = []
        for s in self.ft:
            s.set_inputs(np.array([sig[n] for n in s.driven_names], dtype=float), t)
            vals = s.read_outputs()
            out.append(vals[s.ft_idx])
        self.loop_evals += 1
        return np.concatenate(out)

    def _newton(self, t, z, gz):
        """A Newton step on ``G(z) - z = 0`` (finite-difference Jacobian over
        the continuous entries; discrete ones by substitution), or None."""
        c = np.flatnonzero(self.ft_cont)
        J = np.empty((c.size, c.size))
        for jj, j in enumerate(c):
            d = 1.4901161193847656e-08 * max(1.0, abs(z[j]))
            zp = z.copy()
            zp[j] += d
            J[:, jj] = (self._loop_map(t, zp)[c] - gz[c]) / d
        try:
            dz = np.linalg.solve(J - np.eye(c.size), -(gz[c] - z[c]))
        except np.linalg.LinAlgError:
            return None
        if not np.isfinite(dz).all():
            return None
        znew = gz.copy()
        znew[c] = z[c] + dz
        return znew

    def solve_loop(self, t, k_good=-1, trial=False):
        """Make the signals consistent at ``t``: the rest's outputs, and the
        algebraic loop through FMU outputs with direct feedthrough (see
        :func:`cosimulate`); ``k_good`` is the last point kept if it fails
        with ``strict``; in a ``trial`` step a loop that does not converge
        rejects the step (_StepFailed) instead."""
        self.eval_rest(t)
        if not self.ft:
            return
        m = self.m
        sig = self.sig
        z = np.array([sig[n] for n in self.ft_names], dtype=float)
        gz = self._loop_map(t, z)
        if not (np.isfinite(gz).all() and self.yr_ok):
            # non-finite from the start: the run's own checks report it
            sig.update(zip(self.ft_names, gz))
            return
        nc = int(self.ft_cont.sum())
        r = float(np.max(np.abs(gz - z))) if z.size else 0.0
        best = (r, z)
        newton, prev, it = False, None, 0
        while True:
            scale = max(1.0, float(np.max(np.abs(gz))) if gz.size else 1.0)
            if r <= m.loop_tol * scale:
                break
            it += 1
            if it >= m.loop_maxiter:
                if trial:
                    raise _StepFailed()
                self.loop_failed(t, k_good, best[0])
                gz = self._loop_map(t, best[1])      # back to the best iterate
                break
            if not newton and nc and prev is not None:
                rho = r / prev if prev > 0 else 0.0
                # Newton when the substitution does not contract, or would
                # take more passes than a few Newton steps
                if rho >= 1.0 or (rho > 0 and math.log(m.loop_tol * scale / r)
                                  / math.log(rho) > 3 * (nc + 1)):
                    newton = True
            prev = r
            znew = self._newton(t, z, gz) if newton else None
            z = gz if znew is None else znew
            gz = self._loop_map(t, z)
            if not (np.isfinite(gz).all() and self.yr_ok):
                # the iteration ran away
                if trial:
                    raise _StepFailed()
                self.loop_failed(t, k_good, best[0])
                gz = self._loop_map(t, best[1])
                break
            r = float(np.max(np.abs(gz - z))) if z.size else 0.0
            if r < best[0]:
                best = (r, z)
        sig.update(zip(self.ft_names, gz))

    def loop_failed(self, t, k_good, r):
        self.loop_failures += 1
        m = self.m
        names = [s.name for s in self.ft]
        text = (f"cosimulate: the algebraic loop through the feedthrough outputs "
                f"{self.ft_names} of the FMU(s) {names} did not converge at t = {t:.9g}: "
                f"residual {r:.3g} after {m.loop_maxiter} passes (loop_tol = "
                f"{m.loop_tol:g})")
        if m.strict:
            text += " (strict=True)"
            raise CouplingLoopError(text, float(t), float(r), names, self.ft_names,
                                     self.result(k_good, False, text))
        if self.loop_failures == 1:
            warnings.warn(text + "; the run goes on with the last iterate (warned once per "
                          "run; resp.loop_failures counts them)",
                          CouplingLoopWarning, stacklevel=5)

    # ------------------------------------------------------------ stepping
    def save(self):
        for s in self.slaves:
            s.save_state(0)
        return (self.xr.copy(), self.ur.copy(), dict(self.sig), self.yr.copy(), self.yr_ok,
                [(s.prev, s.last) for s in self.slaves])

    def restore(self, snap):
        for s in self.slaves:
            s.restore_state(0)
        xr, ur, sig, yr, ok, per = snap
        self.xr, self.ur, self.yr, self.yr_ok = xr.copy(), ur.copy(), yr.copy(), ok
        self.sig = dict(sig)
        for s, (prev, last) in zip(self.slaves, per):
            s.prev, s.last = prev, last

    def jump_between(self, a, b):
        """Whether a block of the rest declares a breakpoint in (a, b]:
        then the last two points straddle a jump and give no slope."""
        jumps = self.jumps
        i = np.searchsorted(jumps, a, side='right')
        return i < jumps.size and jumps[i] <= b

    def advance(self, t, h, ur0, ur1):
        """Integrate the rest over [t, t+h]; FMU outputs ur0 -> ur1 (linear,
        or held: discrete ones always)."""
        rest = self.rest
        if rest.nstates == 0:
            return
        dyn, m = self.dyn, self.m.substeps
        if self.m.interpolate:
            slope = (ur1 - ur0) / h
            if self.ur_disc.any():
                slope = np.where(self.ur_disc, 0.0, slope)
            uf = lambda tt: ur0 + (tt - t) * slope  # noqa: E731
        else:
            uf = lambda tt: ur0  # noqa: E731
        if self.rk4:                 # the engine's RK4, m steps
            self.xr = _fixed_step.integrate(
                'RK4', lambda tt, x: dyn(tt, x, uf(tt)), t, self.xr, t + h, m)
        else:
            from scipy.integrate import solve_ivp
            sol = solve_ivp(lambda tt, x: dyn(tt, x, uf(tt)), (t, t + h), self.xr,
                            method=self.m.method, **self.m.solve_ivp_kwargs)
            if not sol.success:
                raise RuntimeError(f"cosimulate: integrating the rest of the loop failed "
                                   f"at t = {t:g}: {sol.message}")
            self.xr = sol.y[:, -1].copy()

    def check_xr(self, k, t_at, trial):
        if not np.isfinite(self.xr).all():
            if trial:
                raise _StepFailed()
            self.diverged(k, float(t_at), "the states of the rest of the loop became "
                          "non-finite", _bad(self.rest.state_labels, self.xr))

    def macro(self, k, t, h, trial=False):
        """One communication step from the consistent point ``t`` (index
        ``k``) to ``t + h``, ending consistent there.  ``trial``: a failure
        that a rollback undoes raises _StepFailed instead of the error."""
        sig = self.sig
        half = 0.5 * h
        for s in self.slaves:
            if not s.driven:
                continue
            val = np.array([sig[n] for n in s.driven_names], dtype=float)
            hold = val
            if self.extrapolate:
                # hold the step average predicted from the slope of the
                # last two points; a slope from an interval shorter than
                # h/2 (an off-grid output time) is not trusted: the
                # previous slope is kept; across a declared jump there is
                # no slope (the sampled value is held); discrete inputs
                # are sampled
                prev = s.prev
                slope = None
                if prev is not None and not self.jump_between(prev[0], t):
                    dt_prev = t - prev[0]
                    slope = (val - prev[1]) / dt_prev if dt_prev >= 0.5 * h else prev[2]
                s.prev = (t, val, slope)
                if slope is not None:
                    if s.driven_cont.all():
                        hold = val + slope * half
                    else:
                        hold = val + np.where(s.driven_cont, slope * half, 0.0)
            s.last = (val, hold)
            s.set_inputs(hold, float(t))
        # noSetFMUStatePriorToCurrentPoint: a trial step may be rolled
        # back to before its communication point, so the FMU must keep
        # what it needs for that
        for s in self.slaves:
            status = s.inst.f['fmi2DoStep'](s.inst.c, t, h, 0 if trial else 1)
            if status not in (0, 1):
                self.step_failed(s, status, k, t, h, trial)
        self.ndosteps += 1
        if not self.yr_ok:
            # checked after the FMUs' step, so that an FMU that refuses the
            # value says so itself (an FMUCallError naming fmi2DoStep)
            if trial:
                raise _StepFailed()
            self.rest_diverged(k, t)
        t1 = t + h
        self.read_fmus(k, float(t), t1, trial)
        ur0 = self.ur
        ur1 = self.rest_in()
        x_start = self.xr
        self.advance(t, h, ur0, ur1)
        self.check_xr(k, t1, trial)
        self.solve_loop(t1, k, trial)
        if self.ft_into_rest and self.rest.nstates:
            # the rest saw the feedthrough outputs as the FMUs gave them at
            # t + h, computed with the held inputs; once more with the
            # consistent ones (second order again)
            ur1c = self.rest_in()
            if not np.array_equal(ur1c, ur1) and np.isfinite(ur1c).all():
                self.xr = x_start
                self.advance(t, h, ur0, ur1c)
                self.check_xr(k, t1, trial)
                self.solve_loop(t1, k, trial)
        # the FMU outputs change at t + h only through the feedthrough loop
        self.ur = self.rest_in() if self.ft else ur1
        if trial and not self.yr_ok:
            raise _StepFailed()

    def vals(self):
        sig = self.sig
        return np.array([sig[n] for n in self.err_names], dtype=float)

    def maxdiff(self, a, b, factor=1.0):
        """max |a - b| * factor over the compared signals, and which one."""
        if not a.size:
            return 0.0, None
        d = np.abs(a - b)
        i = int(np.argmax(d))
        self.err_signal = self.err_names[i]
        return float(d[i]) * factor, self.err_names[i]

    def defect(self):
        """The defect of the held inputs over the step just taken:
        max |(u_k + u_k+1) / 2 - u_held| over the compared inputs."""
        e, which = 0.0, None
        sig = self.sig
        for s, pos in self.err_pos:
            if not pos or s.last is None:
                continue
            val, hold = s.last
            new = np.array([sig[s.driven_names[i]] for i in pos], dtype=float)
            d = np.abs(0.5 * (val[pos] + new) - hold[pos])
            i = int(np.argmax(d))
            if d[i] >= e:
                e, which = float(d[i]), s.driven_names[pos[i]]
        self.err_signal = which
        return e

    # ------------------------------------------------------------ runs
    def start(self):
        t0 = self.t0
        for s in self.slaves:
            s.prev = s.last = None
            s.begin(t0, self.extra[s.name])
        if self.ft:
            # FMUs with direct feedthrough: their inputs are set from the
            # loop's consistent initial outputs before initialization ends
            self.read_fmus(-1, None, t0)
            self.solve_loop(t0)
        for s in self.slaves:
            s.end_init()
        self.read_fmus(-1, None, t0)
        self.solve_loop(t0)
        self.ur = self.rest_in()

    def go(self):
        try:
            self.start()
            if self.auto:
                self.go_auto()
            else:
                self.go_fixed()
        except _Ended as end:
            return end.response
        resp = self.result()
        self.warn_coupling(resp)
        return resp

    def go_fixed(self):
        grid = self.grid
        nsteps = grid.size - 1
        doubling = self.estimator == 'doubling'
        factor = 2 ** self.p / (2 ** self.p - 1)
        for k in range(grid.size):
            t = grid[k]
            self.record_fixed(k)
            if k == nsteps:
                if not self.yr_ok:
                    self.rest_diverged(k, t)
                break
            h = grid[k + 1] - t
            B = None
            if doubling:
                snap = self.save()
                try:
                    self.macro(k, t, 0.5 * h, trial=True)
                    self.macro(k, t + 0.5 * h, 0.5 * h, trial=True)
                    B = self.vals()
                except _StepFailed:
                    B = None
                self.restore(snap)
            self.macro(k, t, h)
            self.steps.append(h)
            if doubling:
                err = self.maxdiff(self.vals(), B, factor)[0] if B is not None \
                    else float('nan')
                if B is None:
                    self.err_signal = None
            elif self.estimator == 'defect':
                err = self.defect()
            else:
                continue
            self.errs.append(err)
            self.err_times.append(float(grid[k + 1]))
            self.err_signals.append(self.err_signal)

    def go_auto(self):
        m = self.m
        t0, T = self.t0, self.T
        span = T - t0
        max_step = min(m.max_step if m.max_step is not None else 0.1 * span, span)
        min_step = m.min_step if m.min_step is not None else 1e-9 * max(span, 1.0)
        min_step = min(min_step, max_step)
        h = m.first_step if m.first_step is not None else 1e-3 * span
        h = min(max(h, min_step), max_step)
        tol, p = m.tol, self.p
        doubling = self.estimator == 'doubling'
        tt = 1e-12 * max(1.0, abs(T))
        targets = [T]
        if self.out_times is not None:
            targets += [float(x) for x in self.out_times if x > t0 + tt]
        targets += [float(x) for x in self.jumps if t0 + tt < x < T - tt]
        targets = np.unique(np.array(targets))
        targets = targets[np.concatenate(([True], np.diff(targets) > tt))]
        self._optr = 0
        k, t, it = 0, t0, 0
        self.record_auto(k, t, self.row(k, t))
        while True:
            while it < targets.size and targets[it] <= t + tt:
                it += 1
            if it >= targets.size:
                break
            nxt = targets[it]
            h = min(max(h, min_step), max_step)
            # clip to the next output time or breakpoint; a remainder shorter
            # than two steps is split evenly (a step is never stretched)
            land = t + h >= nxt
            hs = nxt - t if land else (0.5 * (nxt - t) if t + 2 * h > nxt else h)
            if doubling:
                snap = self.save()
                try:
                    self.macro(k, t, hs, trial=True)
                    A = self.vals()
                    ok = True
                except _StepFailed:
                    ok = False
                self.restore(snap)
                if ok:
                    try:
                        self.macro(k, t, 0.5 * hs, trial=True)
                        tm = t + 0.5 * hs
                        mid = self.row(k + 1, tm, trial=True) if self.wanted(tm) else None
                        self.macro(k + 1, tm, 0.5 * hs, trial=True)
                        B = self.vals()
                    except _StepFailed:
                        ok = False
                if not ok:
                    self.restore(snap)
                    if hs > min_step * (1 + 1e-9):
                        self.nrejected += 1
                        h = max(min_step, 0.25 * hs)
                        continue
                    # at the smallest step: take it plainly (the real error
                    # is raised if it fails again), without an estimate
                    self.macro(k, t, hs)
                    err = float('nan')
                    self.steps.append(hs)
                    pieces = []
                else:
                    err = self.maxdiff(A, B, 1 / (2 ** p - 1))[0]
                    if err > tol and hs > min_step * (1 + 1e-9):
                        self.restore(snap)
                        self.nrejected += 1
                        h = max(min_step, hs * max(_SHRINK, _SAFETY * (tol / err) ** (1 / (p + 1))))
                        continue
                    if err > tol:
                        self.at_min_over += 1
                    self.steps += [0.5 * hs, 0.5 * hs]
                    pieces = [(tm, mid)]
                q = p + 1
            else:
                self.macro(k, t, hs)
                err = self.defect()
                self.steps.append(hs)
                pieces = []
                if err > tol and hs <= min_step * (1 + 1e-9):
                    self.at_min_over += 1
                q = p
            if not np.isfinite(err):
                fac = 1.0
            elif err > 0:
                fac = min(_GROW, max(_SHRINK, _SAFETY * (tol / err) ** (1 / q)))
            else:
                fac = _GROW
            t_end = nxt if land else t + hs
            for tp, rowdata in pieces:
                k += 1
                if rowdata is not None:
                    self.record_auto(k, tp, rowdata)
            k += 1
            if self.wanted(t_end):
                self.record_auto(k, t_end, self.row(k, t_end))
            self.errs.append(err)
            self.err_times.append(float(t_end))
            self.err_signals.append(self.err_signal if np.isfinite(err) else None)
            t = t_end
            # a landing step shorter than proposed does not shrink the next one
            h = max(hs * fac, h if (land and hs < h and fac >= 1) else 0.0)

    def warn_coupling(self, resp):
        m = self.m
        if self.estimator is None or not self.errs:
            return
        errs = np.array(self.errs, dtype=float)
        ok = np.isfinite(errs)
        if not ok.any():
            return
        emax = float(errs[ok].max())
        if self.auto:
            if not self.at_min_over:
                return
            text = (f"cosimulate: the coupling-error estimate exceeds tol = {m.tol:g} on "
                    f"{self.at_min_over} step(s) at the smallest step allowed (min_step); "
                    f"the largest estimate is {emax:.3g} (estimator {self.estimator!r}); "
                    f"lower min_step or raise tol")
        else:
            if not emax > m.tol:
                return
            i = int(np.nanargmax(np.where(ok, errs, -np.inf)))
            over = int(np.sum(errs[ok] > m.tol))
            q = self.p + 1 if self.estimator == 'doubling' else self.p
            sugg = _SAFETY * m.step * (m.tol / emax) ** (1 / q)
            resp.suggested_step = sugg
            on = f" on {self.err_signals[i]!r}" if self.err_signals[i] else ""
            text = (f"cosimulate: the estimated coupling error reaches {emax:.3g}{on} at t = "
                    f"{self.err_times[i]:.6g}, above tol = {m.tol:g} on {over} of "
                    f"{errs.size} steps (estimator {self.estimator!r}, hold "
                    f"{m.hold!r}): the communication step {m.step:g} s is too large for "
                    f"this tol; the estimate scales as step**{q}, which puts a step that "
                    f"meets it near {sugg:.3g} s" + (
                        " (a rough guess: an estimate this far above tol means the "
                        "coupling is near its stability limit at this step)"
                        if emax > 100 * m.tol else "") + ", or use step='auto'")
        resp.message = text
        warnings.warn(text, CouplingErrorWarning, stacklevel=4)


def cosimulate(fmu, system, T, step, *, X0=None, timepts=None, mapping=None,
               parameters=None, start_values=None, name='plant', method='RK4',
               substeps=1, solve_ivp_kwargs=None, interpolate=True, hold='extrapolate',
               t0=0.0, tol=None, min_step=None, max_step=None, first_step=None,
               estimator=None, error_signals=None, loop_tol=1e-10, loop_maxiter=100,
               strict=False):
    """Co-simulate Co-Simulation FMU(s) in a loop of python-control blocks.

    The master.  At each communication point ``t_k`` it reads the FMU
    outputs, evaluates the rest of the loop's outputs (solving the
    algebraic loop through FMU outputs with direct feedthrough, see below),
    sets the FMU inputs and holds them constant over ``[t_k, t_k + h]``
    while every FMU advances with ``fmi2DoStep``; then the rest of the loop
    (continuous python-control blocks) is integrated over the same interval
    with the FMU outputs interpolated linearly between their values at
    ``t_k`` and ``t_k + h`` (discrete FMU outputs are held).  FMUs first,
    then the rest: a Gauss-Seidel order; the FMUs among themselves are
    Jacobi.  The step ``h`` is fixed (``step`` a number) or adapted to an
    error estimate (``step='auto'``).

    **Reading** (the value held): with ``hold='extrapolate'`` (default)
    the FMU input held over a step is the value predicted for the middle of
    the step by linear extrapolation from the last two communication points,
    which makes the coupling error second order in the step (on scenario 1,
    3.1e-4 rad at 1 ms, 8.5e-5 rad at 0.5 ms); ``hold='sample'`` holds the
    value sampled at ``t_k`` (first order: 2.0e-3 rad at 1 ms).  Either way
    the FMU sees a piecewise-constant input.  The slope is not trusted
    across a breakpoint declared by a block of the rest (a disturbance
    window, a payload switch: the sampled value is held for that step) nor
    from an interval shorter than half a step (an off-grid output time: the
    previous slope is kept).  Discrete inputs (Integer, Boolean, and Real
    inputs not declared continuous) are sampled, never extrapolated.

    **Reading** (direct feedthrough): an FMU output whose ModelStructure
    dependencies include an input the loop drives (or that declares none:
    FMI 2.0 then means "depends on everything") has direct feedthrough.
    When there is one, the master solves the algebraic loop "feedthrough
    outputs -> rest of the loop -> FMU inputs -> feedthrough outputs" at
    every communication point, FMI 2.0 allowing ``fmi2SetXXX`` and
    ``fmi2GetXXX`` repeatedly there: fixed-point substitution (set the
    sampled inputs, read the outputs again), switched to Newton steps with
    a finite-difference Jacobian (over the continuous Real outputs;
    discrete ones are substituted) when the substitution does not contract
    or would need more than ``3 (n + 1)`` passes for ``n`` outputs; it
    stops at ``max|y_new - y| <= loop_tol * max(1, max|y|)``.  At the start
    this is done in initialization mode, so the FMUs leave initialization
    with consistent inputs and ``y(t0)`` is that of the continuous loop.
    The rest of the loop, integrated over a step with the feedthrough
    outputs as the FMU gave them at ``t_k + h`` (computed with the held
    input), is integrated once more with the consistent values when they
    differ: this keeps the coupling second order.  Measured on a
    mass-spring-damper FMU whose acceleration output feeds back through a
    controller (tests/test_cosim_master.py; a loop that diverged at every
    step before): position error against the exact solution 7.9e-4,
    1.9e-4, 4.5e-5 at 40, 20, 10 ms (ratios 4.1, 4.2; 4.03, 4.05 once the
    FMU's own explicit-Euler error, 1.4e-5, is taken out), with
    ``hold='sample'`` 1.5e-2, 7.2e-3, 3.6e-3 (ratio 2.0); without the
    second integration the extrapolated hold fell back to first order.
    Without feedthrough nothing of this runs.

    **Reading** (the error estimate, ``tol``): two estimators of the local
    coupling error of a step.  ``'doubling'`` (the default when every FMU
    declares ``canGetAndSetFMUstate`` and exports
    ``fmi2GetFMUstate``/``fmi2SetFMUstate``, as the bundled arm FMU does):
    the step ``h`` is taken once, rolled back (FMU states with
    ``fmi2SetFMUstate``, the rest's state in Python) and taken again as two
    steps ``h/2``; the difference of the compared signals (by default the
    continuous FMU outputs), divided by ``2**p - 1`` (``p`` = 2 for
    ``'extrapolate'``, 1 for ``'sample'``), estimates the error of the
    two-half-step result (Richardson), in the units of those signals.
    ``'defect'`` (the default otherwise: re-instantiating an FMU to roll it
    back would cost more than the step): no rollback; after each step the
    input the FMU was held at is compared with the mean of the consistent
    inputs at both ends, ``max|(u_k + u_k+1)/2 - u_held|`` (an a posteriori
    estimate of the input's error, second order with ``'extrapolate'``,
    first with ``'sample'``), **in the units of the FMU inputs** (N for a
    force, N m for a torque), so ``tol`` is then an input tolerance.

    **Reading** (``step='auto'``): with ``'doubling'``, a step whose
    estimate exceeds ``tol`` is rejected (rolled back) and retried shorter;
    an accepted step keeps the two-half-step result (two communication
    steps); the next step is ``h * min(2, max(0.2, 0.9 (tol / err)**(1 /
    (p + 1))))``, within ``[min_step, max_step]``; a step that fails in a
    way a rollback undoes (an ``fmi2Discard``, a non-finite value) is
    retried at a quarter.  With ``'defect'`` no step can be rejected: the
    estimate after a step sets the next one (exponent ``1 / p``).  The
    steps land on the output times (``timepts``) and on the breakpoints
    declared by the rest's blocks.  ``tol`` bounds the *local* error per
    step of every compared signal, not the global error; on scenario 1
    (compared: the arm's angles and velocities) the angles' global error
    stayed well below it: 4.0e-5 rad over 1 s and over 10 s for ``tol =
    1e-3``, in 380 communication steps (687 ``fmi2DoStep`` rounds, 39
    rejected steps) over 1 s where a fixed step needs 1 ms (1000 steps,
    3.1e-4 rad) to stay within 1e-3 rad.  Comparing the angles only
    (``error_signals``) is cheaper but looser: 3.7e-4 rad for ``tol =
    1e-4``.  With a fixed step and ``tol``, the same estimate is
    computed on every step (with ``'doubling'`` the run still continues
    with the single step of length ``step``: it costs three
    ``fmi2DoStep`` per step, and the results are those of the run without
    ``tol``) and :class:`CouplingErrorWarning` says when it exceeds
    ``tol``, with a step that should meet it.  Without ``tol`` nothing is
    estimated and nothing is warned: no default tolerance fits every
    loop's units.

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
    step : float or 'auto'
        Communication step size (s), a finite number with
        ``0 < step <= T - t0`` (the last step is shortened to end at ``T``;
        output times off the grid are added as communication points), or
        ``'auto'``: adapted to ``tol`` (see above; needs FMUs with
        ``canHandleVariableCommunicationStepSize``).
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
        without a disturbance block) keep their start values.  Real,
        Integer, Enumeration and Boolean inputs and outputs are exchanged
        with the loop as float signals (``resp.signal_types`` keeps the FMU
        type of each output; Boolean as 0.0 / 1.0); an Integer or Boolean
        input is set with ``fmi2SetInteger``/``fmi2SetBoolean`` from the
        loop's value rounded, which must be within 1e-9 of an integer (of 0
        or 1 for a Boolean), else FMUValueError naming the input.  Discrete
        inputs (FMI 2.0 lets a Co-Simulation FMU's inputs change between
        steps) are set at communication points only, like all inputs.
        String variables keep their start values.
    method : str, optional
        Integrator of the rest of the loop: ``'RK4'`` (default; fixed step,
        ``substeps`` per communication step) or a :func:`scipy.integrate.solve_ivp`
        method, restarted at every communication point with
        ``solve_ivp_kwargs``.  The rest is evaluated with nfblocks' scheduled
        evaluator (:mod:`nfblocks.engine.scheduled`) when it applies.
    substeps : int, optional
        RK4 steps of the rest per communication step (default 1).
    solve_ivp_kwargs : dict, optional
        For a ``solve_ivp`` ``method``.
    hold : {'extrapolate', 'sample'}, optional
        The value of the FMU inputs held over each step (see above).
    interpolate : bool, optional
        Interpolate the FMU outputs linearly over each step for the rest of
        the loop (default True); False holds them at their ``t_k`` values.
    t0 : float, optional
        Start time (default 0).
    tol : float, optional
        Tolerance of the coupling-error estimate (absolute, in the units of
        the compared signals: see ``estimator``); needed by
        ``step='auto'``; with a fixed step it turns the estimate (and the
        warning) on.
    min_step, max_step, first_step : float, optional
        ``step='auto'`` only: the bounds of the step (default ``1e-9 max(1,
        T - t0)`` and ``(T - t0) / 10``) and the first step tried (default
        ``(T - t0) / 1000``); a ValueError with a fixed step.
    estimator : {None, 'doubling', 'defect'}, optional
        The error estimate (see above; default: ``'doubling'`` when every
        FMU can roll back, else ``'defect'``).  ``'doubling'`` with an FMU
        that cannot roll back is a ValueError.
    error_signals : list of str, optional
        The signals the estimate compares: for ``'doubling'`` any FMU or
        rest output (default: the continuous FMU outputs), for ``'defect'``
        driven continuous FMU inputs (default: all of them).
    loop_tol : float, optional
        Tolerance of the algebraic loop through feedthrough outputs
        (relative to ``max(1, max|y|)``; default 1e-10).
    loop_maxiter : int, optional
        Passes around that loop before giving up (default 100).
    strict : bool, optional
        Raise :class:`CouplingLoopError` when the loop does not converge
        (default False: warn once and go on with the last iterate).

    Returns
    -------
    control.TimeResponseData
        Same output, state and input names as the pure-Python run of
        ``system``; FMU states that the FMU does not expose are NaN.  Also:

        * ``terminated`` -- True when an FMU asked to end the simulation
          before ``T`` (see Warns);
        * ``steps`` -- the communication steps taken (s; an accepted
          doubled step counts as its two halves), ``nsteps`` their number;
        * ``nrejected`` -- steps rejected (``step='auto'``);
        * ``ndosteps`` -- rounds of ``fmi2DoStep`` (one call per FMU each),
          rejected and estimating ones included;
        * ``estimator``, ``tol``, ``coupling_error`` (the estimate of each
          accepted step, at ``coupling_error_times``, on the signal
          ``coupling_error_signals``), ``max_coupling_error``
          (None without ``tol``), ``suggested_step`` (fixed step above
          ``tol`` only);
        * ``signal_types`` -- ``{output: 'Real' | 'Integer' | 'Enumeration'
          | 'Boolean'}`` (the FMU type; 'Real' for the rest's outputs);
        * ``loop_evaluations``, ``loop_failures`` -- passes around the
          feedthrough loop, and points where it did not converge;
        * ``run_info`` -- a :class:`~nfblocks.RunInfo` (backend
          ``'cosimulation'``, ``nfev`` the slaves' ``fmi2DoStep`` calls,
          the wall time), as :func:`nfblocks.simulate`'s responses carry.

    Raises
    ------
    FMULoadError
        An FMU file is missing or not a usable FMI 2.0 Co-Simulation FMU
        (the message names the file and the problem); also a ValueError.
    FMUValueError
        A parameter or start value is refused before it reaches the FMU
        (unknown variable, wrong type, non-finite value), or the loop gives
        an Integer/Boolean input a value that is not one; also a ValueError.
    FMUCallError
        An FMI call returned Discard, Error or Fatal; ``.function``,
        ``.time`` and ``.status`` say which, when and what, ``.result``
        (also ``.response``) holds the response up to that time.  An
        ``fmi2Discard`` from ``fmi2DoStep`` (e.g. the bundled arm's "the
        state became non-finite") adds that the step is probably too large
        for the loop, with the largest error estimate so far.
    nfblocks.SimulationDiverged
        An FMU output or state, or a state or output of the rest of the
        loop, became non-finite; ``.response`` (also ``.result``) holds the
        response up to the last communication point where all were finite,
        ``.signals`` names the offending signals; the message says that a
        smaller step (or ``step='auto'``) is probably needed.
    CouplingLoopError
        ``strict=True`` and the feedthrough loop did not converge.
    ValueError, TypeError
        A bad argument (e.g. ``step`` not in ``(0, T - t0]`` nor 'auto',
        ``step='auto'`` without ``tol``, ``min_step`` with a fixed step, a
        non-finite ``T``, ``t0``, ``X0`` or ``timepts``); the message names
        it, its value and what was expected.

    Warns
    -----
    FMUTerminated
        An FMU asked to end the simulation (``fmi2DoStep`` returned
        ``fmi2Discard`` with the ``fmi2Terminated`` status set): the run
        ends at the last communication point before, and the response
        (``success`` True, ``terminated`` True) says so in its message.
    CouplingErrorWarning
        With a fixed step and ``tol``: the estimate exceeded ``tol``; with
        ``step='auto'``: ``tol`` could not be met at ``min_step``.  The
        response's ``message`` repeats it.
    CouplingLoopWarning
        The feedthrough loop did not converge at some point (once per run).

    Warnings
    --------
    An FMU is native code: loading it runs its shared library inside this
    Python process with your user's rights, with no sandbox.  Load only FMUs
    from sources you trust.

    Examples
    --------
    Scenario 1 of the paper with the bundled arm FMU, the step adapted to
    a coupling error of 1e-4 rad per step:

    >>> from nfblocks.fmu import bundled_arm_fmu, cosimulate
    >>> from nfblocks.paper.scenarios import build
    >>> sc = build(1, 'nfn', T=0.2)
    >>> resp = cosimulate(bundled_arm_fmu(), sc.system, sc.T, 'auto', tol=1e-4)
    >>> resp.estimator, bool(resp.max_coupling_error <= 1e-4)
    ('doubling', True)
    """
    master = Cosimulation(fmu, system, step=step, mapping=mapping, parameters=parameters,
                          start_values=start_values, name=name, method=method,
                          substeps=substeps, solve_ivp_kwargs=solve_ivp_kwargs,
                          interpolate=interpolate, hold=hold, tol=tol, min_step=min_step,
                          max_step=max_step, first_step=first_step, estimator=estimator,
                          error_signals=error_signals, loop_tol=loop_tol,
                          loop_maxiter=loop_maxiter, strict=strict)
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
