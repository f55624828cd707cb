"""Parameter sweeps and Monte Carlo studies of a loop: :func:`sweep`.

One built loop serves a whole sweep: each run is
``nfblocks.simulate(loop, ..., params=setting)``, so the compiled backend is
built once (per process) and every setting only changes the params the
blocks declare (the torque sum's ``Kv``, the NFN's ``Df``, the plant's
``masses``, ...).

* :func:`grid` -- the cartesian product of lists of values (deterministic
  order: the last name varies fastest);
* :func:`samples` -- ``n`` seeded random settings drawn from distributions
  (:func:`uniform`, :func:`normal`, :func:`loguniform`, :func:`choice`); run
  ``i`` is drawn from its own stream ``SeedSequence(seed, spawn_key=(i,))``,
  so the settings do not depend on the number of workers, and the first
  ``k`` of ``samples(n, ...)`` are those of ``samples(k, ...)``;
* :func:`sweep` -- runs them serially, on any
  :class:`concurrent.futures.Executor`, on its own process pool
  (``workers=N``) or on a Dask cluster (a ``dask.distributed.Client``),
  appends each record to a JSON-lines file as it arrives (``out=``) and
  resumes from it;
* :class:`SweepResult` -- the records, sorted by run index.

Examples
--------
>>> import nfblocks as nfb
>>> s = nfb.scenarios.build(2, 'ctpd', T=0.5)
>>> res = nfb.sweep(s, nfb.grid(Kp=[100.0, 400.0]), backend='scheduled')
>>> len(res), [r['status'] for r in res]
(2, ['ok', 'ok'])
>>> res.best('mse[0]')['setting']
{'Kp': 400.0}
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures as _cf
from concurrent.futures.process import BrokenProcessPool
import hashlib
import itertools
import json
import math
import os
import pickle
import re
import sys as _sys
import threading
import time as _time
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import control as ct

from ._checks import floats, integer, real
from ._process import alive
from ._progress import ProgressLine
from .io import plain as _plain, save as _save
from .io import save, load  # noqa: F401  (exported by nfblocks)
from .engine.simulation import (BACKENDS, declared_params, simulate,
                                _check_param_names)

__all__ = ['sweep', 'grid', 'samples', 'uniform', 'normal', 'loguniform',
           'choice', 'Grid', 'Samples', 'Distribution', 'SweepResult',
           'SweepTimeout', 'SweepWorkersDied', 'RUN_KEYS', 'tracking_metrics',
           'read_records', 'load_spec',
           'run_spec', 'summary', 'plot_sweep', 'save', 'load']


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------

def _check_name(name):
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"setting names must be identifiers (param names), "
                         f"got {name!r}")


class Grid(Sequence):
    """The cartesian product of lists of values (see :func:`grid`).

    Attributes
    ----------
    axes : dict
        ``{name: [values]}`` (plain Python values).
    """

    def __init__(self, axes):
        self.axes = {}
        for name, values in axes.items():
            _check_name(name)
            if isinstance(values, (str, bytes, Mapping)) or np.ndim(
                    values) == 0 and not isinstance(values, (list, tuple)):
                raise TypeError(f"grid axis {name!r} must be a list of "
                                f"values, got {values!r}")
            vals = [_plain(v) for v in (values.tolist() if isinstance(
                values, np.ndarray) else values)]
            if not vals:
                raise ValueError(f"grid axis {name!r} is empty")
            self.axes[name] = vals
        self._shape = tuple(len(v) for v in self.axes.values())

    @property
    def shape(self):
        """The number of values of each axis."""
        return self._shape

    def __len__(self):
        return math.prod(self._shape) if self.axes else 0

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        i = int(i)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError('grid index out of range')
        idx = np.unravel_index(i, self._shape)
        return {k: v[j] for (k, v), j in zip(self.axes.items(), idx)}

    def __repr__(self):
        body = ', '.join(f'{k}={v!r}' for k, v in self.axes.items())
        return f'grid({body})'


def grid(axes=None, /, **kwargs):
    """The cartesian product of lists of param values.

    Parameters
    ----------
    axes : dict, optional
        ``{name: [values]}``; or give them as keywords.
    **kwargs
        ``name=[values]``: each value a number or an array (a nested list)
        of the param's shape; a 2-D array gives one value per row.

    Returns
    -------
    Grid
        A sequence of setting dicts, in :func:`itertools.product` order (the
        last name varies fastest).

    Examples
    --------
    >>> g = grid(Kv=[10, 20], Df=[[1.8, 1.5], [3.6, 3.0]])
    >>> len(g), g.shape
    (4, (2, 2))
    >>> g[1]
    {'Kv': 10, 'Df': [3.6, 3.0]}
    """
    merged = dict(axes or {})
    merged.update(kwargs)
    return Grid(merged)


class Distribution:
    """A distribution of one param value (see :func:`uniform`, ...).

    Subclasses implement ``draw(rng)`` with a :class:`numpy.random.Generator`
    and ``spec()`` (a plain description, for records and ``repr``).
    """

    def draw(self, rng):                        # pragma: no cover
        raise NotImplementedError

    def spec(self):                             # pragma: no cover
        raise NotImplementedError

    def __repr__(self):
        kind, args = self.spec()
        return f"{kind}({', '.join(repr(a) for a in args)})"


def _shape_of(kind, size, *arrays):
    """The shape of a draw: ``size`` (an integer >= 1 or a tuple of them),
    else that of the arrays broadcast together."""
    if size is None:
        return np.broadcast(*arrays).shape
    if isinstance(size, tuple):
        return tuple(integer(f'{kind}: size entry', k, minimum=1)
                     for k in size)
    return (integer(f'{kind}: size', size, minimum=1),)


class _Uniform(Distribution):
    def __init__(self, low, high, size=None, log=False):
        kind = 'loguniform' if log else 'uniform'
        self.low = floats(f'{kind}: low', low)
        self.high = floats(f'{kind}: high', high)
        self.size, self.log = size, log
        self.shape = _shape_of(kind, size, self.low, self.high)
        if not (np.all(np.isfinite(self.low)) and np.all(
                np.isfinite(self.high)) and np.all(self.high >= self.low)):
            raise ValueError(f"uniform needs finite low <= high, got "
                             f"{low!r}, {high!r}")
        if log and not np.all(self.low > 0):
            raise ValueError(f"loguniform needs low > 0, got {low!r}")

    def draw(self, rng):
        lo, hi = (np.log(self.low), np.log(self.high)) if self.log else \
            (self.low, self.high)
        v = rng.uniform(lo, hi, size=self.shape)
        return np.exp(v) if self.log else v

    def spec(self):
        return ('loguniform' if self.log else 'uniform',
                [_plain(self.low), _plain(self.high)])


class _Normal(Distribution):
    def __init__(self, mean, std, size=None):
        self.mean = floats('normal: mean', mean)
        self.std = floats('normal: std', std)
        self.shape = _shape_of('normal', size, self.mean, self.std)
        if not (np.all(np.isfinite(self.mean)) and np.all(
                np.isfinite(self.std)) and np.all(self.std >= 0)):
            raise ValueError(f"normal needs a finite mean and std >= 0, got "
                             f"{mean!r}, {std!r}")

    def draw(self, rng):
        return rng.normal(self.mean, self.std, size=self.shape)

    def spec(self):
        return 'normal', [_plain(self.mean), _plain(self.std)]


class _Choice(Distribution):
    def __init__(self, values):
        if isinstance(values, (str, bytes, Mapping)) or not isinstance(
                values, Iterable):
            raise TypeError(f"choice needs a list of values, got {values!r}")
        self.values = [_plain(v) for v in values]
        if not self.values:
            raise ValueError("choice needs at least one value")

    def draw(self, rng):
        return self.values[int(rng.integers(len(self.values)))]

    def spec(self):
        return 'choice', [self.values]


def uniform(low, high, size=None):
    """Uniform on ``[low, high)``.

    Parameters
    ----------
    low, high : float or array_like
        The bounds (finite numbers, ``low <= high``).
    size : int or tuple of int, optional
        Draw an array param entry by entry (e.g. ``masses``): ``size``
        entries (each an integer >= 1); default the shape of ``low`` and
        ``high``.

    Raises
    ------
    TypeError
        A bound is not a number (a string is refused) or ``size`` is not an
        integer.
    ValueError
        The bounds are not finite with ``low <= high``, or ``size < 1``.
    """
    return _Uniform(low, high, size)


def loguniform(low, high, size=None):
    """Log-uniform on ``[low, high)`` (``low > 0``): for gains over decades
    (``size`` as in :func:`uniform`)."""
    return _Uniform(low, high, size, log=True)


def normal(mean, std, size=None):
    """Normal with ``mean`` and standard deviation ``std`` (finite numbers,
    ``std >= 0``; ``size`` as in :func:`uniform`)."""
    return _Normal(mean, std, size)


def choice(values):
    """One of ``values``, each equally likely."""
    return _Choice(values)


class Samples(Sequence):
    """``n`` seeded random settings (see :func:`samples`).

    Attributes
    ----------
    n, seed : int
    distributions : dict
        ``{name: Distribution or fixed value}``.
    """

    def __init__(self, n, distributions, seed=0):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) \
                or n < 1:
            raise ValueError(f"n must be a positive integer (the number of "
                             f"settings), got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
                or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        for name in distributions:
            _check_name(name)
        self.n, self.seed = int(n), int(seed)
        self.distributions = dict(distributions)

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self.n))]
        i = int(i)
        if i < 0:
            i += self.n
        if not 0 <= i < self.n:
            raise IndexError('samples index out of range')
        rng = np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(i,)))
        return {k: _plain(d.draw(rng)) if isinstance(d, Distribution)
                else _plain(d) for k, d in self.distributions.items()}

    def __repr__(self):
        body = ', '.join(f'{k}={v!r}' for k, v in self.distributions.items())
        return f'samples({self.n}, {body}, seed={self.seed})'


def samples(n, seed=0, **distributions):
    """``n`` random settings, reproducible from ``seed``.

    Parameters
    ----------
    n : int
        Number of runs.
    seed : int, optional
        Run ``i`` draws from ``numpy.random.default_rng(SeedSequence(seed,
        spawn_key=(i,)))``: the settings depend on ``seed`` and ``i`` only
        (not on the worker count, nor on ``n``).
    **distributions
        ``name=`` a :class:`Distribution` (:func:`uniform`, :func:`normal`,
        :func:`loguniform`, :func:`choice`), or a fixed value; drawn in the
        order given.

    Returns
    -------
    Samples

    Examples
    --------
    >>> s = samples(3, masses=uniform(0.8, 1.2, size=2), seed=1)
    >>> len(s), len(s[0]['masses'])
    (3, 2)
    >>> s[2] == samples(5, masses=uniform(0.8, 1.2, size=2), seed=1)[2]
    True
    """
    return Samples(n, distributions, seed)


# ---------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------

def tracking_metrics(resp, window=None, settle=0.0):
    """Per-joint MSE and max ``|e|`` of the ``e[i]`` outputs of a run.

    Parameters
    ----------
    resp : control.TimeResponseData
    window : (float, float) or False, optional
        Only the points with ``window[0] <= t <= window[1]`` (None or
        False: all).
    settle : float, optional
        Only the points with ``t >= settle`` (default 0: all).

    Returns
    -------
    dict
        ``{'mse': [per joint], 'max_abs_e': [per joint]}``; empty when the
        response has no ``e[i]`` outputs.

    Raises
    ------
    TypeError
        ``settle`` or a bound of ``window`` is not a real number (a string
        is refused).
    ValueError
        ``window`` is not a pair, or no point is left.

    Examples
    --------
    >>> import numpy as np, control as ct
    >>> t = np.linspace(0, 1, 5)
    >>> resp = ct.TimeResponseData(t, np.vstack([t, -t]), issiso=False,
    ...                            output_labels=['e[0]', 'e[1]'])
    >>> tracking_metrics(resp, settle=0.5)['max_abs_e']
    [1.0, 1.0]
    """
    idx = _error_outputs(resp.output_labels)
    if not idx:
        return {}
    t = np.asarray(resp.time)
    sel = t >= real('settle', 0.0 if settle is None else settle) - 1e-12
    if window is not None and window is not False:
        w0, w1 = _window(window)
        sel &= (t >= w0 - 1e-12) & (t <= w1 + 1e-12)
    if not np.any(sel):
        raise ValueError(f"no output points after settle={settle} within "
                         f"window={window}")
    e = np.asarray(resp.outputs)[idx][:, sel]
    return {'mse': np.mean(e ** 2, axis=1).tolist(),
            'max_abs_e': np.max(np.abs(e), axis=1).tolist()}


def _error_outputs(labels):
    """The indices of the ``e[i]`` outputs (those :func:`tracking_metrics`
    measures)."""
    return [i for i, s in enumerate(labels) if s.startswith('e[')]


def _window(window):
    """A metrics window as a pair of floats ``(start, end)``."""
    try:
        w0, w1 = window
    except (TypeError, ValueError):
        raise ValueError(f"window must be a pair (start, end) or False, got "
                         f"{window!r}") from None
    return real('window start', w0), real('window end', w1)


#: A metric's name, or a name and an index: ``'mse'``, ``'mse[0]'``.
_METRIC = re.compile(r'([^\[\]]+)(?:\[([0-9]+)\])?', re.ASCII)


def _metric_sizes(records):
    """``{name: entries}`` of the records' metrics (0: not a list)."""
    sizes = {}
    for r in records:
        for k, v in (r.get('metrics') or {}).items():
            sizes[k] = max(sizes.get(k, 0),
                           len(v) if isinstance(v, list) else 0)
    return sizes


def _describe(sizes):
    """The metrics of ``sizes`` and their entries, for messages: ``'mse'
    (or 'mse[0]' to 'mse[1]'), 'final'``."""
    def one(k, n):
        if not n:
            return repr(k)
        return f"'{k}' (or '{k}[0]'" + (f" to '{k}[{n - 1}]')" if n > 1
                                         else ')')
    return ', '.join(one(k, n) for k, n in sizes.items()) or 'no metrics'


def _metric_parts(name, have=''):
    """``'mse'`` -> ``('mse', None)``, ``'mse[1]'`` -> ``('mse', 1)``;
    ``have`` (what metrics there are) ends the message of a malformed
    name."""
    if not isinstance(name, str):
        raise TypeError(f"metric must be a name such as 'mse' or 'mse[0]', "
                        f"got {name!r}{have}")
    m = _METRIC.fullmatch(name)
    if m is None:
        raise ValueError(
            f"metric {name!r} is not a metric name: give a metric's name, "
            f"such as 'mse' (a per-joint metric summed over the joints), or "
            f"a name and an index, such as 'mse[0]' (joint 0){have}")
    return m[1], None if m[2] is None else int(m[2])


def _check_metric(name, sizes, whose='the records have'):
    """Refuse a malformed metric name, or one that ``sizes`` (see
    :func:`_metric_sizes`) does not have when it has any."""
    have = f'; {whose} {_describe(sizes)}'
    base, index = _metric_parts(name, have)
    if sizes and (base not in sizes or index is not None
                  and index >= sizes[base]):
        raise ValueError(f"unknown metric {name!r}{have}")


def _metric_value(record, name):
    """A scalar of a record's metric: ``'mse[1]'`` indexes, a per-joint
    list is summed; None when missing."""
    base, index = _metric_parts(name)
    m = record.get('metrics') or {}
    if base not in m:
        return None
    value = m[base]
    if index is not None:
        value = value[index] if isinstance(value, list) and \
            index < len(value) else None
    elif isinstance(value, list):
        flat = np.asarray(value, dtype=float).ravel() if all(
            v is not None for v in value) else None
        value = None if flat is None else float(np.sum(flat))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------

def _flatten(name, value, out):
    if isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(f'{name}[{i}]', v, out)
    else:
        out[name] = value


class SweepResult(list):
    """The records of a sweep, sorted by run index (a list of dicts).

    Each record holds ``index``, ``status`` (``'ok'`` or ``'failed'``),
    ``setting`` (the params of the run), ``metrics``, ``error`` (None, or
    ``{'type': ..., 'message': ...}``), ``wall_time`` (s, simulation and
    metrics), ``backend``, ``nfev`` and ``trajectory`` (the saved
    response's path, or None).

    Attributes
    ----------
    settings : Grid, Samples or list
        What was swept (for :func:`plot_sweep`).
    wall_time : float
        Seconds the whole :func:`sweep` call took.
    """

    def __init__(self, records=(), settings=None, wall_time=None):
        super().__init__(sorted(records, key=lambda r: r['index']))
        self.settings = settings
        self.wall_time = wall_time

    @classmethod
    def load(cls, path, settings=None):
        """The sweep written to the JSON-lines file ``path`` (the ``out``
        of :func:`sweep`, finished or not), as a :class:`SweepResult`.

        Parameters
        ----------
        path : str or os.PathLike
        settings : Grid, Samples or list, optional
            What was swept, for :func:`plot_sweep` (the file holds the
            settings of each run, not the grid they came from).

        Examples
        --------
        >>> import os, tempfile, nfblocks as nfb
        >>> s = nfb.scenarios.build(2, 'ctpd', T=0.2)
        >>> g = nfb.grid(Kp=[100.0, 200.0])
        >>> out = os.path.join(tempfile.mkdtemp(), 'runs.jsonl')
        >>> _ = nfb.sweep(s, g, out=out, backend='scheduled')
        >>> res = nfb.SweepResult.load(out, settings=g)
        >>> len(res), [r['setting']['Kp'] for r in res]
        (2, [100.0, 200.0])
        """
        return cls(read_records(path), settings)

    @property
    def records(self):
        """The records, as a plain list."""
        return list(self)

    @property
    def ok(self):
        """The records of the runs that succeeded."""
        return [r for r in self if r['status'] == 'ok']

    @property
    def failed(self):
        """The records of the runs that failed."""
        return [r for r in self if r['status'] != 'ok']

    def values(self, metric):
        """One metric over the runs as an array (NaN where a run failed);
        ``'mse[0]'`` picks a joint, ``'mse'`` sums the joints.

        Raises
        ------
        ValueError
            ``metric`` is not of these forms, or no record has it (when
            some record has metrics); the message lists those they have.
        """
        _check_metric(metric, _metric_sizes(self))
        return np.array([np.nan if (v := _metric_value(r, metric)) is None
                         else v for r in self])

    def best(self, metric='mse', mode='min'):
        """The record of the successful run with the smallest (``mode='max'``:
        largest) value of ``metric`` (``'mse[0]'`` picks a joint, ``'mse'``
        sums the joints; ValueError as in :meth:`values`)."""
        if mode not in ('min', 'max'):
            raise ValueError(f"mode must be 'min' or 'max', got {mode!r}")
        _check_metric(metric, _metric_sizes(self))
        cands = [(v, r['index'], r) for r in self.ok
                 if (v := _metric_value(r, metric)) is not None
                 and not math.isnan(v)]
        if not cands:
            raise ValueError(f"no successful run has the metric {metric!r}")
        sign = 1.0 if mode == 'min' else -1.0
        return min(cands, key=lambda c: (sign * c[0], c[1]))[2]

    def to_dataframe(self):
        """The records as a :class:`pandas.DataFrame`, one row per run.

        Columns: ``index``, ``status``, the setting's names, the metrics
        (lists spread over ``name[i]`` columns; a metric named like a
        setting becomes ``metrics.name``), ``wall_time``, ``backend``,
        ``nfev``, ``error_type``, ``error_message``, ``trajectory``.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "SweepResult.to_dataframe needs pandas: pip install pandas "
                "(or pip install 'nfblocks[dask]')") from None
        rows = []
        for r in self:
            row = {'index': r['index'], 'status': r['status']}
            setting = {}
            _flatten_dict(r.get('setting') or {}, setting)
            row.update(setting)
            metrics = {}
            _flatten_dict(r.get('metrics') or {}, metrics)
            for k, v in metrics.items():
                row[f'metrics.{k}' if k in row else k] = v
            err = r.get('error') or {}
            row.update(wall_time=r.get('wall_time'),
                       backend=r.get('backend'), nfev=r.get('nfev'),
                       error_type=err.get('type'),
                       error_message=err.get('message'),
                       trajectory=r.get('trajectory'))
            rows.append(row)
        return pd.DataFrame(rows)

    def __repr__(self):
        nok = len(self.ok)
        return (f'<SweepResult: {len(self)} runs, {nok} ok, '
                f'{len(self) - nok} failed>')


def _flatten_dict(d, out):
    for k, v in d.items():
        _flatten(k, v, out)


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
# The results file
# ---------------------------------------------------------------------------

def read_records(path):
    """The records of a JSON-lines results file written by :func:`sweep`.

    A last line cut short (the process was killed while writing it) is
    ignored; a damaged line elsewhere raises ValueError.
    """
    with open(path, 'rb') as f:
        data = f.read()
    return _parse_lines(data, path)[0]


def _parse_lines(data, path):
    records, lines = [], data.split(b'\n')
    good_end = 0
    pos = 0
    for k, line in enumerate(lines):
        end = pos + len(line)
        last = k == len(lines) - 1
        if line.strip():
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or 'index' not in rec or \
                        'setting' not in rec:
                    raise ValueError('not a sweep record')
            except ValueError:
                if last:               # cut short by a crash: drop it
                    break
                raise ValueError(f"{os.fspath(path)}: line {k + 1} is not a "
                                 f"sweep record") from None
            records.append(rec)
        good_end = end + (0 if last else 1)
        pos = end + 1
    return records, good_end


def _open_out(path, settings):
    """Load the records already in ``path`` (checked against ``settings``)
    and open it for appending."""
    done = {}
    if os.path.exists(path):
        with open(path, 'rb') as f:
            data = f.read()
        records, good_end = _parse_lines(data, path)
        for rec in records:
            i = rec['index']
            if not isinstance(i, int) or i < 0 or i >= len(settings):
                raise ValueError(
                    f"{path} holds the results of a different sweep: it has "
                    f"run {i!r}, this sweep has runs 0 to "
                    f"{len(settings) - 1}; use another out file (or delete "
                    f"this one to start over)")
            if rec['setting'] != settings[i]:
                raise ValueError(
                    f"{path} holds the results of a different sweep: run {i} "
                    f"there has setting {rec['setting']}, in this sweep it is "
                    f"{settings[i]}; use another out file (or delete this "
                    f"one to start over)")
            done.setdefault(i, rec)
        if good_end < len(data) or (data and not data.endswith(b'\n')):
            with open(path, 'r+b') as f:        # drop a cut-short line
                f.truncate(good_end)
                if good_end and data[good_end - 1:good_end] != b'\n':
                    f.seek(good_end)
                    f.write(b'\n')
    else:
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
    return done, open(path, 'a', encoding='utf-8')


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
        w0, w1 = _window(window)
        if not w1 > w0:
            raise ValueError(f"window must have end > start, got {window!r}")
        window = (w0, w1)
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
            if _is_dask_client(executor):
                _run_dask(executor, payload, chunks, finish, deadline,
                          timed_out)
            else:
                futs = {executor.submit(_run_chunk, payload, c): c
                        for c in chunks}
                try:
                    _collect(futs, finish, deadline)
                except _cf.TimeoutError:
                    for fut in futs:
                        fut.cancel()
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


def _run_dask(client, payload, chunks, finish, deadline, timed_out):
    from distributed import as_completed
    remote = client.scatter(payload, broadcast=True)
    futs = {}
    for c in chunks:
        fut = client.submit(_run_chunk, remote, c, pure=False)
        futs[fut.key] = (fut, c)
    left = None if deadline is None else max(
        0.0, deadline - _time.perf_counter())
    try:
        for fut in as_completed([f for f, _ in futs.values()],
                                timeout=left):
            try:
                recs = fut.result()
            except Exception as exc:
                recs = _lost(futs[fut.key][1], exc)
            for rec in recs:
                finish(rec)
    except (TimeoutError, _cf.TimeoutError, asyncio.TimeoutError):
        client.cancel([f for f, _ in futs.values()])
        raise timed_out() from None


# ---------------------------------------------------------------------------
# TOML specs and the command line
# ---------------------------------------------------------------------------

_SPEC_KEYS = {'scenario', 'controller', 'T', 'dt', 'backend', 'params',
              'grid', 'samples', 'metrics', 'chunksize'}
_DISTS = {'uniform': uniform, 'normal': normal, 'loguniform': loguniform}


def _read_toml(path):
    try:
        import tomllib
    except ImportError:                                # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            raise ImportError(
                "reading a sweep spec needs Python >= 3.11 (tomllib) or the "
                "tomli package on Python 3.10: pip install tomli") from None
    with open(path, 'rb') as f:
        return tomllib.load(f)


def _distribution(name, spec):
    if not isinstance(spec, Mapping):
        return spec                                  # a fixed value
    kinds = [k for k in spec if k in _DISTS or k == 'choice']
    extra = set(spec) - set(kinds) - {'size'}
    if len(kinds) != 1 or extra:
        raise ValueError(
            f"[samples] {name}: give one of uniform = [lo, hi], normal = "
            f"[mean, std], loguniform = [lo, hi], choice = [values] (and "
            f"optionally size = k), got {dict(spec)}")
    kind = kinds[0]
    args = spec[kind]
    if kind != 'choice' and (not isinstance(args, list) or len(args) != 2):
        raise ValueError(f"[samples] {name}: {kind} needs two values, got "
                         f"{args!r}")
    try:
        if kind == 'choice':
            return choice(args)
        return _DISTS[kind](args[0], args[1], spec.get('size'))
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"[samples] {name}: {exc}") from None


def load_spec(path):
    """Read a sweep spec (TOML, see ``docs/sweeps.md``) into the keywords of
    :func:`run_spec`: ``{'scenario', 'settings', 'sweep_kwargs', ...}``."""
    raw = _read_toml(path)
    unknown = set(raw) - _SPEC_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; allowed: "
                         f"{sorted(_SPEC_KEYS)}")

    def table(key):
        value = raw.get(key, {})
        if not isinstance(value, Mapping):
            raise TypeError(f"{path}: {key} must be a table ([{key}]), got "
                            f"{value!r}")
        return dict(value)

    for key in ('scenario', 'controller'):
        if key not in raw:
            raise ValueError(f"{path}: missing {key!r}")
    if ('grid' in raw) == ('samples' in raw):
        raise ValueError(f"{path}: give exactly one of [grid] and [samples]")
    if 'grid' in raw:
        settings = grid(table('grid'))
    else:
        s = table('samples')
        n = s.pop('n', None)
        seed = s.pop('seed', 0)
        if n is None:
            raise ValueError(f"{path}: [samples] needs n")
        settings = samples(n, seed=seed, **{k: _distribution(k, v)
                                            for k, v in s.items()})
    met = table('metrics')
    unknown = set(met) - {'window', 'settle'}
    if unknown:
        raise ValueError(f"{path}: [metrics] takes window and settle, got "
                         f"{sorted(unknown)}")
    kwargs = {'backend': raw.get('backend', 'auto'),
              'window': met.get('window'), 'settle': met.get('settle'),
              'params': raw.get('params'), 'chunksize': raw.get('chunksize')}
    return {'scenario': raw['scenario'], 'controller': raw['controller'],
            'T': raw.get('T'), 'dt': raw.get('dt'), 'settings': settings,
            'sweep_kwargs': kwargs}


def _spec_scenario(spec):
    from .paper import scenarios as _sc
    return _sc.build(spec['scenario'], spec['controller'], T=spec['T'],
                     dt=spec['dt'])


def run_spec(spec, out, *, workers=None, executor=None, progress=True):
    """Run a spec from :func:`load_spec`; returns the :class:`SweepResult`."""
    return sweep(_spec_scenario(spec), spec['settings'], out=out,
                 workers=workers, executor=executor, progress=progress,
                 **spec['sweep_kwargs'])


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.4g}'
    if isinstance(value, list):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


def summary(result, metric='mse', rows=20):
    """A text table of a sweep: counts, the best run, and the runs (the
    ``rows // 2`` best when there are more than ``rows``; a malformed
    ``metric`` is a ValueError as in :meth:`SweepResult.values`, one the
    records do not have leaves out the best run)."""
    _metric_parts(metric, f'; the records have '
                          f'{_describe(_metric_sizes(result))}')
    ok, failed = result.ok, result.failed
    lines = [f'{len(result)} runs: {len(ok)} ok, {len(failed)} failed; '
             f'{sum(r["wall_time"] or 0 for r in result):.1f} s of runs']
    try:
        b = result.best(metric)
        lines.append(f"best {metric}: run {b['index']} "
                     + ', '.join(f'{k}={_fmt(v)}'
                                 for k, v in b['setting'].items())
                     + f" -> {_fmt(_metric_value(b, metric))}")
    except ValueError:
        pass
    shown = list(result)
    note = ''
    if len(shown) > rows:
        keep = sorted(ok, key=lambda r: (_metric_value(r, metric) is None,
                                         _metric_value(r, metric) or 0.0))
        shown = keep[:rows // 2] + failed[:rows // 2]
        note = (f'(the {min(len(keep), rows // 2)} best runs by {metric} and '
                f'{min(len(failed), rows // 2)} failed of {len(result)})')
    names = []
    for r in result:
        for k in r['setting']:
            if k not in names:
                names.append(k)
    mnames = []
    for r in ok:
        for k, v in r['metrics'].items():
            if k not in mnames and (isinstance(v, (int, float)) or (
                    isinstance(v, list) and len(v) <= 4)):
                mnames.append(k)
    header = ['run'] + names + mnames[:4] + ['status']
    table = [header]
    for r in shown:
        row = [str(r['index'])] + [_fmt(r['setting'].get(k, ''))
                                   for k in names]
        row += [_fmt(r['metrics'].get(k, '')) for k in mnames[:4]]
        err = r.get('error') or {}
        status = r['status'] if r['status'] == 'ok' else \
            f"failed: {err.get('type')}: {str(err.get('message'))[:60]}"
        table.append(row + [status])
    widths = [max(len(t[c]) for t in table) for c in range(len(header))]
    if note:
        lines.append(note)
    for t in table:
        lines.append('  '.join(c.ljust(w) for c, w in zip(t, widths))
                     .rstrip())
    return '\n'.join(lines)


def _plottable(settings):
    """Whether :func:`plot_sweep` draws a sweep of ``settings``."""
    return isinstance(settings, Grid) and len(settings.axes) in (1, 2)


def plot_sweep(result, metric, path):
    """Plot ``metric`` over a 1-D grid (a line per joint) or a 2-D grid (a
    heat map, joints summed unless ``metric`` picks one like ``'mse[0]'``)
    and write it to ``path`` (in the format of its extension; written under
    a temporary name and renamed, so an existing plot is replaced only by a
    complete one)."""
    settings = result.settings
    if not _plottable(settings):
        raise ValueError("plot_sweep plots a 1-D or 2-D grid sweep")
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    names = list(settings.axes)

    def ticks(vals):
        if all(isinstance(v, (int, float)) for v in vals):
            return np.asarray(vals, dtype=float), None
        return np.arange(len(vals), dtype=float), [_fmt(v) for v in vals]
    if len(names) == 1:
        x, labels = ticks(settings.axes[names[0]])
        first = next((r for r in result.ok), None)
        value = (first or {}).get('metrics', {}).get(metric)
        if '[' not in metric and isinstance(value, list):
            for j in range(len(value)):
                ax.plot(x, result.values(f'{metric}[{j}]'), 'o-',
                        label=f'{metric}[{j}]')
            ax.legend()
        else:
            ax.plot(x, result.values(metric), 'o-', label=metric)
        ax.set_xlabel(names[0])
        ax.set_ylabel(metric)
        if labels:
            ax.set_xticks(x, labels)
    else:
        Z = result.values(metric).reshape(settings.shape)
        (x, xl), (y, yl) = (ticks(settings.axes[n]) for n in names)
        im = ax.imshow(Z.T, origin='lower', aspect='auto', cmap='viridis')
        ax.set_xticks(range(len(x)), xl or [_fmt(v) for v in x.tolist()])
        ax.set_yticks(range(len(y)), yl or [_fmt(v) for v in y.tolist()])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        fig.colorbar(im, ax=ax, label=metric + ('' if '[' in metric
                                                  else ' (joints summed)'))
    ax.set_title(f'{metric} over the sweep')
    fig.tight_layout()
    from ._files import savefig
    savefig(fig, path)          # a temporary file, renamed when complete
    return path


def cli(args):
    """``nfblocks sweep`` (the parsed arguments of :mod:`nfblocks.cli`).

    The spec (:func:`load_spec`, then the scenario and the arguments of
    :func:`sweep`) is checked before the first run, as are ``--metric``
    (against the metrics the runs will have) and what ``--plot`` needs; a
    bad spec raises, a ``--metric`` or ``--plot`` the sweep cannot give
    returns 2.
    """
    spec = load_spec(args.spec)
    scen = _spec_scenario(spec)
    joints = len(_error_outputs(scen.system.output_labels))
    try:                # against the metrics of tracking_metrics
        _check_metric(args.metric, dict.fromkeys(('mse', 'max_abs_e'), joints)
                      if joints else {}, 'the runs will have')
    except (TypeError, ValueError) as exc:
        print(f'nfblocks sweep: --metric: {exc}', file=_sys.stderr)
        return 2
    settings = spec['settings']
    if args.plot and not _plottable(settings):
        what = (f'a [grid] of {len(settings.axes)} names'
                if isinstance(settings, Grid) else '[samples]')
        print(f'nfblocks sweep: --plot draws a [grid] of 1 or 2 names; '
              f'{args.spec} has {what}', file=_sys.stderr)
        return 2
    executor = client = None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            print("nfblocks sweep: --scheduler needs dask: pip install "
                  "'nfblocks[dask]'", file=_sys.stderr)
            return 1
        client = executor = Client(args.scheduler)
    try:
        result = sweep(scen, settings, out=args.out, workers=args.workers,
                       executor=executor, progress=not args.quiet,
                       **spec['sweep_kwargs'])
    finally:
        if client is not None:
            client.close()
    print(summary(result, args.metric))
    if args.plot:
        plot_sweep(result, args.metric, args.plot)
        print(f'plot: {args.plot}')
    return 0
