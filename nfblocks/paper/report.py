"""Reproduce the paper's section 6: every run of its four scenarios, its figures 3–9,
the MSE tables and a verdict on each claim (``nfblocks paper``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys as _sys
import time as _time

import numpy as np

from . import scenarios as sc
from .._files import atomic_write, savefig
from ..plotting import plot_errors, plot_tracking

__all__ = ['run_all', 'evaluate_claims', 'write_outputs', 'main']


def _window_mse(resp, window):
    return sc.metrics(resp, window)['mse_window']


#: Extra runs beside the paper's: key -> (scenario, controllers, build
#: keywords, description).
ALTERNATIVES = {
    '3-alt': (3, None, {'tau_d': 20.0},
              'scenario 3 with the tau_d = 20 of scenario 2 kept (an '
              'alternative reading of scenario 3)'),
    '1-on-reference': (1, None, {'start_on_reference': True},
                       'scenario 1 started on the reference, q(0) = qd(0), '
                       'dq(0) = dqd(0): no start-up transient'),
    '1-hopping': (1, ('nfn',), {'bound': 1000.0},
                  'scenario 1 NFN with the hopping bound M_fi = 1000, below '
                  'the largest |Xf_i . W_il| of the ideal law, so hopping '
                  'acts'),
}


def check_horizon(T):
    """``T`` (None: the paper's horizon) as a float, refused unless it is
    past the start of every scenario's event (scenario 4's disturbance
    starts at 10 s), so that every claim has its event to judge."""
    if T is None:
        return None
    start = max(w[0] for w in sc._WINDOWS.values() if w is not None)
    try:
        T = float(T)
    except (TypeError, ValueError):
        raise TypeError(f"T must be a number of seconds, got {T!r}") from None
    if not (math.isfinite(T) and T > start):
        raise ValueError(f"T must be > {start:g} s (scenario 4's "
                         f"disturbance starts at {start:g} s), got {T:g}")
    return T


def run_all(progress=True, stream=None, alternatives=True, backend='auto',
            T=None):
    """Run every controller of every scenario, and the extra runs of
    :data:`ALTERNATIVES`.

    Parameters
    ----------
    progress : bool, optional
        Print progress to ``stream`` (default stderr).
    stream : file object, optional
    alternatives : bool, optional
        Also the runs of :data:`ALTERNATIVES` (default True).
    backend : str, optional
        As for :func:`nfblocks.paper.scenarios.run`.
    T : float, optional
        Horizon of every run (default the paper's, 30 s).  Must be above
        10 s, the start of scenario 4's disturbance (:func:`check_horizon`);
        shorter runs are quicker, but they are not the paper's.

    Returns
    -------
    dict
        ``{scenario: {controller: run}}`` as :func:`nfblocks.paper.scenarios.run`
        returns, plus one entry per key of :data:`ALTERNATIVES`.
    """
    stream = stream or _sys.stderr
    T = check_horizon(T)
    out = {}
    for k in sc.CONTROLLERS:
        if progress:
            print(f'scenario {k}: {sc._DESCRIPTIONS[k]}', file=stream)
        out[k] = sc.run(k, progress=progress, backend=backend, T=T)
    if alternatives:
        for key, (k, ctrls, kw, text) in ALTERNATIVES.items():
            if progress:
                print(f'{key}: {text}', file=stream)
            out[key] = sc.run(k, ctrls, progress=progress, backend=backend,
                              T=T, **kw)
    return out


def _fmt(values):
    return '[' + ', '.join(f'{v:.3g}' for v in values) + ']'


def _delta(runs, ref_runs, ctrl, ref_ctrl, window):
    """Window-MSE increase of a run over its event-free reference."""
    with_ = runs[ctrl]['metrics']['mse_window'] if window is None else \
        _window_mse(runs[ctrl]['response'], window)
    without = _window_mse(ref_runs[ref_ctrl]['response'], window)
    return [a - b for a, b in zip(with_, without)], with_, without


def _affected_claim(scenario, runs, ref, window, claim, joint2=True):
    d_nfn, nfn_w, nfn_ref = _delta(runs, ref, 'nfn', 'nfn_no_disturbance',
                                   window)
    d_ct, ct_w, ct_ref = _delta(runs, ref, 'ctpd', 'ctpd_no_disturbance',
                                window)
    seriously = all(c >= 5 * max(f, 0.0) and c > 0
                    for c, f in zip(d_ct, d_nfn))
    mostly2 = d_ct[1] > d_ct[0]
    holds = seriously and (mostly2 if joint2 else True)
    below = [a < b for a, b in zip(nfn_w, ct_w)]
    evidence = (
        f"window {window[0]:g}-{window[1]:g} s MSE, event vs no event "
        f"(scenario 2's undisturbed runs): CT-PD {_fmt(ct_w)} vs "
        f"{_fmt(ct_ref)} (increase {_fmt(d_ct)}); NFN {_fmt(nfn_w)} vs "
        f"{_fmt(nfn_ref)} (increase {_fmt(d_nfn)}). Criterion: CT-PD's "
        f"increase >= 5x the NFN's on both joints"
        + (" and larger on joint 2 than on joint 1" if joint2 else '')
        + f": {'met' if seriously else 'not met'}"
        + (f"; joint 2 vs joint 1: {'met' if mostly2 else 'not met'}"
           if joint2 else '') + '. In absolute terms the NFN\'s window '
        f"MSE is below CT-PD's on joint 1: {'yes' if below[0] else 'no'}, "
        f"joint 2: {'yes' if below[1] else 'no'}.")
    return {'scenario': scenario, 'claim': claim, 'holds': bool(holds),
            'evidence': evidence}


def evaluate_claims(results):
    """Each claim of the paper's section 6 with a verdict and the numbers
    behind it.

    Parameters
    ----------
    results : dict
        As returned by :func:`run_all`.

    Returns
    -------
    list of dict
        ``{'scenario', 'claim', 'holds', 'evidence'}``.
    """
    claims = []
    s1 = results[1]
    nfn, nn = s1['nfn']['metrics']['mse'], s1['nn']['metrics']['mse']
    claims.append({
        'scenario': 1,
        'claim': 'The NFN tracks better than the one-layer NN '
                 '(lower MSE on both joints).',
        'holds': bool(all(a < b for a, b in zip(nfn, nn))),
        'evidence': f"whole-run MSE NFN {_fmt(nfn)} vs NN {_fmt(nn)} "
                    f"(paper: NFN [0.0843, 0.0274], NN [0.1526, 0.0443])."})

    s2 = results[2]
    w2 = sc._WINDOWS[2]
    ct0 = s2['ctpd_no_disturbance']['metrics']
    nf0 = s2['nfn_no_disturbance']['metrics']
    claims.append({
        'scenario': 2,
        'claim': 'Without the disturbance, CT-PD (exact model) performs '
                 'better than the NFN.',
        'holds': bool(all(a < b for a, b in zip(ct0['mse_window'],
                                                nf0['mse_window']))),
        'evidence': f"MSE over t >= {w2[0]:g} s (after the start-up "
                    f"transient): CT-PD {_fmt(ct0['mse_window'])} vs NFN "
                    f"{_fmt(nf0['mse_window'])}; whole run (start-up "
                    f"included): CT-PD {_fmt(ct0['mse'])} vs NFN "
                    f"{_fmt(nf0['mse'])}"
                    + ''.join(
                        f"; on the whole run the NFN is better on joint "
                        f"{i + 1}, because CT-PD's start-up transient "
                        f"counts there"
                        for i in range(2)
                        if nf0['mse'][i] < ct0['mse'][i]) + '.'})
    claims.append(_affected_claim(
        2, s2, s2, w2, 'With tau_d = 20, CT-PD is seriously affected while '
        'the NFN is only slightly affected.', joint2=False))
    c100 = s2['ctpd']['metrics']['mse_window']
    c400 = s2['ctpd_kp400']['metrics']['mse_window']
    nfw = s2['nfn']['metrics']['mse_window']
    claims.append({
        'scenario': 2,
        'claim': 'With tau_d = 20, Kp = 400 improves CT-PD, but the NFN '
                 'stays better.',
        'holds': bool(all(a < b for a, b in zip(c400, c100))
                      and all(a < b for a, b in zip(nfw, c400))),
        'evidence': f"MSE over t >= {w2[0]:g} s: CT-PD Kp=100 {_fmt(c100)}, "
                    f"Kp=400 {_fmt(c400)}, NFN {_fmt(nfw)}."})
    for k, what in ((3, 'Dropping the load (m2: 1 -> 0.8 kg at 5 s)'),
                    (4, 'The disturbance 10 + 5 sin(18 pi t) on 10-20 s')):
        claims.append(_affected_claim(
            k, results[k], s2, sc._WINDOWS[k],
            f'{what} seriously affects CT-PD, especially joint 2, and only '
            f'slightly the NFN.'))
    if '3-alt' in results:
        alt = _affected_claim(
            3, results['3-alt'], s2, sc._WINDOWS[3],
            'Alternative reading (tau_d = 20 of scenario 2 kept in scenario '
            '3): the load drop with the disturbance seriously affects CT-PD, '
            'especially joint 2, and only slightly the NFN.')
        own_ct = _delta(results['3-alt'], s2, 'ctpd', 'ctpd', sc._WINDOWS[3])
        own_nf = _delta(results['3-alt'], s2, 'nfn', 'nfn', sc._WINDOWS[3])
        total_ct = _delta(results['3-alt'], s2, 'ctpd',
                          'ctpd_no_disturbance', sc._WINDOWS[3])[0]
        share = [abs(a) / b if b > 0 else math.nan
                 for a, b in zip(own_ct[0], total_ct)]
        alt['evidence'] += (
            f" The load drop's own share (against scenario 2's tau_d = 20 "
            f"runs): CT-PD {_fmt(own_ct[0])}, NFN {_fmt(own_nf[0])}; "
            f"|share| / CT-PD's total rise: {_fmt(share)}"
            + (" — under this reading the disturbance, not the load drop, "
               "dominates CT-PD's error." if max(share) < 0.5 else '.'))
        alt['reading'] = 'alternative'
        claims.append(alt)
    return claims


def evaluate_checks(results):
    """Checks of our readings (not claims of the paper).

    Returns
    -------
    list of dict
        ``{'check', 'holds', 'evidence'}``; ``holds`` is None where the
        check was not exercised.
    """
    checks = []
    hop = [r['metrics']['max_abs_projection']
           for k, runs in results.items() if isinstance(k, int)
           for r in runs.values() if 'max_abs_projection' in r['metrics']]
    bound = sc.SETTINGS['nfn']['bound']
    checks.append({
        'check': f'In the paper\'s runs the hopping bound M_fi = {bound:g} '
                 f'is not reached, so they are runs of the ideal law (24).',
        'holds': bool(max(hop) < bound),
        'evidence': f"largest |Xf_i . W_il| over the NFN runs: "
                    f"{max(hop):.4g}."})
    if '1-hopping' in results:
        run = results['1-hopping']['nfn']
        b = ALTERNATIVES['1-hopping'][2]['bound']
        p = run['metrics']['max_abs_projection']
        ideal = results[1]['nfn']['metrics']
        checks.append({
            'check': f'With M_fi = {b:g} (reached) hopping keeps every '
                     f'|Xf_i . W_il| within the bound (0.1 % tolerance), and '
                     f'the NFN still tracks better than the NN.',
            'holds': bool(p <= b * 1.001 and all(
                a < c for a, c in zip(run['metrics']['mse'],
                                      results[1]['nn']['metrics']['mse']))),
            'evidence': f"largest |Xf_i . W_il|: {p:.6g}; MSE with hopping "
                        f"{_fmt(run['metrics']['mse'])} vs ideal law "
                        f"{_fmt(ideal['mse'])} and NN "
                        f"{_fmt(results[1]['nn']['metrics']['mse'])}."})
    if '1-on-reference' in results:
        r = results['1-on-reference']
        nfn, nn = r['nfn']['metrics']['mse'], r['nn']['metrics']['mse']
        checks.append({
            'check': 'Scenario 1 started on the reference (no start-up '
                     'transient): the NFN still tracks better than the NN.',
            'holds': bool(all(a < b for a, b in zip(nfn, nn))),
            'evidence': f"whole-run MSE NFN {_fmt(nfn)} vs NN {_fmt(nn)}."})
    return checks


def _horizon(results):
    """The horizon (s) of the runs in ``results``."""
    return next(iter(results[1].values()))['scenario'].T


def _results_json(results, claims, checks, seconds):
    scen, alts = {}, {}
    for k, runs in results.items():
        key = str(k)
        if not isinstance(k, int):
            alts[key] = {'description': ALTERNATIVES[key][3], 'runs': {}}
        dest = scen.setdefault(key, {}) if isinstance(k, int) else \
            alts[key]['runs']
        for c, r in runs.items():
            m = dict(r['metrics'])
            m['seconds'] = round(r['seconds'], 3)
            m['nfev'] = r['nfev']
            m['backend'] = r['backend']
            if isinstance(k, int) and k in sc.PAPER_MSE and \
                    c in sc.PAPER_MSE[k]:
                m['paper_mse'] = sc.PAPER_MSE[k][c]
            dest[c] = m
    settings = dict(sc.SETTINGS)
    settings['T'] = _horizon(results)
    settings['mse_grid'] = (f"uniform, dt = {sc.SETTINGS['dt']} s, "
                            f"0..{settings['T']} s")
    settings['versions'] = _versions()
    return {'settings': settings, 'scenarios': scen, 'alternatives': alts,
            'claims': claims, 'checks': checks,
            'total_seconds': round(seconds, 2)}


def _versions():
    import control
    import scipy
    from .. import __version__
    return {'nfblocks': __version__, 'python': platform.python_version(),
            'control': control.__version__, 'numpy': np.__version__,
            'scipy': scipy.__version__}


_FIGS = {
    'fig3': (1, ('nfn', 'nn'), 'tracking', 'Scenario 1: NFN vs one-layer NN '
             '(no disturbance, v = 0)'),
    'fig4': (2, ('nfn_no_disturbance', 'ctpd_no_disturbance'), 'tracking',
             'Scenario 2: NFN vs CT-PD without disturbance'),
    'fig5': (2, ('nfn', 'ctpd'), 'tracking',
             'Scenario 2: NFN vs CT-PD with tau_d = 20 N m'),
    'fig6': (2, ('nfn', 'ctpd'), 'errors',
             'Scenario 2: tracking errors with tau_d = 20 N m'),
    'fig7': (2, ('nfn', 'ctpd_kp400'), 'errors',
             'Scenario 2: tracking errors with tau_d = 20 N m, CT-PD Kp = 400'),
    'fig8': (3, ('nfn', 'ctpd'), 'errors',
             'Scenario 3: tracking errors, m2 from 1 to 0.8 kg at t = 5 s'),
    'fig9': (4, ('nfn', 'ctpd'), 'errors',
             'Scenario 4: tracking errors, tau_d = 10 + 5 sin(18 pi t) on '
             '10-20 s'),
}

_LABELS = {'nfn': 'NFN', 'nn': 'one-layer NN', 'ctpd': 'CT-PD (Kp = 100)',
           'ctpd_kp400': 'CT-PD (Kp = 400)',
           'nfn_no_disturbance': 'NFN', 'ctpd_no_disturbance': 'CT-PD'}


def write_figures(results, out):
    """Write fig3.png ... fig9.png (the paper's figures 3-9) into ``out``."""
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    paths = []
    for fname, (k, ctrls, kind, title) in _FIGS.items():
        resps = {_LABELS[c]: results[k][c]['response'] for c in ctrls}
        window = sc._WINDOWS[k] if k in (3, 4) else None
        if kind == 'tracking':
            fig = plot_tracking(resps, title, window=window)
        else:
            fig = plot_errors(resps, title, window=window)
        path = os.path.join(out, f'{fname}.png')
        try:
            savefig(fig, path, dpi=110)     # temporary name, then renamed
        finally:
            plt.close(fig)
        paths.append(path)
    return paths


def _report(results, claims, checks, seconds):
    T = _horizon(results)
    L = ['# nfblocks: the paper\'s section 6, reproduced', '',
         'Theodoridis, Boutalis & Christodoulou, "A new adaptive neuro-fuzzy '
         'controller for trajectory tracking of robot manipulators", IJRA '
         '26(1), 2011. Generated by `nfblocks paper`.', '',
         f'Total time: {seconds:.1f} s.', '']
    if T != sc.SETTINGS['T']:
        L += [f"**Horizon shortened to {T:g} s** (`--T`): these are not the "
              f"paper's {sc.SETTINGS['T']:g} s runs, the event windows end "
              f"at {T:g} s at the latest, and the verdicts below are those "
              f"of the short runs.", '']
    L += ['## MSE (rad^2), per joint', '',
          f'Whole run: mean of e_i(t)^2 over the uniform grid 0, 0.01, ..., '
          f'{T:g} s. Window: the same over the event window (scenario 2 and '
          '3: t >= 5 s; scenario 4: 10 <= t <= 20 s). The paper prints MSE '
          'values for scenario 1 only. Rows below the four scenarios are the '
          'extra runs: ' + '; '.join(f'`{k}`: {v[3]}'
                                    for k, v in ALTERNATIVES.items()) + '.',
          '',
          '| scenario | controller | MSE joint 1 | MSE joint 2 | paper joint '
          '1 | paper joint 2 | window MSE joint 1 | window MSE joint 2 '
          '| max abs e (after 5 s) |',
          '|---|---|---|---|---|---|---|---|---|']
    for k, runs in results.items():
        for c, r in runs.items():
            m = r['metrics']
            paper = sc.PAPER_MSE.get(k, {}).get(c) if isinstance(k, int) \
                else None
            win = m['mse_window'] or ['-', '-']
            resp = r['response']
            late = resp.time >= 5.0
            e = np.vstack([resp.outputs[resp.output_labels.index(f'e[{i}]')]
                           for i in range(2)])
            L.append(
                f"| {k} | {c} | {m['mse'][0]:.4g} | {m['mse'][1]:.4g} | "
                f"{paper[0] if paper else '-'} | "
                f"{paper[1] if paper else '-'} | "
                + ' | '.join(f'{v:.3g}' if not isinstance(v, str) else v
                             for v in win)
                + f" | {_fmt(np.abs(e[:, late]).max(axis=1))} |")
    L += ['', '## Claims', '']
    for c in claims:
        verdict = 'holds' if c['holds'] else 'does not hold'
        where = f"Scenario {c['scenario']}" if c['scenario'] else 'All runs'
        tag = ' (alternative reading)' if c.get('reading') else ''
        L.append(f"- **{where}{tag}: {c['claim']}** — *{verdict}*. "
                 f"{c['evidence']}")
    L += ['', '## Checks of our readings', '']
    for c in checks:
        verdict = {True: 'holds', False: 'does not hold',
                   None: 'not exercised'}[c['holds']]
        L.append(f"- **{c['check']}** — *{verdict}*. {c['evidence']}")
    L += ['', '## Readings used', '',
          'Beyond what the paper states (see `nfblocks.paper.scenarios` and '
          'each docstring):', '']
    doc = sc.__doc__.split('Readings (beyond the paper):')[1]
    L += [doc.strip(), '']
    L += ['Also: the plant is `ddq = M^-1 (tau - N - tau_d)` (the sign '
          'printed in the paper is a typo); the robustifying term adds '
          '`300 e` to tau (restoring sign); the NFN output-partition centres '
          'are Xf_1 = [-35, -15, 30, 75, 100], Xf_2 = [10, 20, 75, 110, 170] '
          '(the only increasing ordering of the garbled rows).', '',
          '## Why our MSE values are lower than the paper\'s', '',
          _gap_text(results), '',
          '## Figures', '']
    for fname, (_, _, _, title) in _FIGS.items():
        L.append(f'- `{fname}.png`: {title}')
    L.append('')
    return '\n'.join(L)


def _gap_text(results):
    """The paragraph comparing our scenario-1 MSE with the paper's."""
    ours = {c: results[1][c]['metrics']['mse'] for c in ('nfn', 'nn')}
    ratios = {c: [p / o for p, o in zip(sc.PAPER_MSE[1][c], ours[c])]
              for c in ours}
    text = (
        "The paper's scenario-1 MSE values are above ours by factors "
        f"{_fmt(ratios['nfn'])} (NFN, joints 1 and 2) and "
        f"{_fmt(ratios['nn'])} (NN). The paper does not state its initial "
        "state, solver or MSE grid; with q(0) = 0 our whole-run MSE of "
        "joint 2 is dominated by the start-up transient (e2(0) = 1 rad).")
    if '1-on-reference' in results:
        r = results['1-on-reference']
        holds = all(a < b for a, b in zip(r['nfn']['metrics']['mse'],
                                          r['nn']['metrics']['mse']))
        text += (
            " Started on the reference instead (no transient), the MSE are "
            f"NFN {_fmt(r['nfn']['metrics']['mse'])} and NN "
            f"{_fmt(r['nn']['metrics']['mse'])}: the ordering of the "
            f"controllers {'is the same' if holds else 'changes'}.")
    return text


def write_outputs(results, out, seconds, figures=True):
    """Write results.json, report.md and the figures into ``out``.

    Each file is written under a temporary name in ``out`` and renamed into
    place when complete, so an existing file is only ever replaced by a
    complete one (:func:`nfblocks._files.atomic_write`).
    """
    os.makedirs(out, exist_ok=True)
    claims = evaluate_claims(results)
    checks = evaluate_checks(results)
    data = _results_json(results, claims, checks, seconds)
    text = json.dumps(data, indent=2, allow_nan=False,
                      default=lambda o: o.tolist() if hasattr(o, 'tolist')
                      else str(o))
    report = _report(results, claims, checks, seconds)
    with atomic_write(os.path.join(out, 'results.json')) as f:
        f.write(text)
    with atomic_write(os.path.join(out, 'report.md')) as f:
        f.write(report)
    paths = write_figures(results, out) if figures else []
    return data, paths


def write_trajectories(results, folder):
    """Save every run's response as ``<folder>/<scenario>_<controller>.npz``
    (:func:`nfblocks.save`; :func:`nfblocks.load` reads them back).

    Returns
    -------
    list of str
        The files written.
    """
    from ..io import save
    os.makedirs(folder, exist_ok=True)
    paths = []
    for k, runs in results.items():
        for c, r in runs.items():
            path = os.path.join(folder, f'{k}_{c}.npz')
            save(r['response'], path)
            paths.append(path)
    return paths


def main(out='nfblocks-paper', progress=True, stream=None, backend='auto',
         save_trajectories=False, T=None):
    """Run the paper's scenarios and write the outputs (the CLI's job);
    with ``save_trajectories``, also every run's response into
    ``<out>/trajectories/``; ``T``: the horizon of every run (see
    :func:`run_all`).

    Every file is written under a temporary name and renamed into place;
    existing files in ``out`` are replaced (the command ``nfblocks paper``
    checks ``out`` beforehand: :func:`nfblocks._files.check_output_folder`).
    """
    stream = stream or _sys.stderr
    t0 = _time.perf_counter()
    results = run_all(progress=progress, stream=stream, backend=backend, T=T)
    seconds = _time.perf_counter() - t0
    if progress:
        print(f'writing results.json, report.md and {len(_FIGS)} figures '
              f'into {out}', file=stream, flush=True)
    data, paths = write_outputs(results, out, seconds)
    if save_trajectories:
        saved = write_trajectories(results, os.path.join(out, 'trajectories'))
        print(f'wrote {len(saved)} trajectories into '
              f'{os.path.join(out, "trajectories")}', file=stream)
    total = _time.perf_counter() - t0
    print(f'wrote {os.path.join(out, "results.json")}, '
          f'{os.path.join(out, "report.md")} and {len(paths)} figures',
          file=stream)
    for c in data['claims']:
        mark = 'holds' if c['holds'] else 'DOES NOT HOLD'
        print(f"  scenario {c['scenario']}: {mark}: {c['claim']}",
              file=stream)
    for c in data['checks']:
        mark = {True: 'holds', False: 'DOES NOT HOLD',
                None: 'not exercised'}[c['holds']]
        print(f"  check: {mark}: {c['check']}", file=stream)
    print(f'total time {total:.1f} s', file=stream)
    return data
