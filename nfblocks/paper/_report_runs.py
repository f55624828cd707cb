"""The runs of ``nfblocks paper``: which scenarios and horizon
(:func:`check_scenarios`, :func:`check_horizon`), the extra runs beside the
paper's (:data:`ALTERNATIVES`) and :func:`run_all`, which makes them;
re-exported by :mod:`nfblocks.paper.report`, where they are documented.

Also what the other parts of the report read of a ``results`` dict of
:func:`run_all`: the scenarios run, the horizon and the reading of the
unstated settings.
"""

from __future__ import annotations

import dataclasses
import math
import sys as _sys

import numpy as np

from . import scenarios as sc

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


def _horizon(results):
    """The horizon (s) of the runs in ``results``."""
    return next(iter(next(iter(results.values())).values()))['scenario'].T


def _reading(results):
    """The reading of the paper's runs in ``results``."""
    k = min(k for k in results if isinstance(k, int))
    return next(iter(results[k].values()))['scenario'].reading
