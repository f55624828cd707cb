"""The co-simulation master (not public API): :class:`Cosimulation` and
:func:`cosimulate`, Co-Simulation FMUs in a loop of python-control blocks.

:class:`Cosimulation` checks the arguments and holds the FMUs
(:class:`~._slave.Slave`) and the rest of the loop (:mod:`._rest`) between
runs; each run is a ``_Run``, which builds on the step control
(:class:`~._stepping.Stepping`) and the coupling at the communication points
(:class:`~._coupling.Coupling`) and keeps the records, the response and the
error reporting.  The layers below import nothing from here.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Mapping

import numpy as np
import control as ct

from ._fmi import FMUTerminated
from ._coupling import CouplingLoopError, CouplingLoopWarning, StepFailed, nonfinite
from ._rest import evaluators, rest_method, rest_of_loop
from ._slave import Slave, state_map
from ._stepping import (CouplingErrorWarning, Stepping, choose_estimator, fixed_grid,
                        output_times)
from .._checks import real

__all__ = ['cosimulate', 'Cosimulation', 'CouplingErrorWarning', 'CouplingLoopWarning',
           'CouplingLoopError']


def _real(name, value, *, positive=False):
    """``value`` as a finite float, or ValueError/TypeError naming ``name``."""
    return real(f"cosimulate: {name}", value, positive=positive)


def _optional_real(name, value):
    return None if value is None else _real(name, value, positive=True)


def _read_plan(st_src):
    """Where :meth:`_Run.row` reads the recorded states from, grouped:
    ``(positions, rest-state indices, [(slave, value references,
    positions)])``, one ``get_real`` call per FMU."""
    at = [i for i, (kind, _) in enumerate(st_src) if kind == 'r']
    fmus = {}
    for i, (kind, src) in enumerate(st_src):
        if kind == 'f':
            slave, vr = src
            fmus.setdefault(id(slave), (slave, [], []))
            fmus[id(slave)][1].append(vr)
            fmus[id(slave)][2].append(i)
    return (np.array(at, dtype=int),
            np.array([st_src[i][1] for i in at], dtype=int),
            [(slave, vrs, np.array(idx, dtype=int))
             for slave, vrs, idx in fmus.values()])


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
        self.method = rest_method(method)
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
                self.slaves.append(Slave(k, path, **spec))
            self.rest, self.loop, self.rest_inputs, self.rest_outputs = rest_of_loop(
                system, set(specs), [o for s in self.slaves for o in s.outputs])
            self.estimator = choose_estimator(estimator, self.step, self.tol, self.slaves)
        except BaseException:
            self.close()
            raise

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


class _Ended(Exception):
    """Internal: an FMU asked to terminate; ``.response`` ends the run."""

    def __init__(self, response):
        super().__init__()
        self.response = response


class _Run(Stepping):
    """One run of a :class:`Cosimulation` (its mutable state)."""

    def __init__(self, master, T, X0, timepts, t0):
        self.m = m = master
        rest, loop = self.rest, self.loop = m.rest, m.loop
        self.slaves = slaves = m.slaves
        self.t0 = t0 = _real('t0 (the start time, s)', t0)
        T = _real('T (the stop time, s)', T)
        if not T > t0:
            raise ValueError(f"cosimulate: T must be a stop time > t0 = {t0:g}, got {T!r}")
        self.auto = m.step == 'auto'
        if self.auto:
            # requested output times (None: every accepted point)
            self.T = T
            self.out_times = None if timepts is None else output_times(timepts, t0, T)
        else:
            self.grid, self.out_idx = fixed_grid(m.step, T, timepts, t0,
                                                 all(s.variable_step for s in slaves))
            self.T = float(self.grid[-1])

        # initial states, and where the recorded ones come from
        self.labels, self.xr, self.extra, self.st_src = state_map(rest, loop, slaves, X0)
        self.st_plan = _read_plan(self.st_src)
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
        self.init_coupling()

        # what to record
        self.in_labels = list(loop.input_labels) if loop is not None else []
        self.records = []          # (communication point index, time, Y row, X row)
        if not self.auto:
            self.rec_at = {}
            for j, k in enumerate(self.out_idx):
                self.rec_at.setdefault(int(k), []).append(j)

        # the coupling-error estimate, the step counters
        self.init_stepping()
        import time
        self.t_start = time.perf_counter()
        self.dyn, self.outf = evaluators(rest)

    # ------------------------------------------------------------ records
    def row(self, k, t, trial=False):
        """The output and state values at the current point ``t`` (each
        FMU's states read in one call)."""
        sig = self.sig
        Y = np.array([sig[lab] for lab in self.out_labels], dtype=float)
        X = np.full(len(self.labels), np.nan)
        at, src, fmus = self.st_plan
        X[at] = np.asarray(self.xr, dtype=float)[src]
        bad = []
        for slave, vrs, idx in fmus:
            vals = slave.inst.get_real(vrs)
            X[idx] = vals
            nonfinite = idx[~np.isfinite(vals)]
            if nonfinite.size:
                bad.append((int(nonfinite.min()), slave))
        if bad:
            i, slave = min(bad, key=lambda b: b[0])   # the first, in label order
            if trial:
                raise StepFailed()
            self.diverged(k - 1, float(t),
                          f"the FMU {slave.name!r} ({slave.lib.path!r}) "
                          "returned a non-finite state", [self.labels[i]])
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
                      nonfinite(self.m.rest_outputs, self.yr))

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
            raise StepFailed()
        if status == 2:
            err.args = (str(err) + self.hint(),)
        err.result = err.response = self.result(k, False, str(err))
        raise err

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


def cosimulate(fmu, system, T, step, *, X0=None, timepts=None, mapping=None,
               parameters=None, start_values=None, name='plant', method='RK4',
               substeps=1, solve_ivp_kwargs=None, interpolate=True, hold='extrapolate',
               t0=0.0, tol=None, min_step=None, max_step=None, first_step=None,
               estimator=None, error_signals=None, loop_tol=1e-10, loop_maxiter=100,
               strict=False):
    """Co-simulate Co-Simulation FMU(s) in a loop of python-control blocks.

    At each communication point ``t_k`` the master reads the FMU outputs,
    evaluates the outputs of the rest of the loop, sets the FMU inputs and
    holds them constant while every FMU advances to ``t_k + h`` with
    ``fmi2DoStep``; then the rest of the loop (the python-control blocks)
    is integrated over the same interval with the FMU outputs interpolated
    linearly between ``t_k`` and ``t_k + h`` (discrete ones held).  The
    step ``h`` is fixed (``step`` a number) or adapted to an estimate of
    the coupling error (``step='auto'``).

    * **Held input** (``hold``): ``'extrapolate'`` (default) holds the
      value predicted for the middle of the step from the last two points
      (second order in the step), ``'sample'`` the value at ``t_k`` (first
      order).  Across a breakpoint declared by a block of the rest, and for
      discrete inputs (Integer, Boolean, Real inputs not declared
      continuous), the sampled value is held.
    * **Direct feedthrough**: when an FMU output depends on an input the
      loop drives (per its ModelStructure, or when it declares no
      dependencies), the algebraic loop through it is solved at every
      communication point, at the start in initialization mode: fixed-point
      substitution, switched to Newton steps when it does not contract,
      until ``max|y_new - y| <= loop_tol * max(1, max|y|)``.
    * **Error estimate** (with ``tol``): ``'doubling'`` takes each step
      again as two half steps after rolling the FMUs back (they must
      support ``fmi2GetFMUstate``/``fmi2SetFMUstate``) and compares the
      signals ``error_signals``, in their units; ``'defect'`` (no rollback)
      compares the held input with the mean of the consistent inputs at
      both ends of the step, so ``tol`` is then in the units of the FMU
      inputs.  ``tol`` bounds the local error per step, not the global
      error.
    * **Adaptive step** (``step='auto'``): with ``'doubling'`` a step
      whose estimate exceeds ``tol`` is rolled back and retried shorter, an
      accepted one keeps the two-half-step result; with ``'defect'`` the
      estimate of a step sets the next one.  Steps stay within
      ``[min_step, max_step]`` and land on the output times and on the
      breakpoints of the rest's blocks.  With a fixed step, ``tol`` only
      turns the estimate on: :class:`CouplingErrorWarning` says when it is
      exceeded and suggests a step.

    The loop is rebuilt from its blocks by signal name; a loop wired
    otherwise (an explicit ``-1`` gain, say) is refused with a ValueError.

    Parameters
    ----------
    fmu : path, or dict
        A Co-Simulation FMU (e.g. :func:`nfblocks.fmu.bundled_arm_fmu`), or
        several as ``{name: path or {'path':, 'mapping':, 'parameters':,
        'start_values':}}``.
    system : InterconnectedSystem, NonlinearIOSystem or list of them
        The closed loop of the pure-Python run, whose subsystem called
        ``name`` the FMU replaces (the result then has the loop's output and
        state names), or the rest of the loop itself (its inputs must be
        FMU outputs by mapped name).
    T : float
        Stop time.
    step : float or 'auto'
        Communication step (s), ``0 < step <= T - t0`` (the last step ends
        at ``T``; output times off the grid are added as communication
        points), or ``'auto'`` (needs ``tol`` and FMUs with
        ``canHandleVariableCommunicationStepSize``).
    X0 : array_like, optional
        Initial state of ``system``, as for the pure-Python run; the entries
        of the replaced plant become start values of the FMU's matching
        state variables.  Default: the loop's ``x0``, else zeros for the
        blocks and the FMU's own start values.
    timepts : array_like, optional
        Output times (default: every communication point).
    mapping, parameters, start_values : dict, optional
        As for :func:`nfblocks.fmu_plant` (single-FMU form).  FMU inputs no
        signal drives keep their start values.  Real, Integer, Enumeration
        and Boolean inputs and outputs are exchanged as floats (Boolean as
        0.0 / 1.0); a value for an Integer or Boolean input must be within
        1e-9 of an integer (of 0 or 1).  String variables keep their start
        values.
    name : str, optional
        The subsystem of ``system`` the FMU replaces (default ``'plant'``).
    method : str, optional
        Integrator of the rest of the loop: a fixed-step method of
        :mod:`nfblocks.engine.fixed_step`, ``'Euler'``, ``'Heun'`` or
        ``'RK4'`` (default), taking ``substeps`` steps per communication
        step, or a :func:`scipy.integrate.solve_ivp` method (``'RK23'``,
        ``'RK45'``, ``'DOP853'``, ``'Radau'``, ``'BDF'``, ``'LSODA'``)
        restarted at every communication point with ``solve_ivp_kwargs``.
    substeps : int, optional
        Steps of a fixed-step ``method`` per communication step (default 1).
    solve_ivp_kwargs : dict, optional
        Options of a ``solve_ivp`` ``method``.
    interpolate : bool, optional
        Interpolate the FMU outputs linearly over each step for the rest of
        the loop (default True); False holds them at their ``t_k`` values.
    hold : {'extrapolate', 'sample'}, optional
        The FMU input held over each step (see above).
    t0 : float, optional
        Start time (default 0).
    tol : float, optional
        Tolerance of the coupling-error estimate (absolute, in the units of
        the compared signals); needed by ``step='auto'``.
    min_step, max_step, first_step : float, optional
        ``step='auto'`` only: the bounds of the step (default ``1e-9 max(1,
        T - t0)`` and ``(T - t0) / 10``) and the first step tried (default
        ``(T - t0) / 1000``).
    estimator : {None, 'doubling', 'defect'}, optional
        The error estimate (default: ``'doubling'`` when every FMU can roll
        back, else ``'defect'``).
    error_signals : list of str, optional
        The signals compared: for ``'doubling'`` FMU or rest outputs
        (default: the continuous FMU outputs), for ``'defect'`` driven
        continuous FMU inputs (default: all of them).
    loop_tol : float, optional
        Tolerance of the feedthrough loop (default 1e-10, see above).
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

        * ``terminated`` -- True when an FMU asked to end the run before ``T``;
        * ``steps`` (s), ``nsteps`` -- the communication steps taken (an
          accepted doubled step counts as its two halves);
        * ``nrejected`` -- steps rejected (``step='auto'``);
        * ``ndosteps`` -- rounds of ``fmi2DoStep``, rejected and estimating
          ones included;
        * ``estimator``, ``tol``, ``coupling_error`` (the estimate of each
          step, at ``coupling_error_times``, on ``coupling_error_signals``),
          ``max_coupling_error`` (None without ``tol``), ``suggested_step``
          (fixed step above ``tol`` only);
        * ``signal_types`` -- ``{output: 'Real' | 'Integer' | 'Enumeration'
          | 'Boolean'}``;
        * ``loop_evaluations``, ``loop_failures`` -- passes around the
          feedthrough loop, and points where it did not converge;
        * ``run_info`` -- a :class:`~nfblocks.RunInfo` (backend
          ``'cosimulation'``).

    Raises
    ------
    FMULoadError
        An FMU file is missing or not a usable Co-Simulation FMU; also a
        ValueError.
    FMUValueError
        A parameter or start value is refused, or the loop gives an
        Integer/Boolean input a value that is not one; also a ValueError.
    FMUCallError
        An FMI call returned Discard, Error or Fatal; ``.function``,
        ``.time`` and ``.status`` say which, when and what, ``.result``
        (also ``.response``) holds the response up to that time.
    nfblocks.SimulationDiverged
        An FMU output or state, or a state or output of the rest of the
        loop, became non-finite; ``.response`` (also ``.result``) holds the
        response up to the last finite point, ``.signals`` names the
        offending signals.  A smaller step (or ``step='auto'``) is probably
        needed.
    CouplingLoopError
        ``strict=True`` and the feedthrough loop did not converge.
    ValueError, TypeError
        A bad argument; the message names it, its value and what was
        expected.

    Warns
    -----
    FMUTerminated
        An FMU asked to end the simulation: the run ends at the last
        communication point before, with ``success`` and ``terminated``
        True.
    CouplingErrorWarning
        With a fixed step and ``tol``: the estimate exceeded ``tol``; with
        ``step='auto'``: ``tol`` could not be met at ``min_step``.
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
