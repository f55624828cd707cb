"""Sweeps from TOML files, the summary table, the plot and ``nfblocks
sweep``."""

from __future__ import annotations

import sys as _sys
from collections.abc import Mapping

import numpy as np
from ._results import (_check_metric, _describe, _error_outputs,
                       _metric_parts, _metric_sizes, _metric_value)
from ._run import sweep
from ._settings import (Grid, choice, grid, loguniform, normal, samples,
                        uniform)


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
    from ..paper import scenarios as _sc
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
    from .._files import savefig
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
