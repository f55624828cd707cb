"""Sweep records: the default metrics, :class:`SweepResult` and the
JSON-lines results file."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np

from .._checks import real, window as checked_window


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
        w0, w1 = checked_window('window', window, ' or False')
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
