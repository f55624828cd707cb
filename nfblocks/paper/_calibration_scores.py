"""Scoring a calibration (:mod:`nfblocks.paper.calibrate`): the running
sums a run records, the MSE of every window read off them, and the score
of four MSEs against the paper's."""

from __future__ import annotations

import numpy as np

from . import scenarios as sc

#: The four numbers section 6.1 prints: MSE per joint, scenario 1.
PAPER = {c: list(v) for c, v in sc.PAPER_MSE[1].items()}

#: Resolution (s) of the MSE windows' ends, and their shortest length.
WINDOW_GRID = 0.1
MIN_WINDOW = 1.0

_CONTROLLERS = ('nfn', 'nn')


def score(mse, target=None):
    """How well four MSEs reproduce the paper's.

    Parameters
    ----------
    mse : dict
        ``{'nfn': [j1, j2], 'nn': [j1, j2]}``.
    target : dict, optional
        The numbers to reproduce (default :data:`PAPER`).

    Returns
    -------
    dict
        ``max_rel_error``: ``max |mse / target - 1|``; ``rms_log_ratio``:
        ``sqrt(mean(log(mse / target)^2))`` (inf for an MSE of zero).
    """
    target = PAPER if target is None else target
    pred = np.array([mse[c] for c in _CONTROLLERS], dtype=float).ravel()
    want = np.array([target[c] for c in _CONTROLLERS], dtype=float).ravel()
    ratio = pred / want
    with np.errstate(divide='ignore', invalid='ignore'):
        logs = np.log(ratio) if np.all(ratio > 0) else np.inf
    return {'max_rel_error': float(np.max(np.abs(ratio - 1.0))),
            'rms_log_ratio': float(np.sqrt(np.mean(np.square(logs))))}


class _Sums:
    """Sweep metric: the running sums of e_i^2 and r_i^2 (inclusive) at
    every WINDOW_GRID, on the output grid and at every ``stride``-th point,
    and the squares there, from which any window's MSE follows."""

    def __init__(self, strides):
        self.strides = tuple(sorted(set(strides)))

    def __call__(self, resp):
        t = resp.time
        dt = t[1] - t[0]
        per = round(WINDOW_GRID / dt)
        out = {}
        for m in ('e', 'r'):
            idx = [resp.output_labels.index(f'{m}[{i}]') for i in (0, 1)]
            y2 = resp.outputs[idx] ** 2
            entry = {'sq': y2[:, ::per].tolist()}
            for s in self.strides:
                z = np.where(np.arange(t.size) % s == 0, y2, 0.0)
                entry[f'sum{s}'] = np.cumsum(z, axis=1)[:, ::per].tolist()
            out[m] = entry
        return {'sums': out, 'dt': float(dt)}


def window_scores(recs, measure, stride, target=None):
    """The score of every MSE window of one run setting.

    Parameters
    ----------
    recs : dict
        ``{'nfn': record, 'nn': record}``, sweep records whose metrics hold
        the running sums :func:`calibrate` records.
    measure : {'e', 'r'}
    stride : int
        Output-grid points per sample (1: the grid).
    target : dict, optional
        Default :data:`PAPER`.

    Returns
    -------
    max_rel, rms_log : ndarray, shape (n, n)
        Indexed ``[a, b]`` for the window ``[a, b] * WINDOW_GRID``; NaN
        where ``b - a`` is below ``MIN_WINDOW``.
    mse : dict
        ``{'nfn': (2, n, n), 'nn': (2, n, n)}`` arrays of the windows' MSEs.
    """
    target = PAPER if target is None else target
    mse = {}
    for c in _CONTROLLERS:
        m = recs[c]['metrics']
        sums = m['sums'][measure]
        P = np.asarray(sums[f'sum{stride}'])
        sq = np.asarray(sums['sq'])
        per = round(WINDOW_GRID / m['dt'])
        n = P.shape[1]
        a, b = np.meshgrid(np.arange(n), np.arange(n), indexing='ij')
        count = (b - a) * per // stride + 1
        total = P[:, None, :] - P[:, :, None] + sq[:, :, None]
        with np.errstate(invalid='ignore', divide='ignore'):
            mse[c] = np.where(b - a >= round(MIN_WINDOW / WINDOW_GRID),
                              total / count, np.nan)
    ratios = [mse[c][j] / target[c][j] for c in _CONTROLLERS for j in (0, 1)]
    R = np.stack(ratios)
    with np.errstate(invalid='ignore', divide='ignore'):
        max_rel = np.max(np.abs(R - 1.0), axis=0)
        rms_log = np.sqrt(np.mean(np.log(np.where(R > 0, R, np.nan)) ** 2,
                                  axis=0))
    return max_rel, rms_log, mse


def _stride(step):
    """Output-grid points per step of a fixed-step solver whose steps
    fall on the grid at fewer points than it has; else None."""
    if step is None:
        return None
    k = sc.grid_points_per_step(step, sc.SETTINGS['dt'])
    return k if k is not None and k > 1 else None


def _measurements(measures, key):
    """(measure, sampling, stride) choices of a run setting: on the
    grid, and at the steps where they are coarser than the grid."""
    k = _stride(key[2])
    out = []
    for m in measures:
        out.append((m, 'grid', 1))
        if k is not None:
            out.append((m, 'steps', k))
    return out


def _better(a, b):
    """Entry ``a`` ranks before ``b`` (None: ranks last)."""
    return b is None or (a['max_rel_error'], a['rms_log_ratio']) < \
        (b['max_rel_error'], b['rms_log_ratio'])


def _best_of(measures, target, key, recs):
    """The best measurement of one run setting over every window, and the
    best with the whole run as the window: (best, whole, settings scored,
    fits {0.1: n, 0.2: n, 0.5: n})."""
    best = whole = None
    tried = 0
    fits = {0.1: 0, 0.2: 0, 0.5: 0}
    for measure, sampling, stride in _measurements(measures, key):
        max_rel, rms_log, mse = window_scores(recs, measure, stride,
                                              target)
        ok = np.isfinite(max_rel)
        tried += int(ok.sum())
        for f in fits:
            fits[f] += int((max_rel[ok] <= f).sum())
        order = np.lexsort((np.where(ok, rms_log, np.inf).ravel(),
                            np.where(ok, max_rel, np.inf).ravel()))
        ab = np.unravel_index(order[0], max_rel.shape)
        entry = _entry(key, measure, sampling, ab, max_rel, rms_log, mse)
        if _better(entry, best):
            best = entry
        n = max_rel.shape[0] - 1
        entry = _entry(key, measure, sampling, (0, n), max_rel, rms_log, mse)
        if _better(entry, whole):
            whole = entry
    return best, whole, tried, fits


def _entry(key, measure, sampling, ab, max_rel, rms_log, mse):
    a, b = ab
    setting = {'initial_state': list(key[0]), 'solver': key[1],
               'step': key[2],
               'mse_window': [round(a * WINDOW_GRID, 6),
                              round(b * WINDOW_GRID, 6)],
               'measure': measure, 'sampling': sampling}
    return {'setting': setting,
            'mse': {c: [float(mse[c][j][a, b]) for j in (0, 1)]
                    for c in _CONTROLLERS},
            'max_rel_error': float(max_rel[a, b]),
            'rms_log_ratio': float(rms_log[a, b])}


def _score_at(target, recs, setting):
    """The entry of one run setting measured as ``setting`` says."""
    stride = 1 if setting['sampling'] == 'grid' else \
        _stride(setting['step'])
    max_rel, rms_log, mse = window_scores(recs, setting['measure'], stride,
                                          target)
    a, b = (round(w / WINDOW_GRID) for w in setting['mse_window'])
    key = (tuple(setting['initial_state']), setting['solver'],
           setting['step'])
    return _entry(key, setting['measure'], setting['sampling'], (a, b),
                  max_rel, rms_log, mse)
