"""Running a sweep: the runner sent to the workers, the executors and
pools, :func:`sweep`."""

from __future__ import annotations

import collections
import concurrent.futures as _cf
from concurrent.futures.process import BrokenProcessPool
import hashlib
import itertools
import json
import math
import os
import pickle
import threading
import time as _time
from collections.abc import Iterable, Mapping

import numpy as np
import control as ct

from .._checks import floats, integer, real, window as checked_window
from .._process import alive
from .._progress import ProgressLine
from ..io import plain as _plain, save as _save
from ..engine._declared import declared_params
from ..engine.simulation import BACKENDS, simulate, _check_param_names
from ._results import SweepResult, _open_out, tracking_metrics
from ._settings import _check_name


# ---------------------------------------------------------------------------
# Running one setting
# ---------------------------------------------------------------------------

def _is_scenario(obj):
    return all(hasattr(obj, a) for a in ('system', 'timepts', 'X0',
                                         'window', 'U'))


#: Setting entries that set the run rather than params: they go to
#: :func:`~nfblocks.simulate` as the keywords of the same names.
RUN_KEYS = ('initial_state', 'method', 'rtol', 'atol', 'max_step')


def _numeric(value):
    if isinstance(value, (bool, str, bytes)) or value is None:
        return False
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind == 'f'


class _Runner:
    """Runs one setting and makes its record (pickled to the workers)."""

    def __init__(self, system, T, metrics, window, settle, backend,
                 trajectories, params, simulate_kwargs):
        self.system, self.T = system, T
        self.metrics, self.window, self.settle = metrics, window, settle
        self.backend, self.trajectories = backend, trajectories
        self.params, self.simulate_kwargs = params, simulate_kwargs
        self.factory = not (isinstance(system, ct.InputOutputSystem)
                            or _is_scenario(system))

    def _resolve(self, setting):
        obj = self.system(dict(setting)) if self.factory else self.system
        if _is_scenario(obj):
            sys, timepts = obj.system, obj.timepts
            U, X0, window = obj.U, obj.X0, obj.window
            if window is not None and not window[1] > window[0]:
                window = None       # a horizon that ends before the window
        elif isinstance(obj, ct.InputOutputSystem):
            sys, timepts, U, X0, window = obj, None, 0.0, None, None
        else:
            raise TypeError(f"the system function returned "
                            f"{type(obj).__name__}, not a system or a "
                            f"Scenario")
        if self.T is not None:
            timepts = self.T
        if timepts is None:
            raise TypeError("sweep needs T (a horizon or time points) for a "
                            "system that is not a Scenario")
        if self.window is False:
            window = None
        elif self.window is not None:
            window = self.window
        return sys, timepts, U, X0, window

    def run(self, index, setting):
        start = _time.perf_counter()
        rec = {'index': index, 'status': 'ok', 'setting': setting,
               'metrics': {}, 'error': None, 'wall_time': None,
               'backend': None, 'nfev': None, 'trajectory': None}
        resp = None
        try:
            sys, timepts, U, X0, window = self._resolve(setting)
            params = dict(self.params or {})
            params.update(
                {k: v for k, v in setting.items()
                 if k not in RUN_KEYS and (not self.factory or _numeric(v))})
            kwargs = dict(self.simulate_kwargs)
            kwargs.update((k, setting[k]) for k in RUN_KEYS
                          if k in setting)
            X0 = kwargs.pop('initial_state', X0)
            resp = simulate(sys, timepts, U, X0, params,
                            backend=self.backend, **kwargs)
            rec['backend'], rec['nfev'] = resp.backend, int(resp.nfev)
            m = tracking_metrics(resp, window, self.settle)
            if callable(self.metrics):
                extra = self.metrics(resp)
                if not isinstance(extra, Mapping):
                    raise TypeError(f"the metrics function returned "
                                    f"{type(extra).__name__}, not a dict")
                m.update(extra)
            elif self.metrics:
                for name, fn in self.metrics.items():
                    m[name] = fn(resp)
            rec['metrics'] = _plain(dict(m))
        except Exception as exc:
            rec['status'] = 'failed'
            rec['metrics'] = {}
            rec['error'] = {'type': type(exc).__name__,
                            'message': str(exc)}
        if resp is not None and self.trajectories is not None:
            path = os.path.join(self.trajectories, f'run-{index:06d}.npz')
            try:
                _save(resp, path)
                rec['trajectory'] = path
            except Exception as exc:
                if rec['status'] == 'ok':
                    rec['status'] = 'failed'
                    rec['error'] = {'type': type(exc).__name__,
                                    'message': f'saving the trajectory: '
                                               f'{exc}'}
        rec['wall_time'] = _time.perf_counter() - start
        return rec


class _Payload:
    """The pickled runner and its digest: a worker unpickles it once (per
    thread) and keeps it, with its compiled backend, for later chunks."""

    __slots__ = ('digest', 'blob')

    def __init__(self, digest, blob):
        self.digest, self.blob = digest, blob

    def __getstate__(self):
        return (self.digest, self.blob)

    def __setstate__(self, state):
        self.digest, self.blob = state


_LOCAL = threading.local()


def _runner_for(payload):
    cache = getattr(_LOCAL, 'runners', None)
    if cache is None:
        cache = _LOCAL.runners = collections.OrderedDict()
    runner = cache.get(payload.digest)
    if runner is None:
        runner = pickle.loads(payload.blob)
        cache[payload.digest] = runner
        while len(cache) > 2:
            cache.popitem(last=False)
    else:
        cache.move_to_end(payload.digest)
    return runner


def _run_chunk(payload, chunk):
    """The task a worker runs: many settings on one (cached) loop."""
    runner = _runner_for(payload)
    return [runner.run(i, s) for i, s in chunk]


_INSTALLED = {}
_MARKS = {}


def _install(payload, marks=None, parent=None):
    """Process-pool initializer: the payload arrives once per worker, with
    the process, not with every task.  ``marks`` (a shared byte array, one
    entry per run) records which runs started (1) and ended (2), so that a
    pool broken by a dead worker loses only the runs in flight; ``parent``
    (the sweeping process's pid) is watched, the worker exiting when it is
    gone (a parent killed by SIGKILL leaves no worker behind)."""
    _INSTALLED[payload.digest] = payload
    if marks is not None:
        _MARKS[payload.digest] = marks
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                         name='nfblocks-sweep-parent').start()


def _watch_parent(pid, every=0.5):
    while alive(pid):
        _time.sleep(every)
    os._exit(1)                     # the sweep is gone: nobody reads results


def _run_installed(digest, chunk):
    runner = _runner_for(_INSTALLED[digest])
    marks = _MARKS.get(digest)
    out = []
    for i, s in chunk:
        if marks is not None:
            marks[i] = 1
        out.append(runner.run(i, s))
        if marks is not None:
            marks[i] = 2
    return out


def _payload(runner):
    try:
        blob = pickle.dumps(runner, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:
        try:
            import cloudpickle
            blob = cloudpickle.dumps(runner,
                                     protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:
            raise TypeError(
                f"sweep: cannot send the loop, metrics or system function to "
                f"other processes ({type(exc).__name__}: {exc}); define "
                f"functions at module level, or run serially") from None
    return _Payload(hashlib.blake2b(blob, digest_size=16).hexdigest(), blob)


# ---------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------

class _Progress(ProgressLine):
    """``sweep: done/total runs, failures, time left``: in place on a
    terminal, one line per 10 % otherwise."""

    def __init__(self, total, before, label='sweep', stream=None):
        self.total, self.before, self.label = total, before, label
        self.done = self.failed = 0
        super().__init__(self._text, stream, tty_interval=0.1, log_step=0.1)
        self.frac = before / max(total, 1)

    def _text(self, frac):
        n = self.before + self.done
        el = _time.perf_counter() - self.start
        todo = self.total - n
        left = f', about {el / self.done * todo:.1f} s left' \
            if self.done and todo else ''
        return (f'{self.label}: {n}/{self.total} runs, {self.failed} failed, '
                f'{el:.1f} s{left}')

    def record(self, record):
        """Count one finished run."""
        self.done += 1
        self.failed += record['status'] != 'ok'
        self.update((self.before + self.done) / max(self.total, 1))


# ---------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------

def _is_dask_client(executor):
    if isinstance(executor, _cf.Executor):
        return False
    return all(callable(getattr(executor, a, None))
               for a in ('submit', 'gather', 'scatter'))


def _process_context():
    """'forkserver' with nfblocks preloaded where available (workers start
    in about a second and do not inherit numba's state), else 'spawn'."""
    import multiprocessing as mp
    try:
        ctx = mp.get_context('forkserver')
    except ValueError:                        # pragma: no cover - Windows
        return mp.get_context('spawn')
    try:
        ctx.set_forkserver_preload(['__main__', 'nfblocks'])
    except Exception:                         # pragma: no cover
        pass
    return ctx


def _worker_count(executor):
    if _is_dask_client(executor):
        try:
            return max(1, sum(executor.nthreads().values()))
        except Exception:                     # pragma: no cover
            return os.cpu_count() or 1
    return int(getattr(executor, '_max_workers', 0) or os.cpu_count() or 1)


def _chunks(todo, size):
    it = iter(todo)
    while True:
        chunk = list(itertools.islice(it, size))
        if not chunk:
            return
        yield chunk


def _lost(chunk, exc):
    """Records for the runs of a task that did not come back (not written to
    ``out``: a rerun retries them)."""
    return [{'index': i, 'status': 'failed', 'setting': s, 'metrics': {},
             'error': {'type': type(exc).__name__,
                       'message': f'the task running this run failed: {exc}'},
             'wall_time': None, 'backend': None, 'nfev': None,
             'trajectory': None, 'lost': True} for i, s in chunk]


def _kill_pool(pool):
    """Stop a process pool we started, without waiting for running runs."""
    procs = list((getattr(pool, '_processes', None) or {}).values())
    for p in procs:                 # first: the pool then sees them broken
        try:
            p.terminate()
        except Exception:                     # pragma: no cover
            pass
    pool.shutdown(wait=True, cancel_futures=True)


class SweepTimeout(TimeoutError):
    """:func:`sweep` ran out of time; ``.result`` holds the finished runs."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

def sweep(system, settings, T=None, *, metrics=None, executor=None,
          workers=None, out=None, window=None, settle=None, backend='auto',
          save_trajectories=None, progress=False, timeout=None,
          chunksize=None, params=None, **simulate_kwargs):
    """Run a loop once per setting and record what each run gives.

    Parameters
    ----------
    system : InterconnectedSystem, Scenario or callable
        The loop; or a :class:`nfblocks.paper.scenarios.Scenario` (its
        ``system``, ``timepts``, ``U``, ``X0`` and ``window`` are used); or
        a function ``setting -> system or Scenario`` for changes params
        cannot express (the structure of the estimator).  With a function
        the setting goes to the function, and its numeric entries also to
        :func:`~nfblocks.simulate` as params; each run then builds (and,
        on the compiled backend, loads) its own loop.
    settings : Grid, Samples or sequence of dict
        One dict of params per run (:func:`grid`, :func:`samples`).  Each
        run is ``simulate(loop, T, U, X0, params={**params, **setting})``,
        except for the entries named in :data:`RUN_KEYS`
        (``initial_state``, ``method``, ``rtol``, ``atol``, ``max_step``),
        which go to :func:`~nfblocks.simulate` as the keywords of those
        names: ``{'initial_state': [0.5, 0.0, 0.0, 0.0, 0.0]}`` starts the
        run there, in simulate's meaning (a vector shorter than the state
        is padded with zeros: here the arm's states come first and the
        estimator's weights start at zero); ``{'method': 'DOP853',
        'rtol': 1e-9}`` changes the solver.  Such a key is refused when a
        block also declares it as a param, or when it is given to sweep
        as a keyword too.
    T : float or array_like, optional
        Horizon (s) or output time points; default the Scenario's grid.
    metrics : callable or dict of callables, optional
        Besides the default metrics (:func:`tracking_metrics`: per-joint
        ``mse`` and ``max_abs_e`` of the ``e[i]`` outputs after ``settle``
        and within ``window``): ``metrics(response) -> dict`` merged into
        the record's metrics, or ``{name: fn}`` with ``fn(response) ->
        value``.  Values must be numbers, lists of numbers or JSON data;
        non-finite floats are recorded as None.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where to run; default serially in this process.  A Dask client is
        recognized by its ``submit``/``gather``/``scatter`` methods.
    workers : int, optional
        Shorthand for a process pool of ``workers`` processes started for
        this call ('forkserver' with nfblocks preloaded, 'spawn' where
        there is no forkserver).  Not together with ``executor``.
    out : str or os.PathLike, optional
        JSON-lines file: each finished run's record is appended (and
        flushed) as it arrives.  If the file exists, the runs already in it
        (same index and same setting) are not run again; a file from a
        different sweep (another setting at some index) is refused with
        ValueError.
    window : (float, float) or False, optional
        Time window of the default metrics; default the Scenario's window
        (whole run for a plain loop, or when the horizon ends before the
        Scenario's window starts); False: the whole run.
    settle : float, optional
        Leave out the points before ``settle`` s (default 0).
    backend : str, optional
        The backend of :func:`~nfblocks.simulate` (default 'auto').
    save_trajectories : str or os.PathLike, optional
        Folder where each run's response is saved with :func:`nfblocks.save`
        as ``run-<index>.npz`` (written by the workers: on a remote cluster
        it must be a folder they share).
    progress : bool, optional
        Runs done, failures and time left on stderr.
    timeout : float, optional
        Seconds for the whole sweep; then the runs not finished are cancelled
        and :class:`SweepTimeout` (a TimeoutError, with the finished runs as
        ``.result``) is raised.  Serially it is checked between runs; the
        pool ``workers=N`` started is stopped at once; on other executors a
        task already running finishes in the background.
    chunksize : int, optional
        Runs per task on an executor (default: about four tasks per
        worker).  The pickled loop goes once to each worker of the pool
        ``workers=N`` starts (as its initializer argument) and of a Dask
        cluster (scattered), and once per task to other executors; a worker
        unpickles it once and keeps it (with its compiled code) for later
        tasks.
    params : dict, optional
        Params given to every run (the setting overrides them).
    **simulate_kwargs
        Further keywords for :func:`~nfblocks.simulate` (``rtol``,
        ``method``, ``dt``, ...).

    Returns
    -------
    SweepResult
        Every run's record, sorted by index (the runs of ``out`` included).
        A run that raises is recorded with ``status='failed'`` and the
        error's type and message; the sweep goes on.

    Raises
    ------
    TypeError
        An argument of the wrong kind, such as a string for a number (even
        a numeric one: ``settle='0.5'``, ``T='30'``); before any run.
    ValueError
        A value not allowed (a ``backend`` that is not one of
        :func:`~nfblocks.simulate`'s, a NaN ``settle``, a window with
        ``end <= start``, ...); before any run.

    Notes
    -----
    With an executor, records come back one task (``chunksize`` runs) at a
    time.  On the pool of ``workers``, a worker that dies (killed, or
    crashed by a run) costs only the run that killed it: the pool is
    started again for the runs not yet run, and the runs that were in
    flight are rerun one at a time at the end, so that the one that kills
    its worker is found.  With an ``executor`` of yours, a broken pool
    loses the tasks it had not finished.  Runs whose task failed (a worker
    died) are returned as failed with ``'lost': True`` but not written to
    ``out``, so a rerun retries them.  A worker exits when the sweeping
    process is gone (killed).  Run scripts that use process pools under
    ``if __name__ == '__main__':`` (:class:`SweepWorkersDied` says so when
    the workers die before the first run).

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(2, 'ctpd', T=0.5)
    >>> def final_error(resp):
    ...     return {'final_e0': float(resp.outputs[6, -1])}
    >>> res = nfb.sweep(s, nfb.grid(Kp=[100.0, -1.0]), metrics=final_error,
    ...                 backend='scheduled')
    >>> [r['status'] for r in res], sorted(res[0]['metrics'])
    (['ok', 'failed'], ['final_e0', 'max_abs_e', 'mse'])
    >>> res[1]['error']['type']
    'ValueError'
    """
    t_start = _time.perf_counter()
    if executor is not None and workers is not None:
        raise TypeError("give executor or workers, not both")
    if workers is not None:
        workers = integer('workers', workers, minimum=1)
    if chunksize is not None:
        chunksize = integer('chunksize', chunksize, minimum=1)
    if not (isinstance(backend, str) and backend in BACKENDS):
        raise ValueError(f"backend must be one of {BACKENDS}, got "
                         f"{backend!r}")
    if T is not None:               # time points, or a horizon
        T = floats('T', T, finite=True) if isinstance(T, Iterable) and \
            not isinstance(T, (str, bytes)) else real('T', T, positive=True)
    if timeout is not None:
        timeout = real('timeout', timeout, nonnegative=True)
    if metrics is not None and not callable(metrics) and not (
            isinstance(metrics, Mapping) and all(
                callable(f) for f in metrics.values())):
        raise TypeError("metrics must be a function response -> dict or a "
                        "dict {name: function response -> value}")
    if window is not None and window is not False:
        window = checked_window('window', window, ' or False')
    settle = 0.0 if settle is None else real('settle', settle)
    if params is not None and not isinstance(params, Mapping):
        raise TypeError(f"params must be a dict, got {params!r}")
    if 'progress' in simulate_kwargs:       # pragma: no cover
        raise TypeError("progress is the sweep's; simulate runs quietly")
    if not (isinstance(system, ct.InputOutputSystem) or _is_scenario(system)
            or callable(system)):
        raise TypeError(f"system must be a loop, a Scenario or a function "
                        f"setting -> loop, got {type(system).__name__}")
    if isinstance(settings, (Mapping, str, bytes)) or not isinstance(
            settings, Iterable):
        raise TypeError(f"settings must be a grid(...), samples(...) or a "
                        f"list of dicts of params, got {settings!r}")
    setting_list = []
    for s in settings:
        if not isinstance(s, Mapping):
            raise TypeError(f"each setting must be a dict of params, got "
                            f"{s!r}")
        for k in s:
            _check_name(k)
        setting_list.append(_plain(dict(s)))
    traj = None
    if save_trajectories is not None:
        traj = os.path.abspath(os.fspath(save_trajectories))
        os.makedirs(traj, exist_ok=True)
    runner = _Runner(system, T, metrics, window, settle, backend, traj,
                     _plain(dict(params)) if params else None,
                     dict(simulate_kwargs))
    if T is None and not _is_scenario(system) and not runner.factory:
        raise TypeError("sweep needs T (a horizon or time points) for a "
                        "system that is not a Scenario")
    run_keys = set(RUN_KEYS).intersection(set().union(*setting_list))
    for k in run_keys:
        if k in simulate_kwargs or (k == 'initial_state' and
                                    'X0' in simulate_kwargs):
            raise TypeError(f"{k} is set by the settings and as a keyword "
                            f"of sweep; give it in one place")
    loop = system.system if _is_scenario(system) else system
    if isinstance(loop, ct.InputOutputSystem):
        clash = sorted(run_keys & (declared_params(loop) or set()))
        if clash:
            raise ValueError(
                f"setting entries {clash} are both simulate keywords and "
                f"params of a block of {loop.name!r}; rename the params "
                f"(in a setting, {list(RUN_KEYS)} set the run)")
        # a typo in a setting's name fails before any run, not in each
        names = set(params or ()).union(*(s.keys() for s in setting_list))
        names -= set(RUN_KEYS)
        if names:
            _check_param_names(loop, dict.fromkeys(names))

    done, fh = {}, None
    if out is not None:
        out = os.fspath(out)
        done, fh = _open_out(out, setting_list)
    records = dict(done)
    todo = [(i, s) for i, s in enumerate(setting_list) if i not in done]
    prog = _Progress(len(setting_list), len(done)) if progress else None
    deadline = None if timeout is None else t_start + timeout

    def finish(rec):
        records[rec['index']] = rec
        if fh is not None and not rec.get('lost'):
            fh.write(json.dumps(rec) + '\n')
            fh.flush()
        if prog is not None:
            prog.record(rec)

    def timed_out():
        res = SweepResult(records.values(), settings,
                          _time.perf_counter() - t_start)
        return SweepTimeout(
            f"sweep: timeout after {timeout} s with {len(records)} of "
            f"{len(setting_list)} runs finished; the rest were cancelled"
            + (f" (rerun with out={out!r} to finish them)" if out else ''),
            res)

    try:
        if todo and executor is None and workers is None:
            for i, s in todo:
                if deadline is not None and _time.perf_counter() > deadline:
                    raise timed_out()
                finish(runner.run(i, s))
        elif todo and workers is not None:
            _run_own_pool(int(workers), _payload(runner), todo, chunksize,
                          len(setting_list), finish, deadline, timed_out)
        elif todo:
            payload = _payload(runner)
            size = chunksize or max(1, math.ceil(
                len(todo) / (4 * _worker_count(executor))))
            chunks = list(_chunks(todo, size))
            task, dask = payload, _is_dask_client(executor)
            if dask:
                # the loop goes to every worker once; the tasks go through
                # the client's concurrent.futures executor, collected as
                # any executor's
                task = executor.scatter(payload, broadcast=True)
                executor = executor.get_executor(pure=False)
            futs = {executor.submit(_run_chunk, task, c): c for c in chunks}
            try:
                _collect(futs, finish, deadline)
            except _cf.TimeoutError:
                for fut in futs:
                    fut.cancel()
                if dask:                    # and the running ones too
                    executor.shutdown(wait=False)
                raise timed_out() from None
    finally:
        if fh is not None:
            fh.close()
        if prog is not None:
            prog.close()
    return SweepResult(records.values(), settings,
                       _time.perf_counter() - t_start)


def _collect(futs, finish, deadline, broken=None):
    """Finish the records of the tasks ``futs`` (``{future: chunk}``) as
    they come back; a task that raised gives lost records, except that with
    a list ``broken`` the chunks of a broken process pool go there (the
    pool's exception is returned).  ``concurrent.futures.TimeoutError``
    past ``deadline``."""
    left = None if deadline is None else max(
        0.0, deadline - _time.perf_counter())
    exc_broken = None
    for fut in _cf.as_completed(futs, timeout=left):
        try:
            recs = fut.result()
        except BrokenProcessPool as exc:
            if broken is None:
                recs = _lost(futs[fut], exc)
            else:
                broken.extend(futs[fut])
                exc_broken = exc
                continue
        except Exception as exc:
            recs = _lost(futs[fut], exc)
        for rec in recs:
            finish(rec)
    return exc_broken


class SweepWorkersDied(RuntimeError):
    """The worker processes of ``sweep(workers=...)`` died before running
    a single run (the message says the usual cause)."""


def _run_own_pool(workers, payload, todo, chunksize, nruns, finish,
                  deadline, timed_out):
    """``todo`` on a process pool of ``workers`` that :func:`sweep` starts
    and stops.

    A worker that dies (SIGKILL, a crash in a run) breaks the pool, and the
    pool stops its other workers: the runs not yet started go to a new
    pool; the runs that had started (at most one per worker) are suspects,
    rerun at the end one at a time on a pool of one worker, where a death
    names its run exactly.  Only a run that kills its worker there is lost
    (recorded with ``'lost': True``, and not written to ``out``)."""
    ctx = _process_context()
    marks = ctx.Array('b', nruns, lock=False)   # 1: started, 2: ended
    size = chunksize or max(1, math.ceil(len(todo) / (4 * workers)))
    suspects, started_any = [], False
    while todo or suspects:
        isolated = not todo                 # one suspect at a time
        batch = suspects if isolated else todo
        nproc, nchunk = (1, 1) if isolated else (workers, size)
        pool = _cf.ProcessPoolExecutor(
            nproc, mp_context=ctx, initializer=_install,
            initargs=(payload, marks, os.getpid()))
        broken = []
        try:
            futs = {pool.submit(_run_installed, payload.digest, c): c
                    for c in _chunks(batch, nchunk)}
            exc_broken = _collect(futs, finish, deadline, broken)
        except _cf.TimeoutError:
            for fut in futs:
                fut.cancel()
            _kill_pool(pool)
            pool = None
            raise timed_out() from None
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        started_any = started_any or any(marks[i] for i, _ in batch)
        if broken and not started_any:
            raise SweepWorkersDied(
                f"sweep: the worker processes died before running anything "
                f"({exc_broken}); in a script, call sweep under "
                f"`if __name__ == '__main__':` (the workers import the "
                f"script, which must not start a sweep itself), or pass "
                f"workers=None to run in this process")
        in_flight = [(i, s) for i, s in broken if marks[i] == 1]
        waiting = [(i, s) for i, s in broken if marks[i] != 1]
        if broken and not in_flight:
            # a worker died outside any run: no run to blame, no progress
            for rec in _lost(waiting + (todo if isolated else suspects),
                             exc_broken):
                finish(rec)
            return
        if isolated:
            for rec in _lost(in_flight, exc_broken):     # exactly one
                finish(rec)
            suspects = waiting
        else:
            for i, _ in in_flight:
                marks[i] = 0
            suspects = suspects + in_flight
            todo = waiting
