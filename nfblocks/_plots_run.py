"""The figures of closed-loop runs: :func:`plot_tracking`,
:func:`plot_errors` and :func:`plot_torques` (re-exported by
:mod:`nfblocks.plotting`, where they are documented).

Each takes one response, a list or a dict of them, and draws one panel per
joint with a line per run (:func:`_run_panels`); the errors and torques are
zoomed past the start-up transient, with a full-scale strip beside each
panel when the zoom clips data (:func:`_zoom`, :func:`_full_scale`).
"""

from __future__ import annotations

import math

import numpy as np

from ._layout import _STRIP_GAP, _StripLocator
from ._plots_base import (STYLE, _TAGS, _figure, _finish, _pair, _run_style,
                          _runs, _shade, _trace, _window, _xlimits)

#: The zoom of :func:`plot_errors`: y-limits from the data at t >= min(
#: _FIT_TIME, T/2), widened by _MARGIN.
_FIT_TIME = 1.0
_MARGIN = 1.15


def _run_panels(runs, joints, title, base, ylabel, window, label, *,
                desired=None):
    """One panel per joint with the trace ``base[i]`` of every run (and the
    desired ``desired[i]`` of the first run)."""
    first_label, first = next(iter(runs.items()))
    for k, (lab, resp) in enumerate(runs.items()):
        need = [f'{base}[{i}]' for i in joints] + (
            [f'{desired}[{i}]' for i in joints]
            if desired is not None and k == 0 else [])
        missing = [s for s in need if s not in resp.output_labels]
        if missing:
            raise ValueError(f"run {lab!r}: the response has no output "
                             f"{missing[0]!r} (this figure needs "
                             f"{', '.join(need)}); it has "
                             f"{resp.output_labels}")
    fig, axes = _figure(len(joints), title=title)
    for ax, i, tag in zip(axes, joints, _TAGS):
        _shade(ax, window, label)
        if desired is not None:
            ax.plot(first.time, _trace(first_label, first, f'{desired}[{i}]'),
                    label='desired', **STYLE['desired'])
        for k, (lab, resp) in enumerate(runs.items()):
            ax.plot(resp.time, _trace(lab, resp, f'{base}[{i}]'),
                    label=lab, **_run_style(k))
        ax.set_title(f'({tag}) joint {i + 1}', loc='left')
        ax.set_xlabel('time (s)')
        ax.set_ylabel(ylabel.format(i + 1))
    _xlimits(axes, runs.values())
    return fig, axes


def plot_tracking(responses, title='Trajectory tracking', joints=None,
                  window=None, *, window_label=None):
    """Desired vs actual joint angles, one panel per joint.

    Parameters
    ----------
    responses : TimeResponseData, list of them, or dict of str -> them
        Runs with outputs ``q[i]`` and ``qd[i]``; the desired trajectory
        ``qd`` is drawn from the first.
    title : str, optional
        Figure title.
    joints : sequence of int, optional
        Joints to plot, 0-based (default all).
    window : (float, float), optional
        An event window (s), shaded and listed in the legend.
    window_label : str, optional
        Its legend text (default "event window").

    Returns
    -------
    matplotlib.figure.Figure
        One axes per joint; the legend lists "desired", the runs and the
        window.

    Raises
    ------
    ValueError
        A run without ``q[i]`` / ``qd[i]`` (the message lists its outputs),
        runs of different joint counts, a bad `joints` or `window`.
    TypeError
        `responses` is not a response, a list or a dict of them.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(1, 'nfn', T=0.2)
    >>> resp = s.simulate(backend='scheduled')
    >>> fig = nfb.plotting.plot_tracking({'NFN': resp}, window=(0.1, 0.2),
    ...                                  window_label='test window')
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['q1 (rad)', 'q2 (rad)']
    >>> [t.get_text() for t in fig.legends[0].get_texts()]
    ['test window', 'desired', 'NFN']
    """
    runs, joints, _ = _runs(responses, joints)
    window, label = _window(window, window_label)
    fig, _ = _run_panels(runs, joints, title, 'q', 'q{} (rad)', window,
                         label, desired='qd')
    _finish(fig)
    return fig


def plot_errors(responses, title='Tracking errors', joints=None,
                window=None, ylim=None, *, window_label=None, inset='auto'):
    """Tracking errors ``e_i = qd_i - q_i``, one panel per joint.

    By default each panel's y-limits are fitted to the data after the
    start-up transient (``t >= min(1 s, T/2)``, widened by 15 %), so that
    the transient does not flatten the rest.  When that clips data (the
    paper's runs start at rest with ``e2(0) = 1`` rad), every panel gets a
    narrow full-scale strip at its right showing the whole run, with the
    panel's zoomed range shaded and given in the strip's title; the panel
    title says that it is clipped.

    Parameters
    ----------
    responses : TimeResponseData, list of them, or dict of str -> them
        Runs with outputs ``e[i]``.
    title : str, optional
        Figure title.
    joints : sequence of int, optional
        Joints to plot, 0-based (default all).
    window : (float, float), optional
        An event window (s), shaded and listed in the legend.
    ylim : (float, float), optional
        Common y-limits (rad) instead of the fitted ones.
    window_label : str, optional
        The window's legend text (default "event window").
    inset : {'auto', True, False}, optional
        The full-scale strips: ``'auto'`` (default) when the fitted limits
        clip data (never with an explicit `ylim`), ``True`` always,
        ``False`` never (a clipped panel still says so in its title).

    Returns
    -------
    matplotlib.figure.Figure
        One axes per joint (the strips are their child axes,
        ``ax.child_axes``, titled "full scale" and the zoomed range).

    Raises
    ------
    ValueError
        A run without ``e[i]`` (the message lists its outputs), a bad
        `joints`, `window`, `ylim` or `inset`.
    TypeError
        `responses` is not a response, a list or a dict of them.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(1, 'nfn', T=0.2)
    >>> resp = s.simulate(backend='scheduled')
    >>> fig = nfb.plotting.plot_errors(resp)    # e2(0) = 1 rad is clipped
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['e1 (rad)', 'e2 (rad)']
    >>> [[c.get_title()[:10] for c in ax.child_axes] for ax in fig.axes]
    [['full scale'], ['full scale']]
    >>> fig = nfb.plotting.plot_errors(resp, ylim=(-1.5, 1.5))
    >>> [ax.child_axes for ax in fig.axes]
    [[], []]
    """
    ylim, inset = _zoom_args(ylim, inset, 'rad')
    runs, joints, _ = _runs(responses, joints)
    window, label = _window(window, window_label)
    fig, axes = _run_panels(runs, joints, title, 'e', 'e{} (rad)', window,
                            label)
    for ax in axes:
        ax.axhline(0, **STYLE['zero'])
    _zoom(axes, runs, joints, 'e', 'rad', ylim, inset, window,
          symmetric=True)
    _finish(fig)
    return fig


def _zoom_args(ylim, inset, unit):
    """Checked ``(ylim, inset)`` of :func:`plot_errors` /
    :func:`plot_torques`."""
    if not (inset == 'auto' or inset is True or inset is False):
        raise ValueError(f"inset must be 'auto', True or False, got "
                         f"{inset!r}")
    if ylim is None:
        return None, inset
    return _pair('ylim', ylim, f'(low, high) in {unit}', 'low < high'), inset


def _zoom(axes, runs, joints, base, unit, ylim, inset, window, symmetric):
    """Zoom each panel past the start-up transient and add the
    full-scale strips where that clips data.

    The fitted limits cover every run's ``base[i]`` at ``t >= min(1 s,
    T/2)``: ``+-1.15 max|y|`` when `symmetric` (errors, around zero), else
    that data's range widened by 15 % on each side.  `ylim` replaces them.
    The strips are drawn on every panel when `inset` is True, or when it
    is ``'auto'``, `ylim` is None and some panel clips data.
    """
    panels = []
    for ax, i in zip(axes, joints):
        llo = lhi = None
        lo, hi = math.inf, -math.inf
        for lab, resp in runs.items():
            y = _trace(lab, resp, f'{base}[{i}]')
            late = y[resp.time >= min(_FIT_TIME, resp.time[-1] / 2)]
            a, b = float(np.nanmin(late)), float(np.nanmax(late))
            llo = a if llo is None else min(llo, a)
            lhi = b if lhi is None else max(lhi, b)
            lo, hi = min(lo, float(np.nanmin(y))), max(hi,
                                                       float(np.nanmax(y)))
        if ylim is not None:
            zoom = ylim
        elif symmetric:
            lim = _MARGIN * max(abs(llo), abs(lhi)) + 1e-6
            zoom = (-lim, lim)
        else:
            pad = (_MARGIN - 1) * (lhi - llo) or (_MARGIN - 1) * max(
                abs(llo), abs(lhi)) or 1e-6
            zoom = (llo - pad, lhi + pad)
        ax.set_ylim(zoom)
        panels.append((ax, i, zoom, (lo, hi), lo < zoom[0] or hi > zoom[1]))
    clipped = any(p[4] for p in panels)
    strips = inset is True or (inset == 'auto' and ylim is None and clipped)
    for ax, i, zoom, (lo, hi), clip in panels:
        if clip:
            ax.set_title(ax.get_title(loc='left') + ', clipped: ' + (
                'full scale at right' if strips else
                f'data {lo:.3g} to {hi:.3g} {unit}'), loc='left')
        if strips:
            _full_scale(ax, runs, base, i, zoom, (lo, hi), window)


def _full_scale(ax, runs, base, i, zoom, span, window):
    """The full-scale strip of panel ``ax`` (joint ``i``): every run's
    ``base[i]`` over the whole run, y-range covering all of it, the
    panel's zoomed range shaded."""
    from matplotlib.ticker import MaxNLocator
    w = STYLE['inset_width']
    ins = ax.inset_axes([1.0 + _STRIP_GAP, 0.0, w, 1.0])
    ins.set_axes_locator(_StripLocator(ax, w))  # its gap set by _layout
    ins.yaxis.tick_right()                # clear of the panel's time axis
    ins.xaxis.set_major_locator(MaxNLocator(3))
    if window is not None:
        ins.axvspan(*window, **STYLE['window'])
    ins.axhspan(*zoom, color='tab:blue', alpha=0.12, lw=0)
    for k, (lab, resp) in enumerate(runs.items()):
        style = dict(_run_style(k), lw=0.9)
        ins.plot(resp.time, _trace(lab, resp, f'{base}[{i}]'), **style)
    lo, hi = span
    pad = 0.05 * (hi - lo) if hi > lo else 1e-6
    ins.set_ylim(min(lo, zoom[0]) - pad, max(hi, zoom[1]) + pad)
    ins.set_xlim(ax.get_xlim())
    ins.grid(True, **STYLE['grid'])
    ins.set_title(f'full scale\n(shaded: {zoom[0]:.3g} to {zoom[1]:.3g})')
    ins.set_xlabel('time (s)')
    return ins


def plot_torques(responses, title='Applied torques', joints=None,
                 window=None, ylim=None, *, window_label=None, inset='auto'):
    """The applied torques ``tau_i`` (eq. 18), one panel per joint.

    As in :func:`plot_errors`, each panel's y-limits are fitted to the data
    after the start-up transient (``t >= min(1 s, T/2)``: that data's
    range, widened by 15 % on each side), and when that clips the
    start-up peak (the paper's runs start with ``r(0) != 0``, so ``Kv r``
    is large at first) every panel gets a full-scale strip at its right.

    Parameters
    ----------
    responses : TimeResponseData, list of them, or dict of str -> them
        Runs with outputs ``tau[i]``.
    title : str, optional
        Figure title.
    joints : sequence of int, optional
        Joints to plot, 0-based (default all).
    window : (float, float), optional
        An event window (s), shaded and listed in the legend.
    ylim : (float, float), optional
        Common y-limits (N m) instead of the fitted ones.
    window_label : str, optional
        The window's legend text (default "event window").
    inset : {'auto', True, False}, optional
        The full-scale strips, as in :func:`plot_errors`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per joint (the strips are their child axes).

    Raises
    ------
    ValueError
        A run without ``tau[i]`` (the message names the run and lists its
        outputs), a bad `joints`, `window`, `ylim` or `inset`.
    TypeError
        `responses` is not a response, a list or a dict of them.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(1, 'nfn', T=0.2)
    >>> fig = nfb.plotting.plot_torques(s.simulate(backend='scheduled'))
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['tau1 (N m)', 'tau2 (N m)']
    """
    ylim, inset = _zoom_args(ylim, inset, 'N m')
    runs, joints, _ = _runs(responses, joints)
    window, label = _window(window, window_label)
    fig, axes = _run_panels(runs, joints, title, 'tau', 'tau{} (N m)',
                            window, label)
    _zoom(axes, runs, joints, 'tau', 'N m', ylim, inset, window,
          symmetric=False)
    _finish(fig)
    return fig
