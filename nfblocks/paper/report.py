"""Reproduce the paper's section 6: every run of its four scenarios, its figures 3–9,
the MSE tables and a verdict on each claim (``nfblocks paper``).

:func:`main` is the command's body: :func:`run_all` makes the runs,
:func:`write_outputs` judges them (:func:`evaluate_claims`,
:func:`evaluate_checks`) and writes results.json, report.md, the figures
(:func:`write_figures`) and, with ``animate``, the animations
(:func:`write_animations`).  The parts live in private modules of
:mod:`nfblocks.paper` and are imported here: the runs in
``_report_runs``, the verdicts in ``_report_claims``, the figures and
animations in ``_report_figures``, the text of report.md and results.json
in ``_report_text``.
"""

from __future__ import annotations

import json
import os
import sys as _sys
import time as _time

from . import _report_claims, _report_figures, _report_runs
from .._files import atomic_write
from ._report_claims import evaluate_checks, evaluate_claims
from ._report_figures import (ANIMATION, _animations_of, _figures_of,
                              write_animations, write_figures)
from ._report_runs import check_horizon, check_scenarios, run_all
from ._report_text import _report, _results_json, _verdict

__all__ = ['run_all', 'evaluate_claims', 'evaluate_checks', 'write_outputs',
           'write_figures', 'write_animations', 'check_scenarios',
           'check_horizon', 'main']

#: The ``status`` of a claim or check whose runs were all made (its
#: ``holds`` is then True or False), and of one that needs a run that was
#: not made (``holds`` is None).
JUDGED, NOT_RUN = _report_claims.JUDGED, _report_claims.NOT_RUN

#: Extra runs beside the paper's: key -> (scenario, controllers, build
#: keywords, description).
ALTERNATIVES = _report_runs.ALTERNATIVES

#: The figures of :func:`write_figures` (file name -> scenario, controllers,
#: kind, title).
_FIGS = _report_figures._FIGS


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
