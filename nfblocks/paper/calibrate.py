"""Which unstated settings reproduce the paper's printed MSEs?

Section 6.1 prints four numbers for scenario 1: the MSE of the NFN (0.0843
on joint 1, 0.0274 on joint 2) and of the one-layer NN (0.1526, 0.0443).
How they were measured is not stated: the arm's initial posture and
velocity, the solver and its step, the window of the MSE, the signal and
its sampling.  :func:`calibrate` searches those settings (each one a
:class:`~nfblocks.paper.scenarios.Reading`) for the ones that reproduce the
four numbers best, with :func:`nfblocks.sweep` (resumable; on processes or
a Dask cluster), and writes what it finds, however well or badly it fits.

The search:

1. *Coarse grid.*  Every solver of :data:`SOLVER_CHOICES` from every initial
   posture of a grid of ``q(0)`` (the arm at rest), NFN and NN.  Each run
   keeps the running sums of ``e_i^2`` and ``r_i^2`` at every
   ``WINDOW_GRID`` (0.1 s), so that the MSE over *any* window on that grid,
   of either signal, sampled on the output grid or at a fixed-step
   solver's steps, is read off without running again: every window at
   least ``MIN_WINDOW`` long is scored.
2. *Local refinement* of the initial state (posture and velocity, four
   numbers) from the best settings of the grid, and from the best with
   the whole run as the MSE's window: a compass search (each round tries
   a step up and down along each axis, moves to the best improvement, or
   halves the steps), the window (or the whole run) and the measure
   chosen best at each point.
3. *Sensitivity* around the best setting, one axis at a time; the fit's
   landscape over the two most influential axes; the paper's claims
   (scenarios 1-4) rerun under the best setting.

A setting is scored by how well its four MSEs reproduce the printed ones:
the largest relative error ``max |mse / paper - 1|`` (ranks the settings)
and the RMS of the log ratios ``sqrt(mean(log(mse / paper)^2))``.

Readings made here, beyond the paper: the initial weights are zero in
every setting (the paper starts nothing else; a search over 100 NFN
weights against four numbers would fit anything and mean nothing); the
adaptive solver's own steps are not a sampling choice (nfblocks returns
responses on a given grid), so ``'steps'`` sampling is offered for the
fixed-step solvers only, as Simulink logs a fixed-step run; ``ode45`` is
Dormand-Prince at Simulink's default tolerances (1e-3, 1e-6) and default
largest step (a fiftieth of the horizon).

Examples
--------
>>> from nfblocks.paper.calibrate import score, PAPER
>>> score(PAPER)
{'max_rel_error': 0.0, 'rms_log_ratio': 0.0}
>>> s = score({'nfn': [0.0843 * 1.1, 0.0274], 'nn': [0.1526, 0.0443 / 1.1]})
>>> import math                  # two log ratios of +-log(1.1), two of 0
>>> round(s['max_rel_error'], 12), math.isclose(
...     s['rms_log_ratio'], math.log(1.1) / math.sqrt(2), rel_tol=1e-12)
(0.1, True)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys as _sys
import time as _time

import numpy as np

from . import scenarios as sc
from .._checks import floats, integer, real
from .._files import atomic_write, savefig
from ._calibration_report import markdown
from ._calibration_scores import (MIN_WINDOW, PAPER, WINDOW_GRID,
                                  _CONTROLLERS, _Sums, _best_of, _better,
                                  _measurements, _score_at, _stride, score,
                                  window_scores)

__all__ = ['PAPER', 'SOLVER_CHOICES', 'Space', 'score', 'window_scores',
           'calibrate', 'load_reading']

#: The solvers of the coarse grid: ``(solver, step)``, a key of
#: :data:`nfblocks.paper.scenarios.SOLVERS` and the fixed step (s) or None.
#: The fixed steps are near the largest at which each method keeps the
#: NFN loop stable (its fastest modes are about 250 1/s: scenario 1
#: diverges with Euler and Heun at 0.01 s, RK4 at 0.015 s); no step coarser
#: than the 0.01-s output grid is stable, so sampling at the steps is
#: sampling the grid.
SOLVER_CHOICES = (('RK45', None), ('ode45', None), ('Euler', 0.002),
                  ('Heun', 0.005), ('RK4', 0.01))

_BOUNDS = np.array([[-math.pi, math.pi], [-math.pi, math.pi],
                    [-3.0, 3.0], [-3.0, 3.0]])
_AXES = ('q1(0)', 'q2(0)', 'dq1(0)', 'dq2(0)')


@dataclasses.dataclass
class Space:
    """What :func:`calibrate` searches.

    Parameters
    ----------
    postures : sequence of (float, float)
        ``q(0)`` of the coarse grid (the arm at rest); default every
        ``(q1, q2)`` of ``{-1, -0.5, 0, 0.5, 1} x {-0.5, 0, 0.5, 1, 1.5}``
        rad (``q2 = 1`` is the reference's ``qd2(0)``).
    solvers : sequence of (str, float or None)
        Default :data:`SOLVER_CHOICES`.
    measures : sequence of str
        The signals scored, ``'e'`` and ``'r'``.
    T : float
        Horizon (s) of every run (the paper's 30 s).
    starts : int
        Settings of the grid (with distinct solvers) the refinement over
        every window starts from.
    whole_run_starts : int
        Settings the refinement with the whole run as the window starts
        from.
    rounds : int
        Largest number of rounds of each refinement.
    target : dict
        The numbers to reproduce (default :data:`PAPER`).
    """

    postures: tuple = tuple((a, b) for a in (-1.0, -0.5, 0.0, 0.5, 1.0)
                            for b in (-0.5, 0.0, 0.5, 1.0, 1.5))
    solvers: tuple = SOLVER_CHOICES
    measures: tuple = ('e', 'r')
    T: float = 30.0
    starts: int = 2
    whole_run_starts: int = 1
    rounds: int = 8
    target: dict = dataclasses.field(default_factory=lambda: dict(PAPER))

    def __post_init__(self):
        self.T = real('T', self.T, positive=True)
        n = round(self.T / WINDOW_GRID)
        if self.T < MIN_WINDOW or abs(n * WINDOW_GRID - self.T) > 1e-9:
            raise ValueError(f"T must be a multiple of {WINDOW_GRID} s of "
                             f"at least {MIN_WINDOW} s, got {self.T:g}")
        self.starts = integer('starts', self.starts, minimum=1)
        self.whole_run_starts = integer('whole_run_starts',
                                        self.whole_run_starts, minimum=0)
        self.rounds = integer('rounds', self.rounds, minimum=0)
        for solver, step in self.solvers:     # refuse a bad one up front
            sc.Reading(solver=solver, step=step)
        if not self.postures or not self.solvers or not self.measures:
            raise ValueError("postures, solvers and measures must not be "
                             "empty")
        for m in self.measures:
            sc.Reading(measure=m)
        self.postures = tuple(tuple(floats('a posture', p, finite=True))
                              for p in self.postures)
        if any(len(p) != 2 for p in self.postures):
            raise ValueError(f"each posture must be (q1, q2), got "
                             f"{self.postures!r}")
        if not isinstance(self.target, dict) or \
                sorted(self.target) != sorted(_CONTROLLERS):
            raise ValueError(f"target must be {{'nfn': [j1, j2], 'nn': "
                             f"[j1, j2]}}, got {self.target!r}")
        for c in _CONTROLLERS:
            v = floats(f"target[{c!r}]", self.target[c], finite=True)
            if v.shape != (2,) or not np.all(v > 0):
                raise ValueError(f"target[{c!r}] must be two MSEs > 0, got "
                                 f"{self.target[c]!r}")
            self.target[c] = v.tolist()


# ---------------------------------------------------------------------------
# Runs and their running sums
# ---------------------------------------------------------------------------

def _run_setting(state, solver, step, T):
    reading = sc.Reading(initial_state=state, solver=solver, step=step)
    # the arm's four states come first; the estimator's weights start at
    # zero (the trailing 0 pads the rest without a warning)
    return {'initial_state': list(reading.initial_state) + [0.0],
            **reading.simulate_kwargs(T)}


def _key(state, solver, step):
    return (tuple(round(float(v), 10) for v in state), solver, step)


class _Runs:
    """The runs made so far (NFN and NN per run setting), through sweeps
    whose results files under ``folder`` make the study resumable."""

    def __init__(self, space, folder, executor, progress, stream,
                 deadline):
        self.space, self.folder, self.executor = space, folder, executor
        self.progress, self.stream, self.deadline = progress, stream, deadline
        self.records = {}
        self.scen = {c: sc.build(1, c, T=space.T) for c in _CONTROLLERS}
        self.metric = _Sums({1} | {_stride(step)
                                   for _, step in space.solvers} - {None})
        self.out_of_time = False

    def run(self, keys, label):
        """Run the settings of ``keys`` not run yet; returns those with
        both controllers' records."""
        from ..sweeps import SweepTimeout, sweep
        todo = [k for k in dict.fromkeys(keys) if k not in self.records]
        if todo and not self.out_of_time:
            if self.progress:
                print(f'calibrate: {label}: {2 * len(todo)} runs',
                      file=self.stream, flush=True)
            # 'auto' runs the adaptive solvers compiled and the fixed-step
            # ones on the scheduled backend
            settings = [_run_setting(*k, self.space.T) for k in todo]
            # named by content: the same batch resumes, another (a changed
            # space) gets its own file
            digest = hashlib.blake2b(
                json.dumps([self.space.T, settings]).encode(),
                digest_size=6).hexdigest()
            for c in _CONTROLLERS:
                left = None if self.deadline is None else \
                    self.deadline - _time.perf_counter()
                if left is not None and left <= 0:
                    self.out_of_time = True
                    break
                out = os.path.join(self.folder, f'{c}-{digest}.jsonl')
                try:
                    res = sweep(self.scen[c], settings, metrics=self.metric,
                                out=out, executor=self.executor,
                                progress=self.progress, timeout=left)
                except SweepTimeout as exc:
                    res, self.out_of_time = exc.result, True
                for rec in res:
                    self.records.setdefault(todo[rec['index']], {})[c] = rec
        return [k for k in dict.fromkeys(keys)
                if len(self.records.get(k, {})) == 2]


# ---------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------

def calibrate(out, *, workers=None, executor=None, budget_s=420.0,
              space=None, progress=True, stream=None, claims=True,
              figures=True):
    """Search the unstated settings for those that reproduce the paper's
    four printed MSEs, and write what was found.

    Parameters
    ----------
    out : str or os.PathLike
        Output folder (created): ``calibration.json``, ``calibration.md``,
        ``landscape.png``, ``errors.png``, and ``runs/`` (the sweeps'
        results files: a second call with the same folder and space
        resumes from them).
    workers : int, optional
        Local worker processes (default: run in this process).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the sweeps run instead (not together with ``workers``).
    budget_s : float, optional
        Seconds for the search (the grid and the refinement; default 420);
        the sensitivity, the claims' reruns and the figures come after,
        so the whole study takes about a minute or two more.  A grid cut
        short by the budget is scored on the runs it finished, and the
        report says so.
    space : Space, optional
        What to search (default :class:`Space` ()).
    progress : bool, optional
        Progress on ``stream`` (default stderr).
    claims : bool, optional
        Rerun scenarios 1-4 under the best setting and judge the paper's
        claims (default True).
    figures : bool, optional
        Write the two figures (default True).

    Returns
    -------
    dict
        The content of ``calibration.json``: ``tried`` (the settings
        scored: run settings x measurements x windows), ``runs``, ``best``
        (``setting``, ``mse``, ``max_rel_error``, ``rms_log_ratio``),
        ``best_whole_run`` (the same, the best with the whole run as the
        MSE's window), ``top`` (the 20 best run settings, each with its
        best measurement), ``failed_runs`` (run settings that diverged or
        were cut by the budget), ``fits`` (how many settings and how many run
        settings fit within 10, 20 and 50 %), ``sensitivity`` (per axis,
        the score of each value with the others at the best),
        ``default`` (our reading's score), ``claims`` (under the best
        setting), ``budget_s``, ``seconds``, ``complete`` (False when the
        budget cut the search short).

    Examples
    --------
    A small study (one posture, one solver, a 3-s horizon, with the four
    numbers of a run of ours as the target):

    >>> import tempfile
    >>> from nfblocks.paper.calibrate import Space, calibrate
    >>> space = Space(postures=[(0.0, 0.0)], solvers=[('RK45', None)],
    ...               T=3.0, rounds=0,
    ...               target={'nfn': [2e-3, 6e-2], 'nn': [3e-3, 7e-2]})
    >>> res = calibrate(tempfile.mkdtemp(), space=space, progress=False,
    ...                 claims=False, figures=False)
    >>> res['runs'], res['best']['setting']['solver']
    (1, 'RK45')
    """
    stream = stream or _sys.stderr
    space = Space() if space is None else space
    if not isinstance(space, Space):
        raise TypeError(f"space must be a Space, got {space!r}")
    if workers is not None and executor is not None:
        raise TypeError("give workers or executor, not both")
    if workers is not None:
        workers = integer('workers', workers, minimum=1)
    budget_s = real('budget_s', budget_s, positive=True)
    t0 = _time.perf_counter()
    out = os.fspath(out)
    folder = os.path.join(out, 'runs')
    os.makedirs(folder, exist_ok=True)
    own = None
    if workers is not None and workers > 1:
        executor = own = _pool(workers)
    try:
        runs = _Runs(space, folder, executor, progress, stream,
                     t0 + budget_s)
        result = _study(space, runs, progress, stream)
        result['budget_s'] = budget_s
        if claims:
            result['claims'] = _claims(result['best']['setting'], progress,
                                       stream)
        else:
            result['claims'] = None
        paths = []
        if figures:
            paths = _figures(space, runs, result, out)
        result['seconds'] = round(_time.perf_counter() - t0, 1)
        result['figures'] = [os.path.basename(p) for p in paths]
        with atomic_write(os.path.join(out, 'calibration.json')) as fh:
            fh.write(json.dumps(result, indent=1) + '\n')
        with atomic_write(os.path.join(out, 'calibration.md')) as fh:
            fh.write(markdown(result, two_axes(result), MIN_WINDOW))
    finally:
        if own is not None:
            own.shutdown(cancel_futures=True)
    if progress:
        b = result['best']
        print(f"calibrate: best max relative error "
              f"{b['max_rel_error']:.3g} "
              f"({sc.Reading.from_dict(b['setting']).describe()}); "
              f"wrote {os.path.join(out, 'calibration.json')} and "
              f"calibration.md in {result['seconds']:.0f} s", file=stream)
    return result


def _pool(workers):
    """One process pool for every sweep of the study (a pool per sweep
    would start its workers again for each round of the refinement); its
    workers exit when this process is gone, as sweep's own do."""
    import concurrent.futures as cf
    from ..sweeps._run import _process_context
    return cf.ProcessPoolExecutor(workers, mp_context=_process_context(),
                                  initializer=_watch, initargs=(os.getpid(),))


def _watch(pid):
    import threading
    from ..sweeps._run import _watch_parent
    threading.Thread(target=_watch_parent, args=(pid,), daemon=True,
                     name='nfblocks-calibrate-parent').start()


def _study(space, runs, progress, stream):
    grid = [_key((q1, q2, 0.0, 0.0), solver, step)
            for q1, q2 in space.postures for solver, step in space.solvers]
    have = runs.run(grid, f'grid of {len(space.postures)} postures x '
                          f'{len(space.solvers)} solvers')
    complete = len(have) == len(grid)
    if not have:
        raise RuntimeError("calibrate: no run of the grid finished within "
                           "the budget; give a larger budget_s")
    scored, wholes = {}, {}
    tried, fits, fit_runs = 0, {0.1: 0, 0.2: 0, 0.5: 0}, \
        {0.1: 0, 0.2: 0, 0.5: 0}

    def take(keys):
        nonlocal tried
        for k in keys:
            if k in scored:
                continue
            if any(r['status'] != 'ok' for r in runs.records[k].values()):
                scored[k] = wholes[k] = None    # diverged: counted as failed
                continue
            best, whole, n, f = _best_of(space.measures, space.target, k,
                                         runs.records[k])
            scored[k], wholes[k] = best, whole
            tried += n
            for x in fits:
                fits[x] += f[x]
                fit_runs[x] += int(f[x] > 0)

    take(have)
    failed = [k for k in grid if k not in have or any(
        r['status'] != 'ok' for r in runs.records.get(k, {}).values())]
    # refinement from the best settings of distinct solvers over every
    # window, and from the best with the whole run as the window
    def rank(table):
        return sorted((k for k in table if table[k] is not None),
                      key=lambda k: (table[k]['max_rel_error'],
                                     table[k]['rms_log_ratio']))

    starts, seen = [], set()
    for k in rank(scored):
        if len(starts) == space.starts:
            break
        if (k[1], k[2]) not in seen:
            starts.append((k, scored, 'every window'))
            seen.add((k[1], k[2]))
    starts += [(k, wholes, 'the whole run')
               for k in rank(wholes)[:space.whole_run_starts]]
    for n, (start, table, what) in enumerate(starts):
        x, best = np.array(start[0]), table[start]
        delta = np.array([0.25, 0.25, 0.5, 0.5])
        for rnd in range(space.rounds):
            if runs.out_of_time or delta.max() < 0.01:
                break
            cands = []
            for i in range(4):
                for sgn in (1, -1):
                    y = x.copy()
                    y[i] = np.clip(y[i] + sgn * delta[i], *_BOUNDS[i])
                    if not np.array_equal(y, x):
                        cands.append(_key(y, start[1], start[2]))
            done = runs.run(cands, f'refinement {n + 1}/{len(starts)} '
                                   f'({what}), round {rnd + 1}')
            take(done)
            better = [k for k in done if table[k] is not None
                      and _better(table[k], best)]
            if better:
                k = min(better, key=lambda k: (table[k]['max_rel_error'],
                                               table[k]['rms_log_ratio']))
                x, best = np.array(k[0]), table[k]
            else:
                delta /= 2
    complete = complete and not runs.out_of_time
    failed = len(set(failed) | {k for k in scored if scored[k] is None})
    ranked = rank(scored)
    if not ranked:
        raise RuntimeError("calibrate: every run setting that finished "
                           "failed (diverged); see the records in the "
                           "runs folder")
    best_key = ranked[0]
    best = scored[best_key]
    default = _default_score(space, runs)
    sens = _sensitivity(space, runs, best_key, best['setting'])
    return {'tried': tried,
            'runs': sum(1 for v in scored.values() if v is not None),
            'best': best,
            'top': [scored[k] for k in ranked[:20]],
            'fits': {f'{int(x * 100)}%': {'settings': fits[x],
                                          'run_settings': fit_runs[x]}
                     for x in fits},
            'best_whole_run': wholes[rank(wholes)[0]],
            'failed_runs': failed,
            'sensitivity': sens,
            'default': default,
            'target': space.target,
            'T': space.T,
            'complete': complete}


def _default_score(space, runs):
    key = _key((0.0, 0.0, 0.0, 0.0), 'RK45', None)
    if runs.run([key], 'our reading') != [key]:
        return None
    setting = {'initial_state': [0.0] * 4, 'solver': 'RK45', 'step': None,
               'mse_window': [0.0, round(space.T / WINDOW_GRID) *
                              WINDOW_GRID],
               'measure': 'e', 'sampling': 'grid'}
    return _score_at(space.target, runs.records[key], setting)


def _sensitivity(space, runs, key, setting):
    """One axis at a time around the best: the score of each value."""
    out = {}
    state = np.array(key[0])
    keys = {}
    for i, name in enumerate(_AXES):
        vals = sorted({float(np.clip(state[i] + d, *_BOUNDS[i]))
                       for d in (-0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5)})
        for v in vals:
            y = state.copy()
            y[i] = v
            keys[(name, v)] = _key(y, key[1], key[2])
    for solver, step in space.solvers:
        keys[('solver', f'{solver}' + (f' {step:g}' if step else ''))] = \
            _key(state, solver, step)
    done = set(runs.run(list(keys.values()), 'sensitivity'))
    for (axis, value), k in keys.items():
        if k not in done:
            continue
        if any(r['status'] != 'ok' for r in runs.records[k].values()):
            entry = {'value': value, 'max_rel_error': None,
                     'rms_log_ratio': None, 'failed': True}
        else:
            s = dict(setting, initial_state=list(k[0]), solver=k[1],
                     step=k[2])
            if _stride(s['step']) is None:
                s['sampling'] = 'grid'
            e = _score_at(space.target, runs.records[k], s)
            entry = {'value': value, 'max_rel_error': e['max_rel_error'],
                     'rms_log_ratio': e['rms_log_ratio']}
        out.setdefault(axis, []).append(entry)
    recs = runs.records[key]
    n = round(space.T / WINDOW_GRID)
    for axis, j in (('t_start', 0), ('t_end', 1)):
        for v in np.unique(np.r_[np.arange(0, n + 1, 20),
                                 np.arange(0, min(n, 50) + 1, 5)]) \
                * WINDOW_GRID:              # finer over the first 5 s
            w = list(setting['mse_window'])
            w[j] = round(float(v), 6)
            if w[1] - w[0] < MIN_WINDOW - 1e-9:
                continue
            e = _score_at(space.target, recs, dict(setting, mse_window=w))
            out.setdefault(axis, []).append(
                {'value': w[j], 'max_rel_error': e['max_rel_error'],
                 'rms_log_ratio': e['rms_log_ratio']})
    for measure, sampling, _ in _measurements(space.measures, key):
        e = _score_at(space.target, recs, dict(setting, measure=measure,
                                        sampling=sampling))
        out.setdefault('measure', []).append(
            {'value': f'{measure} on the {sampling}',
             'max_rel_error': e['max_rel_error'],
             'rms_log_ratio': e['rms_log_ratio']})
    return out


def _influence(entries):
    vals = [e['max_rel_error'] for e in entries
            if e.get('max_rel_error') is not None]
    return max(vals) - min(vals) if len(vals) > 1 else 0.0


def _claims(setting, progress, stream):
    from .report import evaluate_claims, run_all
    reading = sc.Reading.from_dict(setting)
    if progress:
        print('calibrate: the paper\'s scenarios under the best setting',
              file=stream, flush=True)
    results = run_all(progress=False, alternatives=False, reading=reading,
                      backend='auto')
    return [{'scenario': c['scenario'], 'claim': c['claim'],
             'holds': c['holds'], 'evidence': c.get('evidence')}
            for c in evaluate_claims(results) if c['holds'] is not None]


# ---------------------------------------------------------------------------
# What the figures show
# ---------------------------------------------------------------------------

def _figures(space, runs, result, out):
    from ._calibration_report import plot_errors, plot_landscape
    paths = []
    land = _landscape_data(space, runs, result)
    if land is not None:
        paths.append(os.path.join(out, 'landscape.png'))
        _save(plot_landscape(**land), paths[-1])
    paths.append(os.path.join(out, 'errors.png'))
    _save(plot_errors(_error_data(space, result), space.T), paths[-1])
    return paths


def _save(fig, path):
    import matplotlib.pyplot as plt
    savefig(fig, path)
    plt.close(fig)


def two_axes(result):
    """The two continuous axes along which the fit changes most around the
    best setting (from ``result['sensitivity']``)."""
    sens = result['sensitivity']
    cont = [a for a in _AXES + ('t_start', 't_end') if a in sens]
    return sorted(cont, key=lambda a: -_influence(sens[a]))[:2]


def _axis_value(setting, axis):
    if axis in _AXES:
        return setting['initial_state'][_AXES.index(axis)]
    return setting['mse_window'][0 if axis == 't_start' else 1]


def _landscape_data(space, runs, result):
    """max_rel_error over the two most influential continuous axes, the
    others at the best setting (None with fewer than two axes)."""
    axes = two_axes(result)
    if len(axes) < 2:
        return None
    best = result['best']['setting']
    state = np.array(best['initial_state'])
    n = round(space.T / WINDOW_GRID)

    def values(axis):
        if axis in _AXES:
            i = _AXES.index(axis)
            return np.unique(np.clip(state[i] + np.linspace(-0.6, 0.6, 7),
                                     *_BOUNDS[i]))
        return np.arange(0, n + 1, 10) * WINDOW_GRID

    va, vb = values(axes[0]), values(axes[1])
    keys = {}
    for x in va:
        for y in vb:
            s = state.copy()
            for axis, v in ((axes[0], x), (axes[1], y)):
                if axis in _AXES:
                    s[_AXES.index(axis)] = v
            keys[(x, y)] = _key(s, best['solver'], best['step'])
    done = set(runs.run(list(keys.values()), 'landscape'))
    Z = np.full((len(vb), len(va)), np.nan)
    for (i, x), (j, y) in ((a, b) for a in enumerate(va)
                           for b in enumerate(vb)):
        k = keys[(x, y)]
        if k not in done or any(r['status'] != 'ok'
                                for r in runs.records[k].values()):
            continue
        w = list(best['mse_window'])
        for axis, v in ((axes[0], x), (axes[1], y)):
            if axis == 't_start':
                w[0] = round(float(v), 6)
            elif axis == 't_end':
                w[1] = round(float(v), 6)
        if w[1] - w[0] < MIN_WINDOW - 1e-9:
            continue
        s = dict(best, initial_state=list(k[0]), mse_window=w)
        Z[j, i] = _score_at(space.target, runs.records[k], s)['max_rel_error']
    return {'axes': axes, 'x': va, 'y': vb, 'max_rel_error': Z,
            'best': (_axis_value(best, axes[0]), _axis_value(best, axes[1]))}


def _error_data(space, result):
    """Scenario 1's responses, NFN and NN, under our reading and the best:
    ``[(title, reading, {controller: response}), ...]``."""
    best = sc.Reading.from_dict(result['best']['setting'])
    return [(title, reading,
             {c: sc.build(1, c, T=space.T, reading=reading).simulate()
              for c in _CONTROLLERS})
            for title, reading in (('our reading', sc.Reading()),
                                   ('best calibrated', best))]


def load_reading(path):
    """The reading of a settings file: ``calibration.json`` (its best
    setting) or a JSON object of a :class:`~nfblocks.paper.scenarios.Reading`'s
    fields.

    Raises
    ------
    ValueError
        The file is not JSON or holds no reading.
    """
    try:
        with open(path, encoding='utf-8') as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not a JSON file ({exc})") from None
    if isinstance(data, dict) and 'best' in data:
        data = data['best'].get('setting') if isinstance(
            data['best'], dict) else None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: holds no setting (give calibration.json "
                         f"or a JSON object of a reading's fields)")
    try:
        return sc.Reading.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None
