"""Reproduce the paper's section 6: every run of its four scenarios, its figures 3–9,
the MSE tables and a verdict on each claim (``nfblocks paper``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys as _sys
import time as _time

import numpy as np

from . import scenarios as sc
from .._files import atomic_write, savefig
from ..plotting import (plot_errors, plot_torques, plot_tracking,
                        plot_weight_norms)

__all__ = ['run_all', 'evaluate_claims', 'evaluate_checks', 'write_outputs',
           'write_figures', 'write_animations', 'check_scenarios',
           'check_horizon', 'main']

#: The ``status`` of a claim or check whose runs were all made (its
#: ``holds`` is then True or False), and of one that needs a run that was
#: not made (``holds`` is None): ``run_all(scenarios=...)`` and ``nfblocks
#: paper --scenarios`` run a subset of the scenarios.
JUDGED, NOT_RUN = 'judged', 'not run'

#: How :func:`write_animations` draws the NFN run of each scenario
#: (``anim_scenario<k>.gif``): ``fps`` frames per second of playback, at
#: ``speed`` times real time (a frame every ``speed / fps`` = 0.3
#: simulated seconds: 101 frames for a 30 s run), the tip's last
#: ``trail`` seconds drawn, ``dpi`` for a GIF of 345 x 345 pixels.
ANIMATION = {'fps': 10.0, 'speed': 3.0, 'trail': 2.0, 'dpi': 72}


def _window_mse(run, window):
    return sc.metrics(run['response'], window,
                      run['scenario'].reading)['mse_window']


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


#: What each scenario's event window starts with (the window starts are
#: those of ``scenarios._WINDOWS``).
_EVENTS = {2: "window MSE (after the start-up transient) starts at",
           3: "load drop is at", 4: "disturbance starts at"}


def check_scenarios(scenarios):
    """The scenarios to run, in order, as a tuple (None: all four).

    Parameters
    ----------
    scenarios : int, sequence of int or None
        Numbers among 1, 2, 3, 4 (section 6.1-6.4), each at most once.

    Returns
    -------
    tuple of int

    Raises
    ------
    TypeError
        Not scenario numbers.
    ValueError
        An unknown number, one given twice, or none.

    Examples
    --------
    >>> check_scenarios(None), check_scenarios([3, 1]), check_scenarios(2)
    ((1, 2, 3, 4), (1, 3), (2,))
    >>> check_scenarios([1, 1])
    Traceback (most recent call last):
    ...
    ValueError: scenarios: scenario 1 is given more than once
    """
    known = tuple(sc.CONTROLLERS)
    if scenarios is None:
        return known
    if isinstance(scenarios, (int, np.integer)) and \
            not isinstance(scenarios, (bool, np.bool_)):
        scenarios = (scenarios,)
    if isinstance(scenarios, (str, bytes)) or not hasattr(scenarios,
                                                          '__iter__'):
        raise TypeError(f"scenarios must be scenario numbers (some of "
                        f"{', '.join(map(str, known))}), got {scenarios!r}")
    chosen = list(scenarios)
    for k in chosen:
        if isinstance(k, (bool, np.bool_)) or not isinstance(
                k, (int, np.integer)):
            raise TypeError(f"scenarios must be scenario numbers (some of "
                            f"{', '.join(map(str, known))}), got {k!r}")
    if not chosen:
        raise ValueError("scenarios must name at least one scenario")
    for k in chosen:
        if k not in sc.CONTROLLERS:
            raise ValueError(f"scenarios: there is no scenario {k}; the "
                             f"paper's are {', '.join(map(str, known))}")
        if chosen.count(k) > 1:
            raise ValueError(f"scenarios: scenario {k} is given more than "
                             f"once")
    return tuple(sorted(int(k) for k in chosen))


def check_horizon(T, scenarios=None):
    """``T`` (None: the paper's horizon) as a float, refused unless it is
    past the start of the event window of every chosen scenario, so that
    each claim has its event to judge: with all four, past 10 s (scenario
    4's disturbance starts at 10 s); with 2 or 3, past 5 s; with scenario
    1 alone (no event), any ``T`` of at least one step of the output grid
    (``SETTINGS['dt']`` = 0.01 s).

    Parameters
    ----------
    T : float or None
    scenarios : int, sequence of int or None, optional
        As for :func:`check_scenarios` (default all four).

    Examples
    --------
    >>> check_horizon(11), check_horizon(2, [1]), check_horizon(None)
    (11.0, 2.0, None)
    >>> check_horizon(4, [1, 3])
    Traceback (most recent call last):
    ...
    ValueError: T must be > 5 s (scenario 3's load drop is at 5 s), got 4
    """
    chosen = check_scenarios(scenarios)
    if T is None:
        return None
    try:
        T = float(T)
    except (TypeError, ValueError):
        raise TypeError(f"T must be a number of seconds, got {T!r}") from None
    starts = [(sc._WINDOWS[k][0], k) for k in chosen
              if sc._WINDOWS[k] is not None]
    if starts:
        start, k = max(starts)
        if not (math.isfinite(T) and T > start):
            raise ValueError(f"T must be > {start:g} s (scenario {k}'s "
                             f"{_EVENTS[k]} {start:g} s), got {T:g}")
    elif not (math.isfinite(T) and T >= sc.SETTINGS['dt']):
        raise ValueError(f"T must be >= {sc.SETTINGS['dt']:g} s (one step "
                         f"of the output grid), got {T:g}")
    return T


def run_all(progress=True, stream=None, alternatives=True, backend='auto',
            T=None, scenarios=None, reading=None):
    """Run every controller of the chosen scenarios, and the extra runs of
    :data:`ALTERNATIVES` made with them.

    Parameters
    ----------
    progress : bool, optional
        Print progress to ``stream`` (default stderr).
    stream : file object, optional
    alternatives : bool, optional
        Also the runs of :data:`ALTERNATIVES` whose scenario is chosen
        (default True).
    backend : str, optional
        As for :func:`nfblocks.paper.scenarios.run`.
    T : float, optional
        Horizon of every run (default the paper's, 30 s).  Must be past
        the start of the chosen scenarios' event windows
        (:func:`check_horizon`: above 10 s with scenario 4, above 5 s with
        2 or 3, at least 0.01 s with scenario 1 alone); shorter runs are
        quicker, but they are not the paper's.
    scenarios : int or sequence of int, optional
        The scenarios to run (default all four, 1-4; :func:`check_scenarios`).
        The claims and checks that need a run of another scenario are then
        reported as not run (:data:`NOT_RUN`).
    reading : nfblocks.paper.scenarios.Reading, optional
        The unstated settings every run uses (default ours); the
        ``1-on-reference`` run takes its solver and measure with the
        reference's initial state.

    Returns
    -------
    dict
        ``{scenario: {controller: run}}`` as :func:`nfblocks.paper.scenarios.run`
        returns, for each chosen scenario, plus one entry per key of
        :data:`ALTERNATIVES` whose scenario is chosen.
    """
    stream = stream or _sys.stderr
    chosen = check_scenarios(scenarios)
    T = check_horizon(T, chosen)
    out = {}
    for k in chosen:
        if progress:
            print(f'scenario {k}: {sc._DESCRIPTIONS[k]}', file=stream)
        out[k] = sc.run(k, progress=progress, backend=backend, T=T,
                        reading=reading)
    if alternatives:
        for key, (k, ctrls, kw, text) in ALTERNATIVES.items():
            if k not in chosen:
                continue
            if progress:
                print(f'{key}: {text}', file=stream)
            kw = dict(kw)
            if reading is not None and kw.pop('start_on_reference', False):
                kw['reading'] = dataclasses.replace(
                    reading, initial_state=(0.0, 1.0, 1.0, 0.0))
            elif reading is not None:
                kw['reading'] = reading
            out[key] = sc.run(k, ctrls, progress=progress, backend=backend,
                              T=T, **kw)
    return out


def _scenarios_run(results):
    """The scenario numbers in ``results``, in order."""
    return sorted(k for k in results if isinstance(k, int))


def _needs(results, needs, notes=None):
    """None when every run of ``needs`` (scenario numbers, keys of
    :data:`ALTERNATIVES`) is in ``results``, else the evidence text of a
    claim or check that was not run."""
    missing = [k for k in needs if k not in results]
    if not missing:
        return None
    notes = notes or {}
    what = [(f'scenario {k}' if isinstance(k, int) else
             f'the extra run `{k}` (made with scenario '
             f'{ALTERNATIVES[k][0]})') + notes.get(k, '') for k in missing]
    run = _scenarios_run(results)
    return (f"It needs {' and '.join(what)}; the scenarios run were "
            f"{', '.join(map(str, run)) or 'none'}.")


def _not_run(entry, evidence):
    entry.update(holds=None, status=NOT_RUN, evidence=evidence)
    return entry


#: The reference of the event claims of scenarios 3 and 4.
_REFERENCE = {2: " (its undisturbed runs are the event-free reference)"}


def _fmt(values):
    return '[' + ', '.join(f'{v:.3g}' for v in values) + ']'


def _delta(runs, ref_runs, ctrl, ref_ctrl, window):
    """Window-MSE increase of a run over its event-free reference."""
    with_ = runs[ctrl]['metrics']['mse_window'] if window is None else \
        _window_mse(runs[ctrl], window)
    without = _window_mse(ref_runs[ref_ctrl], window)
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
            'status': JUDGED, 'evidence': evidence}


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
        ``{'scenario', 'claim', 'holds', 'status', 'evidence'}`` (and
        ``'reading': 'alternative'`` for the alternative reading of
        scenario 3), every claim, in the same order whichever scenarios
        were run.  ``status`` is :data:`JUDGED` (``holds`` True or False)
        or, for a claim that needs a run not in ``results``,
        :data:`NOT_RUN` (``holds`` None, the evidence says which run).
    """
    claims = []
    text = ('The NFN tracks better than the one-layer NN '
            '(lower MSE on both joints).')
    entry = {'scenario': 1, 'claim': text}
    missing = _needs(results, [1])
    if missing:
        claims.append(_not_run(entry, missing))
    else:
        s1 = results[1]
        nfn, nn = s1['nfn']['metrics']['mse'], s1['nn']['metrics']['mse']
        entry.update(
            holds=bool(all(a < b for a, b in zip(nfn, nn))), status=JUDGED,
            evidence=f"whole-run MSE NFN {_fmt(nfn)} vs NN {_fmt(nn)} "
                     f"(paper: NFN [0.0843, 0.0274], NN [0.1526, 0.0443]).")
        claims.append(entry)

    texts2 = ('Without the disturbance, CT-PD (exact model) performs '
              'better than the NFN.',
              'With tau_d = 20, CT-PD is seriously affected while the NFN '
              'is only slightly affected.',
              'With tau_d = 20, Kp = 400 improves CT-PD, but the NFN stays '
              'better.')
    missing = _needs(results, [2])
    if missing:
        claims += [_not_run({'scenario': 2, 'claim': t}, missing)
                   for t in texts2]
    else:
        s2 = results[2]
        w2 = sc._WINDOWS[2]
        ct0 = s2['ctpd_no_disturbance']['metrics']
        nf0 = s2['nfn_no_disturbance']['metrics']
        claims.append({
            'scenario': 2, 'claim': texts2[0],
            'holds': bool(all(a < b for a, b in zip(ct0['mse_window'],
                                                    nf0['mse_window']))),
            'status': JUDGED,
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
        claims.append(_affected_claim(2, s2, s2, w2, texts2[1],
                                      joint2=False))
        c100 = s2['ctpd']['metrics']['mse_window']
        c400 = s2['ctpd_kp400']['metrics']['mse_window']
        nfw = s2['nfn']['metrics']['mse_window']
        claims.append({
            'scenario': 2, 'claim': texts2[2],
            'holds': bool(all(a < b for a, b in zip(c400, c100))
                          and all(a < b for a, b in zip(nfw, c400))),
            'status': JUDGED,
            'evidence': f"MSE over t >= {w2[0]:g} s: CT-PD Kp=100 "
                        f"{_fmt(c100)}, Kp=400 {_fmt(c400)}, NFN "
                        f"{_fmt(nfw)}."})
    for k, what in ((3, 'Dropping the load (m2: 1 -> 0.8 kg at 5 s)'),
                    (4, 'The disturbance 10 + 5 sin(18 pi t) on 10-20 s')):
        text = (f'{what} seriously affects CT-PD, especially joint 2, and '
                f'only slightly the NFN.')
        missing = _needs(results, [k, 2], _REFERENCE)
        claims.append(
            _not_run({'scenario': k, 'claim': text}, missing) if missing
            else _affected_claim(k, results[k], results[2], sc._WINDOWS[k],
                                 text))
    text = ('Alternative reading (tau_d = 20 of scenario 2 kept in scenario '
            '3): the load drop with the disturbance seriously affects CT-PD, '
            'especially joint 2, and only slightly the NFN.')
    missing = _needs(results, ['3-alt', 2], {
        2: " (its runs with and without tau_d = 20 are the reference)"})
    if missing:
        alt = _not_run({'scenario': 3, 'claim': text}, missing)
    else:
        s2, w3 = results[2], sc._WINDOWS[3]
        alt = _affected_claim(3, results['3-alt'], s2, w3, text)
        own_ct = _delta(results['3-alt'], s2, 'ctpd', 'ctpd', w3)
        own_nf = _delta(results['3-alt'], s2, 'nfn', 'nfn', w3)
        total_ct = _delta(results['3-alt'], s2, 'ctpd',
                          'ctpd_no_disturbance', w3)[0]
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

    Parameters
    ----------
    results : dict
        As returned by :func:`run_all`.

    Returns
    -------
    list of dict
        ``{'check', 'holds', 'status', 'evidence'}``, every check, in the
        same order whichever scenarios were run; ``status`` is
        :data:`JUDGED` (``holds`` True or False) or :data:`NOT_RUN`
        (``holds`` None: a run it needs is not in ``results``).
    """
    checks = []
    nfn_runs = [(k, r['metrics']['max_abs_projection'])
                for k, runs in results.items() if isinstance(k, int)
                for r in runs.values() if 'max_abs_projection' in
                r['metrics']]
    bound = sc.SETTINGS['nfn']['bound']
    entry = {'check': f'In the paper\'s runs the hopping bound M_fi = '
                      f'{bound:g} is not reached, so they are runs of the '
                      f'ideal law (24).'}
    if not nfn_runs:
        checks.append(_not_run(entry, 'It needs an NFN run of a '
                                      'scenario; none was made.'))
    else:
        hop = [p for _, p in nfn_runs]
        run = sorted({k for k, _ in nfn_runs})
        scope = '' if run == list(sc.CONTROLLERS) else \
            f" of scenario{'s' if len(run) > 1 else ''} " \
            f"{', '.join(map(str, run))} (the scenarios run)"
        entry.update(holds=bool(max(hop) < bound), status=JUDGED,
                     evidence=f"largest |Xf_i . W_il| over the NFN "
                              f"runs{scope}: {max(hop):.4g}.")
        checks.append(entry)
    b = ALTERNATIVES['1-hopping'][2]['bound']
    entry = {'check': f'With M_fi = {b:g} (reached) hopping keeps every '
                      f'|Xf_i . W_il| within the bound (0.1 % tolerance), '
                      f'and the NFN still tracks better than the NN.'}
    missing = _needs(results, ['1-hopping', 1])
    if missing:
        checks.append(_not_run(entry, missing))
    else:
        run = results['1-hopping']['nfn']
        p = run['metrics']['max_abs_projection']
        ideal = results[1]['nfn']['metrics']
        entry.update(
            holds=bool(p <= b * 1.001 and all(
                a < c for a, c in zip(run['metrics']['mse'],
                                      results[1]['nn']['metrics']['mse']))),
            status=JUDGED,
            evidence=f"largest |Xf_i . W_il|: {p:.6g}; MSE with hopping "
                     f"{_fmt(run['metrics']['mse'])} vs ideal law "
                     f"{_fmt(ideal['mse'])} and NN "
                     f"{_fmt(results[1]['nn']['metrics']['mse'])}.")
        checks.append(entry)
    entry = {'check': 'Scenario 1 started on the reference (no start-up '
                      'transient): the NFN still tracks better than the NN.'}
    missing = _needs(results, ['1-on-reference'])
    if missing:
        checks.append(_not_run(entry, missing))
    else:
        r = results['1-on-reference']
        nfn, nn = r['nfn']['metrics']['mse'], r['nn']['metrics']['mse']
        entry.update(holds=bool(all(a < b for a, b in zip(nfn, nn))),
                     status=JUDGED,
                     evidence=f"whole-run MSE NFN {_fmt(nfn)} vs NN "
                              f"{_fmt(nn)}.")
        checks.append(entry)
    return checks


def _horizon(results):
    """The horizon (s) of the runs in ``results``."""
    return next(iter(next(iter(results.values())).values()))['scenario'].T


def _reading(results):
    """The reading of the paper's runs in ``results``."""
    k = min(k for k in results if isinstance(k, int))
    return next(iter(results[k].values()))['scenario'].reading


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
    settings['reading'] = _reading(results).to_dict()
    settings['versions'] = _versions()
    return {'settings': settings, 'scenarios_run': _scenarios_run(results),
            'scenarios': scen, 'alternatives': alts,
            'claims': claims, 'checks': checks,
            'total_seconds': round(seconds, 2)}


def _versions():
    import control
    import scipy
    from .._version import __version__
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
    # beside the paper's figures: what the controllers apply, and what the
    # adaptation does
    'torques4': (4, ('nfn', 'ctpd'), 'torques',
                 'Scenario 4: applied torques, tau_d = 10 + 5 sin(18 pi t) '
                 'on 10-20 s'),
    'weights1': (1, ('nfn',), 'weights',
                 'Scenario 1: NFN weights |Xf_i . W_il| against the hopping '
                 'bound M_fi (eq. 31), and ||W_i||'),
}

_LABELS = {'nfn': 'NFN', 'nn': 'one-layer NN', 'ctpd': 'CT-PD (Kp = 100)',
           'ctpd_kp400': 'CT-PD (Kp = 400)',
           'nfn_no_disturbance': 'NFN', 'ctpd_no_disturbance': 'CT-PD'}


#: The legend entries of the event windows shaded in figures 8 and 9.
_WINDOW_LABELS = {3: 'm2 = 0.8 kg (load dropped at 5 s)',
                  4: 'tau_d = 10 + 5 sin(18 pi t)'}


def _figures_of(results):
    """The names of :data:`_FIGS` whose runs are all in ``results``."""
    return [name for name, (k, ctrls, _, _) in _FIGS.items()
            if k in results and all(c in results[k] for c in ctrls)]


def write_figures(results, out):
    """Write the paper's figures 3-9 (fig3.png ... fig9.png) and two
    beside them (torques4.png: the torques of scenario 4; weights1.png: the
    NFN weights of scenario 1 against the hopping bound) into ``out``:
    those whose runs are in ``results`` (all nine after a run of every
    scenario; fig3 and weights1 are scenario 1's, fig4-fig7 scenario 2's,
    fig8 scenario 3's, fig9 and torques4 scenario 4's).

    Returns
    -------
    list of str
        The files written.
    """
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    paths = []
    for fname in _figures_of(results):
        k, ctrls, kind, title = _FIGS[fname]
        resps = {_LABELS[c]: results[k][c]['response'] for c in ctrls}
        window = sc._WINDOWS[k] if k in _WINDOW_LABELS else None
        label = _WINDOW_LABELS.get(k)
        if kind == 'tracking':
            fig = plot_tracking(resps, title, window=window,
                                window_label=label)
        elif kind == 'errors':
            fig = plot_errors(resps, title, window=window,
                              window_label=label)
        elif kind == 'torques':
            fig = plot_torques(resps, title, window=window,
                               window_label=label)
        else:                       # the NFN's weights, from its own block
            run = results[k][ctrls[0]]
            fig = plot_weight_norms(run['response'], 'nfn',
                                    system=run['scenario'].system,
                                    title=title)
        path = os.path.join(out, f'{fname}.png')
        try:
            savefig(fig, path, dpi=110)     # temporary name, then renamed
        finally:
            plt.close(fig)
        paths.append(path)
    return paths


def _animations_of(results):
    """``{file name: scenario}`` of :func:`write_animations`."""
    return {f'anim_scenario{k}.gif': k for k in _scenarios_run(results)
            if 'nfn' in results[k]}


def write_animations(results, out, fps=None, speed=None, dpi=None):
    """Write ``anim_scenario<k>.gif`` into ``out``: the arm in motion
    (:func:`nfblocks._animation.animate_arm`) in the NFN run of each
    scenario in ``results``.

    Parameters
    ----------
    results : dict
        As returned by :func:`run_all`.
    out : str
        The folder.
    fps, speed, dpi : float, optional
        As for :func:`~nfblocks._animation.animate_arm`; default those of
        :data:`ANIMATION` (10 frames per second at 3 times real time: 101
        frames for a 30 s run; 72 dpi).

    Returns
    -------
    list of str
        The files written (each under a temporary name, renamed into
        place when complete).
    """
    from .._animation import animate_arm
    from ..blocks.plant import plant_model
    fps = ANIMATION['fps'] if fps is None else fps
    speed = ANIMATION['speed'] if speed is None else speed
    dpi = ANIMATION['dpi'] if dpi is None else dpi
    paths = []
    for name, k in _animations_of(results).items():
        run = results[k]['nfn']
        plant = next(b for b in run['scenario'].system.syslist
                     if b.name == 'plant')
        path = os.path.join(out, name)
        animate_arm(run['response'], plant_model(plant)(0.0), path=path,
                    fps=fps, speed=speed, dpi=dpi, trail=ANIMATION['trail'],
                    title=f'Scenario {k}, NFN: {_ANIM_TITLES[k]}')
        paths.append(path)
    return paths


#: The second part of each animation's title.
_ANIM_TITLES = {1: 'no disturbance', 2: 'tau_d = 20 N m',
                3: 'm2: 1 -> 0.8 kg at 5 s',
                4: 'tau_d = 10 + 5 sin(18 pi t), 10-20 s'}


def _verdict(entry):
    """The verdict word of a claim or check."""
    if entry.get('status') == NOT_RUN:
        return 'not run'
    return {True: 'holds', False: 'does not hold',
            None: 'not exercised'}[entry['holds']]


def _report(results, claims, checks, seconds, animations=()):
    T = _horizon(results)
    run = _scenarios_run(results)
    alts = [k for k in ALTERNATIVES if k in results]
    L = ['# nfblocks: the paper\'s section 6, reproduced', '',
         'Theodoridis, Boutalis & Christodoulou, "A new adaptive neuro-fuzzy '
         'controller for trajectory tracking of robot manipulators", IJRA '
         '26(1), 2011. Generated by `nfblocks paper`.', '',
         f'Total time: {seconds:.1f} s.', '']
    if run == list(sc.CONTROLLERS):
        L += [f"Scenarios run: all four ({', '.join(map(str, run))}).", '']
    else:
        L += [f"**Scenarios run: {', '.join(map(str, run))}** "
              f"(`--scenarios`; the paper has "
              f"{', '.join(map(str, sc.CONTROLLERS))}): the tables and "
              f"figures below hold only their runs, and the claims and "
              f"checks that need a run of another scenario are *not run*.",
              '']
    if T != sc.SETTINGS['T']:
        L += [f"**Horizon shortened to {T:g} s** (`--T`): these are not the "
              f"paper's {sc.SETTINGS['T']:g} s runs, the event windows end "
              f"at {T:g} s at the latest, and the verdicts below are those "
              f"of the short runs.", '']
    reading = _reading(results)
    if not reading.is_default():
        L += [f"**Reading of the unstated settings: not ours.** Every run "
              f"uses {reading.describe()} (`--setting`). The MSE columns "
              f"below are measured that way (the window columns over the "
              f"event windows, with the same signal and sampling); our "
              f"documented reading (the arm at rest at zero, RK45 at rtol "
              f"1e-7, e over the whole run on the 0.01-s grid) is the "
              f"default of `nfblocks paper`.", '']
    L += ['## MSE (rad^2), per joint', '',
          f'Whole run: mean of e_i(t)^2 over the uniform grid 0, 0.01, ..., '
          f'{T:g} s. Window: the same over the event window (scenario 2 and '
          '3: t >= 5 s; scenario 4: 10 <= t <= 20 s). The paper prints MSE '
          'values for scenario 1 only.'
          + (' Rows below the scenarios are the extra runs: '
             + '; '.join(f'`{k}`: {ALTERNATIVES[k][3]}' for k in alts) + '.'
             if alts else ''),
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
            late_e = _fmt(np.abs(e[:, late]).max(axis=1)) if late.any() \
                else '-'
            L.append(
                f"| {k} | {c} | {m['mse'][0]:.4g} | {m['mse'][1]:.4g} | "
                f"{paper[0] if paper else '-'} | "
                f"{paper[1] if paper else '-'} | "
                + ' | '.join(f'{v:.3g}' if not isinstance(v, str) else v
                             for v in win)
                + f" | {late_e} |")
    L += ['', '## Claims', '',
          'Each claim and check is *holds* or *does not hold* (results.json: '
          '`"status": "judged"`, `"holds"` true or false), or *not run* '
          'when a run it needs was not made, its scenario not being among '
          'those run (results.json: `"status": "not run"`, `"holds": '
          'null`; the evidence names the missing run).', '']
    for c in claims:
        where = f"Scenario {c['scenario']}" if c['scenario'] else 'All runs'
        tag = ' (alternative reading)' if c.get('reading') else ''
        L.append(f"- **{where}{tag}: {c['claim']}** — *{_verdict(c)}*. "
                 f"{c['evidence']}")
    L += ['', '## Checks of our readings', '']
    for c in checks:
        L.append(f"- **{c['check']}** — *{_verdict(c)}*. {c['evidence']}")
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
          _gap_text(results), '']
    if animations:
        L += ['## Animations', '',
              f"The arm in motion in each NFN run (`--animate`): "
              f"{ANIMATION['fps']:g} frames per second at "
              f"{ANIMATION['speed']:g} times real time (a frame every "
              f"{ANIMATION['speed'] / ANIMATION['fps']:g} simulated "
              f"seconds), the desired tip path faint, the tip's last "
              f"{ANIMATION['trail']:g} s as a trail. Joint angles are "
              f"relative, the first from the horizontal; gravity points "
              f"down the plot's y axis.", '']
        L += [f"- `{name}`: scenario {k}, NFN ({sc._DESCRIPTIONS[k]})"
              for name, k in _animations_of(results).items()
              if name in animations]
        L.append('')
    L += ['## Figures', '']
    for fname in _figures_of(results):
        L.append(f'- `{fname}.png`: {_FIGS[fname][3]}')
    if not _figures_of(results):
        L.append('None: the paper\'s figures need runs that were not made.')
    L.append('')
    return '\n'.join(L)


def _gap_text(results):
    """The paragraph comparing our scenario-1 MSE with the paper's."""
    if 1 not in results:
        return ("Scenario 1 was not run, and its MSE values are the only "
                "ones the paper prints: nothing to compare.")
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


def write_outputs(results, out, seconds, figures=True, animate=False):
    """Write results.json, report.md, the figures (and, with ``animate``,
    the animations) into ``out``.

    Parameters
    ----------
    results : dict
        As returned by :func:`run_all` (any subset of the scenarios).
    out : str
        The folder (created if missing).
    seconds : float
        The computing time, for the report.
    figures : bool, optional
        Write the figures of the scenarios in ``results``
        (:func:`write_figures`; default True).
    animate : bool, optional
        Also ``anim_scenario<k>.gif`` for each scenario in ``results``
        (:func:`write_animations`; default False).

    Returns
    -------
    (dict, list of str)
        The content of results.json, and the figures and animations
        written.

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
    report = _report(results, claims, checks, seconds,
                     list(_animations_of(results)) if animate else ())
    with atomic_write(os.path.join(out, 'results.json')) as f:
        f.write(text)
    with atomic_write(os.path.join(out, 'report.md')) as f:
        f.write(report)
    paths = write_figures(results, out) if figures else []
    if animate:
        paths += write_animations(results, out)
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


def _count(n, word):
    return f"{n} {word}{'' if n == 1 else 's'}"


def main(out='nfblocks-paper', progress=True, stream=None, backend='auto',
         save_trajectories=False, T=None, scenarios=None, animate=False,
         reading=None):
    """Run the paper's scenarios and write the outputs (the CLI's job).

    Parameters
    ----------
    out : str, optional
        The output folder.
    progress : bool, optional
        Print progress to ``stream`` (default stderr).
    stream : file object, optional
    backend : str, optional
        As for :func:`run_all`.
    save_trajectories : bool, optional
        Also every run's response into ``<out>/trajectories/``
        (:func:`write_trajectories`).
    T : float, optional
        The horizon of every run (see :func:`run_all`).
    scenarios : int or sequence of int, optional
        The scenarios to run (default all four; see :func:`run_all`):
        only their figures are written, and the claims and checks that
        need another scenario's runs are reported as not run.
    animate : bool, optional
        Also ``anim_scenario<k>.gif``, the NFN run of each scenario run
        (:func:`write_animations`).
    reading : nfblocks.paper.scenarios.Reading, optional
        The unstated settings of every run (default ours; see
        :func:`run_all`); results.json and report.md say which was used.

    Returns
    -------
    dict
        The content of results.json.

    Every file is written under a temporary name and renamed into place;
    existing files in ``out`` are replaced (the command ``nfblocks paper``
    checks ``out`` beforehand: :func:`nfblocks._files.check_output_folder`).
    """
    stream = stream or _sys.stderr
    t0 = _time.perf_counter()
    results = run_all(progress=progress, stream=stream, backend=backend, T=T,
                      scenarios=scenarios, reading=reading)
    seconds = _time.perf_counter() - t0
    nfig, nanim = len(_figures_of(results)), len(_animations_of(results))
    if progress:
        print(f'writing results.json, report.md and {_count(nfig, "figure")}'
              + (f' (then {_count(nanim, "animation")}: '
                 f'{ANIMATION["fps"]:g} frames per second, '
                 f'{ANIMATION["speed"]:g}x real time)' if animate else '')
              + f' into {out}', file=stream, flush=True)
    data, paths = write_outputs(results, out, seconds, animate=animate)
    if save_trajectories:
        saved = write_trajectories(results, os.path.join(out, 'trajectories'))
        print(f'wrote {len(saved)} trajectories into '
              f'{os.path.join(out, "trajectories")}', file=stream)
    total = _time.perf_counter() - t0
    figs = sum(1 for p in paths if p.endswith('.png'))
    print(f'wrote {os.path.join(out, "results.json")}, '
          f'{os.path.join(out, "report.md")}'
          + (f', {_count(figs, "figure")} and '
             f'{_count(len(paths) - figs, "animation")}' if animate
             else f' and {_count(figs, "figure")}'), file=stream)
    for c in data['claims']:
        mark = {'holds': 'holds', 'does not hold': 'DOES NOT HOLD',
                'not run': 'not run'}[_verdict(c)]
        print(f"  scenario {c['scenario']}: {mark}: {c['claim']}",
              file=stream)
    for c in data['checks']:
        mark = {'holds': 'holds', 'does not hold': 'DOES NOT HOLD',
                'not run': 'not run',
                'not exercised': 'not exercised'}[_verdict(c)]
        print(f"  check: {mark}: {c['check']}", file=stream)
    print(f'total time {total:.1f} s', file=stream)
    return data
