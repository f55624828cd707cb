"""The verdicts of ``nfblocks paper``: each claim of the paper's section 6
(:func:`evaluate_claims`) and each check of our readings
(:func:`evaluate_checks`) judged on the runs of :func:`run_all`, with the
numbers behind it; re-exported by :mod:`nfblocks.paper.report`, where they
are documented.

A claim or check whose runs were all made is :data:`JUDGED`; one that needs
a run that was not made (a subset of the scenarios run) is
:data:`NOT_RUN`, its evidence naming the missing run.
"""

from __future__ import annotations

import math

from . import scenarios as sc
from ._report_runs import ALTERNATIVES, _scenarios_run

#: The ``status`` of a claim or check whose runs were all made (its
#: ``holds`` is then True or False), and of one that needs a run that was
#: not made (``holds`` is None): ``run_all(scenarios=...)`` and ``nfblocks
#: paper --scenarios`` run a subset of the scenarios.
JUDGED, NOT_RUN = 'judged', 'not run'


def _window_mse(run, window):
    return sc.metrics(run['response'], window,
                      run['scenario'].reading)['mse_window']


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
