"""Step control of the co-simulation master (not public API): the
communication steps, fixed or adapted to an estimate of the coupling error.

* :func:`fixed_grid`, :func:`output_times` -- the communication points of
  a fixed step and the requested output times;
* :func:`choose_estimator` -- the coupling-error estimator of a run
  (``'doubling'``: a step taken again as two half steps after a rollback of
  the FMUs; ``'defect'``: the held inputs against the mean of the
  consistent ones, no rollback);
* :class:`Stepping` -- a base of the master's run: one communication step
  (FMUs first, then the rest of the loop integrated over the same
  interval), the rollback, the estimate, the fixed-step and ``'auto'``
  loops; :class:`CouplingErrorWarning` when the estimate exceeds ``tol``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ._coupling import Coupling, StepFailed, nonfinite
from ._rest import integrate

__all__ = ['CouplingErrorWarning', 'Stepping', 'fixed_grid', 'output_times',
           'choose_estimator']


class CouplingErrorWarning(UserWarning):
    """The estimated coupling error of a co-simulation exceeds ``tol``.

    Issued by :func:`cosimulate` once per run: with a fixed ``step`` when
    the error estimate of some step exceeds ``tol`` (the message gives the
    largest estimate, its time and a step that should meet ``tol``), with
    ``step='auto'`` when ``tol`` cannot be met even at ``min_step``.  Turn
    it into an error with ``warnings.simplefilter('error',
    CouplingErrorWarning)``.
    """


#: step-size control: safety factor, bounds of the change per step
_SAFETY, _GROW, _SHRINK = 0.9, 2.0, 0.2


def output_times(timepts, t0, T):
    """``timepts`` as an increasing float array within ``[t0, T]``, or
    TypeError/ValueError saying what is wrong."""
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


def fixed_grid(step, T, timepts, t0, variable_step):
    """The communication points of a fixed ``step`` from ``t0`` to the stop
    time ``T`` (> t0; the last step shortened to end at ``T``), with the
    output times ``timepts`` (None: every point) added as points, and the
    index of each output time among them; ``variable_step``: whether every
    FMU accepts a step off the grid."""
    if step > (T - t0) * (1 + 1e-12):
        raise ValueError(
            f"cosimulate: step = {step:g} is longer than the horizon T - t0 = "
            f"{T - t0:g}; expected 0 < step <= T - t0")
    n = int(round((T - t0) / step))
    if abs(t0 + n * step - T) > 1e-9 * max(1.0, abs(T)):
        n = int(math.ceil((T - t0) / step))
    comm = t0 + step * np.arange(n + 1)
    comm[-1] = T
    if timepts is None:
        return comm, np.arange(comm.size)
    out = output_times(timepts, t0, T)
    tol = 1e-9 * max(1.0, abs(T))
    allt = np.union1d(comm, out)
    keep = np.concatenate(([True], np.diff(allt) > tol))
    allt = allt[keep]
    idx = np.clip(np.searchsorted(allt, out - tol), 0, allt.size - 1)
    if not variable_step and allt.size != comm.size:
        raise ValueError(
            "cosimulate: timepts off the communication grid need an FMU with "
            "canHandleVariableCommunicationStepSize")
    return allt, idx


def choose_estimator(estimator, step, tol, slaves):
    """The coupling-error estimator of a run: ``estimator`` as given
    (None: ``'doubling'`` when every FMU can roll back, else ``'defect'``),
    None without ``tol``; ValueError when the FMUs cannot do what ``step``
    and the estimator need."""
    if step == 'auto':
        fixed = [s.name for s in slaves if not s.variable_step]
        if fixed:
            raise ValueError(
                f"cosimulate: step='auto' needs FMUs that accept a variable communication "
                f"step; {fixed} do not declare canHandleVariableCommunicationStepSize")
    cannot = [s.name for s in slaves if not s.can_rollback]
    if estimator == 'doubling' and cannot:
        raise ValueError(
            f"cosimulate: estimator='doubling' needs FMUs that can save and restore "
            f"their state (canGetAndSetFMUstate and fmi2GetFMUstate/fmi2SetFMUstate); "
            f"{cannot} cannot: use estimator='defect'")
    if tol is None:
        chosen = None
    elif estimator is None:
        chosen = 'defect' if cannot else 'doubling'
    else:
        chosen = estimator
    if chosen == 'doubling' and not all(s.variable_step for s in slaves):
        raise ValueError(
            "cosimulate: the step-doubling error estimate takes half steps, which needs "
            "FMUs with canHandleVariableCommunicationStepSize; use estimator='defect'")
    return chosen


class Stepping(Coupling):
    """Communication steps of a run: a base class of the master's run,
    above :class:`~._coupling.Coupling` (each step ends with the coupling
    solved at its end point).

    The run provides, besides what :class:`~._coupling.Coupling` needs,
    ``dyn`` (the rest's right-hand side), ``grid`` (fixed step) or ``T``,
    ``t0`` and ``out_times`` (``'auto'``), the records (``row``,
    ``record_fixed``, ``record_auto``, ``wanted``) and the errors
    (``step_failed``, ``rest_diverged``).
    """

    def init_stepping(self):
        """The coupling-error estimate (``estimator``, ``p`` its order,
        ``err_names`` the compared signals) and the step counters."""
        m, slaves = self.m, self.slaves
        self.estimator = m.estimator
        self.extrapolate = m.hold == 'extrapolate'
        self.p = 2 if self.extrapolate else 1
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
        self.at_min_over = 0
        from ..engine.simulation import solver_hints
        self.jumps = np.asarray(solver_hints(self.rest)[0], dtype=float)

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
        self.xr = integrate(self.m.method, lambda tt, x: dyn(tt, x, uf(tt)), t, self.xr,
                            t + h, m, self.m.solve_ivp_kwargs)

    def check_xr(self, k, t_at, trial):
        if not np.isfinite(self.xr).all():
            if trial:
                raise StepFailed()
            self.diverged(k, float(t_at), "the states of the rest of the loop became "
                          "non-finite", nonfinite(self.rest.state_labels, self.xr))

    def macro(self, k, t, h, trial=False):
        """One communication step from the consistent point ``t`` (index
        ``k``) to ``t + h``, ending consistent there.  ``trial``: a failure
        that a rollback undoes raises StepFailed instead of the error."""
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
                raise StepFailed()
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
            raise StepFailed()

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
                except StepFailed:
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
                except StepFailed:
                    ok = False
                self.restore(snap)
                if ok:
                    try:
                        self.macro(k, t, 0.5 * hs, trial=True)
                        tm = t + 0.5 * hs
                        mid = self.row(k + 1, tm, trial=True) if self.wanted(tm) else None
                        self.macro(k + 1, tm, 0.5 * hs, trial=True)
                        B = self.vals()
                    except StepFailed:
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
