"""The coupling at a communication point of the co-simulation master (not
public API): the signals exchanged between the FMUs and the rest of the
loop, and the algebraic loop through FMU outputs with direct feedthrough.

At a communication point the master reads the FMU outputs, evaluates the
rest of the loop's outputs and, when an FMU output depends on an input the
loop drives (its ModelStructure says so, or declares nothing), solves the
loop "feedthrough outputs -> rest of the loop -> FMU inputs -> feedthrough
outputs" (fixed-point substitution, switched to Newton steps when it does
not contract fast enough): :class:`Coupling`, a base of the master's run.
:class:`CouplingLoopWarning` and :class:`CouplingLoopError` say that the
loop did not converge.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ['CouplingLoopWarning', 'CouplingLoopError', 'Coupling', 'StepFailed', 'nonfinite']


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



class StepFailed(Exception):
    """Internal: a trial step failed in a way that a rollback undoes (an
    fmi2Discard, a non-finite value, a feedthrough loop that does not
    converge): the step control rejects it."""


def nonfinite(labels, values):
    """The labels of the non-finite values."""
    return [lab for lab, v in zip(labels, np.atleast_1d(values)) if not np.isfinite(v)]


class Coupling:
    """The signals of a run at a communication point, and the feedthrough loop.

    A base class of the master's run, which provides ``m`` (the
    :class:`Cosimulation`), ``slaves``, ``rest``, ``outf`` (the rest's
    output function), ``xr`` (the rest's state) and the error reporting
    ``diverged(k_good, t, what, bad, detail)`` and ``result(upto, success,
    message)``.  ``sig`` maps every signal name to its current value.
    """

    def init_coupling(self):
        """Which FMU inputs the loop drives and which FMU outputs feed
        through from them (``ft``, ``ft_names``, ``ft_cont``), which inputs
        of the rest are discrete FMU outputs (``ur_disc``); no signal known yet."""
        m, slaves = self.m, self.slaves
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
        self.loop_evals, self.loop_failures = 0, 0
        self.sig = {}
        self.yr = np.zeros(0)
        self.yr_ok = True

    def rest_in(self):
        sig = self.sig
        return np.array([sig[n] for n in self.m.rest_inputs], dtype=float)

    def read_fmus(self, k, t_from, t_at, trial=False):
        for s in self.slaves:
            vals = s.read_outputs()
            if not np.isfinite(vals).all():
                if trial:
                    raise StepFailed()
                self.diverged(k, float(t_at),
                              f"the FMU {s.name!r} ({s.lib.path!r}) returned non-finite "
                              "outputs", nonfinite(s.outputs, vals),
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
        rejects the step (StepFailed) instead."""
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
                    raise StepFailed()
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
                    raise StepFailed()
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
