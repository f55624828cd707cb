"""The figures and animations of ``nfblocks paper``: :func:`write_figures`
(the paper's figures 3-9, and the torques of scenario 4 and the NFN weights
of scenario 1 beside them, drawn with :mod:`nfblocks.plotting`) and
:func:`write_animations` (the arm in motion in each NFN run, as
:data:`ANIMATION` says); re-exported by :mod:`nfblocks.paper.report`,
where they are documented.

:data:`_FIGS` lists the figures (scenario, runs, kind, title), and
:func:`_figures_of` / :func:`_animations_of` those that the runs of a
``results`` dict allow.
"""

from __future__ import annotations

import os

from . import scenarios as sc
from .._files import savefig
from ..plotting import (plot_errors, plot_torques, plot_tracking,
                        plot_weight_norms)
from ._report_runs import _scenarios_run

#: How :func:`write_animations` draws the NFN run of each scenario
#: (``anim_scenario<k>.gif``): ``fps`` frames per second of playback, at
#: ``speed`` times real time (a frame every ``speed / fps`` = 0.3
#: simulated seconds: 101 frames for a 30 s run), the tip's last
#: ``trail`` seconds drawn, ``dpi`` for a GIF of 345 x 345 pixels.
ANIMATION = {'fps': 10.0, 'speed': 3.0, 'trail': 2.0, 'dpi': 72}


#: The figures of :func:`write_figures`: file name (without ``.png``) ->
#: (scenario, controllers, kind, title).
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
