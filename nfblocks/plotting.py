"""Figures of closed-loop runs: tracking, errors, torques, weights, Lyapunov.

Every function returns the matplotlib ``Figure`` (so a script can save or
tweak it), imports matplotlib only when called and works headless (the Agg
backend).

=============================  ==============================================
function                       figure
=============================  ==============================================
:func:`plot_tracking`          desired ``qd_i`` and actual ``q_i``, one panel
                               per joint
:func:`plot_errors`            tracking errors ``e_i = qd_i - q_i`` (eq. 13),
                               one panel per joint, zoomed past the start-up
                               transient, with a full-scale strip whenever the
                               zoom clips it
:func:`plot_torques`           applied torques ``tau_i`` (eq. 18), one panel
                               per joint, zoomed and with full-scale strips
                               as the errors
:func:`plot_weight_norms`      NFN: the projections ``|Xf_i . W_il|`` bounded
                               by the weight hopping of eq. (31) against
                               ``M_fi``, and ``||W_i||``; one-layer NN:
                               ``||W||`` (eq. 38)
:func:`plot_weights`           raw weight trajectories of an estimator
:func:`plot_lyapunov`          the Lyapunov function (25) and ``||r||``
                               against the bound of Theorem 2 (the function of
                               :mod:`nfblocks.analysis`, re-exported)
:func:`signal`                 one output trace of a response, by name
=============================  ==============================================

The arm itself: :func:`animate_arm` draws the arm in motion with the
desired tip path (saved as GIF, or MP4 where ffmpeg exists), and
:func:`plot_arm` one instant of it, for any :class:`nfblocks.PlanarArm`.

Runs and joints
---------------
:func:`plot_tracking`, :func:`plot_errors` and :func:`plot_torques` take a
python-control ``TimeResponseData``, a list of them or a dict ``{label:
response}`` (labels default to the responses' ``sysname``).  They read
outputs by nfblocks' signal names and find the number of joints from
whichever of ``q[i]``, ``e[i]``, ``tau[i]`` the (first) response has, in
that order, so a hand-built loop that exposes only ``e[i]`` and ``tau[i]``
plots its errors and torques; every run of one figure must have the same
number of joints.  Joints are 0-based in arguments (``joints=[1]``) and
1-based in the figures (``e2``, "joint 2"), as in the paper.

Style
-----
One style, :data:`STYLE`, for every figure: a figure width, a panel height,
font sizes, a colour and line style per run (run ``k`` gets colour
``k mod 8`` and line style ``k mod 4``), the desired trajectory as a wide
grey line, event windows shaded light grey, bounds dashed, a light grid.
Each figure has one legend, outside the axes on the right of the figure, so
no legend covers a curve; an event window (``window=(t0, t1)``) is shaded in
every panel and listed in that legend (``window_label=``, default "event
window").

The panels are placed once, when the figure is made, from the sizes of
its texts: each side of a panel gets the room of its tick labels, axis
labels and titles, a panel's full-scale strips stand clear of it, and the
legend has a column of its own.  The figures have no layout engine, so
drawing or saving one measures nothing; a figure changed afterwards (other
limits or labels) keeps its layout, which ``fig.subplots_adjust`` can
change.
"""

from __future__ import annotations

import math

import numpy as np

from ._layout import _PANELS, _STRIP_GAP, _StripLocator, _layout

__all__ = ['STYLE', 'signal', 'plot_tracking', 'plot_errors', 'plot_torques',
           'plot_weight_norms', 'plot_weights', 'plot_lyapunov',
           'animate_arm', 'plot_arm']

#: The style of every figure of this module (and of :func:`plot_lyapunov`).
STYLE = {
    'width': 9.0,                 # figure width (in)
    'panel_height': 2.4,          # height per row of panels (in)
    'font_size': 9,               # axis labels, ticks, legend
    'title_size': 10,             # panel titles
    'suptitle_size': 11,          # figure title
    'colors': ('tab:blue', 'tab:orange', 'tab:green', 'tab:red',
               'tab:purple', 'tab:brown', 'tab:pink', 'tab:olive'),
    'linestyles': ('-', '--', '-.', ':'),
    'linewidth': 1.2,
    'desired': {'color': 'k', 'lw': 2.5, 'alpha': 0.35},
    'window': {'color': '0.85', 'zorder': 0},
    'bound': {'color': 'k', 'ls': '--', 'lw': 1.3},
    'zero': {'color': 'k', 'lw': 0.5},
    'grid': {'alpha': 0.3},
    'terms_cmap': 'tab20',        # one colour per term l of the NFN
    'inset_width': 0.2,           # full-scale strip, fraction of a panel
}

_TAGS = 'abcdefghijklmnopqrstuvwxyz'

#: The zoom of :func:`plot_errors`: y-limits from the data at t >= min(
#: _FIT_TIME, T/2), widened by _MARGIN.
_FIT_TIME = 1.0
_MARGIN = 1.15


# ---------------------------------------------------------------------------
# Inputs

def signal(resp, name):
    """The output trace named ``name`` (e.g. ``'e[1]'``) of a response.

    Parameters
    ----------
    resp : control.TimeResponseData
    name : str
        An output label.

    Returns
    -------
    ndarray, shape (len(resp.time),)

    Raises
    ------
    ValueError
        If the response has no such output (the message lists those it
        has).

    Examples
    --------
    >>> import numpy as np, control as ct
    >>> r = ct.TimeResponseData([0, 1], [[1, 2], [3, 4]],
    ...                         output_labels=['q[0]', 'q[1]'], issiso=False)
    >>> signal(r, 'q[1]').tolist()
    [3.0, 4.0]
    """
    try:
        return np.asarray(resp.outputs[resp.output_labels.index(name)],
                          dtype=float)
    except ValueError:
        raise ValueError(
            f"the response has no output {name!r}; it has "
            f"{resp.output_labels}") from None


def _trace(label, resp, name):
    """:func:`signal`, with the run's label in the error."""
    try:
        return signal(resp, name)
    except ValueError as exc:
        raise ValueError(f"run {label!r}: {exc}") from None


def _joints(resp):
    """Joint count from whichever of ``q[i]``, ``e[i]``, ``tau[i]`` the
    response has."""
    for base in ('q', 'e', 'tau'):
        n = sum(1 for s in resp.output_labels if s.startswith(base + '['))
        if n:
            return n
    raise ValueError(f"the response has no outputs q[i], e[i] or tau[i]; it "
                     f"has {resp.output_labels}")


def _labelled(responses):
    """``{label: response}`` from one response, a list of them or a dict."""
    import control as ct
    if isinstance(responses, ct.TimeResponseData):
        return {getattr(responses, 'sysname', None) or 'run': responses}
    if isinstance(responses, (str, bytes)) or not (
            isinstance(responses, dict)
            or hasattr(responses, '__iter__')):
        raise TypeError(f"responses must be a TimeResponseData, a list of "
                        f"them or a dict of labelled ones, got "
                        f"{type(responses).__name__}")
    if isinstance(responses, dict):
        out = {str(k): r for k, r in responses.items()}
    else:
        out = {}
        for k, r in enumerate(responses):
            name = getattr(r, 'sysname', None) or f'run {k}'
            out[name if name not in out else f'{name} ({k})'] = r
    if not out:
        raise ValueError("responses is empty: give at least one "
                         "TimeResponseData")
    bad = [k for k, r in out.items() if not isinstance(r, ct.TimeResponseData)]
    if bad:
        raise TypeError(f"responses must be a TimeResponseData, a list of "
                        f"them or a dict of labelled ones; {bad[0]!r} is a "
                        f"{type(out[bad[0]]).__name__}")
    return out


def _runs(responses, joints):
    """``({label: response}, joint indices, joint count)``, every run
    checked to have the first one's joint count."""
    runs = _labelled(responses)
    counts = {label: _joints(r) for label, r in runs.items()}
    n = next(iter(counts.values()))
    if len(set(counts.values())) > 1:
        raise ValueError(f"the runs have different numbers of joints: "
                         f"{counts}")
    if joints is None:
        return runs, list(range(n)), n
    if isinstance(joints, (str, bytes)) or not hasattr(joints, '__iter__'):
        raise TypeError(f"joints must be a sequence of joint indices, got "
                        f"{joints!r}")
    joints = list(joints)
    if not joints or not all(
            isinstance(i, (int, np.integer)) and not isinstance(i, bool)
            and 0 <= i < n for i in joints):
        raise ValueError(f"joints must be a non-empty sequence of indices in "
                         f"0..{n - 1} (0-based), got {joints!r}")
    return runs, [int(i) for i in joints], n


def _pair(name, value, what, order):
    """``value`` as an increasing pair of finite floats, else ValueError
    ("``name`` must be a pair ``what``" / "must have finite ``order``")."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair {what}, got "
                         f"{value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ValueError(f"{name} must have finite {order}, got {value!r}")
    return lo, hi


def _window(window, window_label):
    """``((t0, t1), label)`` or ``(None, None)``."""
    if window is None:
        if window_label is not None:
            raise ValueError("window_label needs a window=(t0, t1)")
        return None, None
    t0, t1 = _pair('window', window, '(t0, t1) of times (s)', 't0 < t1')
    if window_label is None:
        window_label = 'event window'
    elif not isinstance(window_label, str):
        raise TypeError(f"window_label must be a str, got "
                        f"{type(window_label).__name__}")
    return (t0, t1), window_label


# ---------------------------------------------------------------------------
# Style helpers

def _run_style(k):
    """Colour and line style of run ``k``."""
    return {'color': STYLE['colors'][k % len(STYLE['colors'])],
            'ls': STYLE['linestyles'][k % len(STYLE['linestyles'])],
            'lw': STYLE['linewidth']}


def _figure(nrows, ncols=1, title=None, *, width_ratios=None, sharex=True):
    """A figure of ``nrows x ncols`` panels in the module style.

    The figure has no layout engine: :func:`_finish` places the panels
    once, with room for their texts, the full-scale strips and the
    outside legend (:func:`_layout`).

    Returns
    -------
    (Figure, ndarray of Axes)
        Axes of shape (nrows, ncols), squeezed to (nrows,) when
        ``ncols == 1``.
    """
    import matplotlib
    import matplotlib.pyplot as plt
    size = (STYLE['width'], STYLE['panel_height'] * nrows + 0.7)
    with matplotlib.rc_context({'figure.constrained_layout.use': False,
                                'figure.autolayout': False}):
        fig, axes = plt.subplots(
            nrows, ncols, figsize=size, sharex=sharex, squeeze=False,
            gridspec_kw=None if width_ratios is None else
            {'width_ratios': width_ratios})
    if title:
        fig.suptitle(title, fontsize=STYLE['suptitle_size'])
    for ax in axes.flat:
        ax.grid(True, **STYLE['grid'])
        ax.tick_params(labelbottom=True)      # a time axis under each panel
    _PANELS[fig] = (nrows, ncols, tuple(width_ratios or (1.0,) * ncols))
    return fig, (axes[:, 0] if ncols == 1 else axes)


def _shade(ax, window, label):
    if window is not None:
        ax.axvspan(*window, label=label, **STYLE['window'])


def _xlimits(axes, runs):
    """x-limits: the time span of the runs (a window beyond it does not
    widen the axes)."""
    t0 = min(float(r.time[0]) for r in runs)
    t1 = max(float(r.time[-1]) for r in runs)
    if t1 > t0:
        for ax in np.ravel(axes):
            ax.set_xlim(t0, t1)


def _legend(fig, axes=None):
    """One legend of the labelled artists of ``axes`` (default the
    figure's), outside the axes on the right: a figure legend at the right
    edge of a figure of :func:`_figure` (returned, or None when nothing is
    labelled), else one legend per axes beside it (None returned)."""
    axes = list(fig.axes if axes is None else axes)
    fs = STYLE['font_size']
    if fig in _PANELS:
        seen = {}
        for ax in axes:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                seen.setdefault(lab, h)
        if not seen:
            return None
        return fig.legend(list(seen.values()), [_wrap(s) for s in seen],
                          fontsize=fs, loc='center right', frameon=False)
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        if labels:
            ax.legend(handles, [_wrap(s) for s in labels], fontsize=fs,
                      loc='center left', bbox_to_anchor=(1.01, 0.5),
                      frameon=False)
    return None


def _wrap(label, width=32):
    """A legend text wrapped to ``width`` characters (math text kept on
    one line), so that the legend column stays narrow."""
    import textwrap
    return label if '$' in label or len(label) <= width else \
        textwrap.fill(label, width)


def _finish(fig, axes=None):
    """Apply the module's font sizes to ``axes`` (default the figure's) and
    their insets, add the legend (:func:`_legend`) and lay the figure out:
    :func:`_layout` for a figure of :func:`_figure`, else
    ``fig.tight_layout()``."""
    axes = list(fig.axes if axes is None else axes)
    fs = STYLE['font_size']
    for ax in axes:
        for a, size, tsize in [(ax, fs, STYLE['title_size'])] + [
                (c, fs - 1, fs - 1) for c in ax.child_axes]:
            a.tick_params(labelsize=size)
            a.xaxis.label.set_size(size)
            a.yaxis.label.set_size(size)
            for loc in ('left', 'center', 'right'):
                text = a.get_title(loc=loc)
                if text:
                    a.set_title(text, loc=loc, fontsize=tsize)
    legend = _legend(fig, axes)
    if fig in _PANELS:
        _layout(fig, legend)
    else:
        fig.tight_layout()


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


# ---------------------------------------------------------------------------
# The figures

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


def _estimator_block(estimator, system):
    """``(block, dotted path)`` of the estimator named or given."""
    import control as ct
    from .engine.graph import flatten
    if system is not None and not isinstance(system, ct.InputOutputSystem):
        raise TypeError(f"system must be a control.InputOutputSystem (the "
                        f"loop the response is a run of), got "
                        f"{type(system).__name__}")
    if isinstance(estimator, str):
        if system is None:
            raise ValueError(f"estimator={estimator!r} names a block: pass "
                             f"system= (the loop the response is a run of) "
                             f"or the estimator block itself")
        leaves = flatten(system).leaves
        hits = [(b, p) for b, p in leaves
                if p == estimator or p.split('.')[-1] == estimator]
        if len(hits) != 1:
            raise ValueError(
                f"estimator {estimator!r} is "
                f"{'ambiguous' if hits else 'not a block'} in system "
                f"{system.name!r} (blocks: {[p for _, p in leaves]})")
        return hits[0]
    if not isinstance(estimator, ct.InputOutputSystem):
        raise TypeError(f"estimator must be an estimator block or its name "
                        f"in system=, got {type(estimator).__name__}")
    if system is None:
        return estimator, str(estimator.name)
    hits = [(b, p) for b, p in flatten(system).leaves if b is estimator]
    if not hits:
        raise ValueError(f"estimator {estimator.name!r} is not a block of "
                         f"system {system.name!r}")
    return hits[0]


def _weights(resp, path, model):
    """The estimator's flat weights along the response, shape (K, N), read
    by the state names python-control gives them inside the loop
    (``<block>_W[...]``, ``<loop>_<block>_W[...]`` when nested)."""
    import control as ct
    delim = ct.config.defaults.get('iosys.state_name_delim', '_')
    prefix = path.replace('.', delim) + delim
    labels = list(resp.state_labels or [])
    if resp.states is None or not labels:
        raise ValueError("the response has no states: simulate with the "
                         "states returned (nfblocks.simulate always does)")
    names = [prefix + s for s in model.state_names]
    missing = [s for s in names if s not in labels]
    if missing:
        raise ValueError(
            f"the response has no states {missing[0]!r}, ... (the weights of "
            f"block {path!r}); its states include "
            f"{labels[:3] + (['...'] + labels[-2:] if len(labels) > 5 else labels[3:])}"
            f"; for a block inside a nested loop pass system=")
    states = np.asarray(resp.states, dtype=float)
    return states[[labels.index(s) for s in names]].T


def plot_weight_norms(response, estimator='nfn', *, system=None, params=None,
                      title=None, window=None, window_label=None):
    """Weight sizes of an estimator along a run, against the hopping bound.

    For the NFN (:func:`nfblocks.nfn_estimator`): per joint ``i`` (one row
    of panels), at the left the projections ``|Xf_i . W_il|`` of every term
    ``l`` (the quantity the weight hopping of eq. (31) keeps at most
    ``M_fi``; they multiply ``s_l(x)`` in the estimate, eq. (19), so they
    are torques) with the bound ``M_fi`` dashed, at the right ``||W_i||``
    (Frobenius norm of the ``L x m`` block of joint ``i``).  For the
    one-layer NN (:func:`nfblocks.nn_estimator`, eq. 38, no bound): one
    panel with ``||W||`` (Frobenius) and the per-joint column norms.

    Parameters
    ----------
    response : control.TimeResponseData
        A run of a loop containing the estimator, with its states.
    estimator : str or nfblocks.Block, optional
        The estimator block, or its name in `system` (default ``'nfn'``).
    system : control.InputOutputSystem, optional
        The loop the response is a run of: required when `estimator` is a
        name, and for a block inside a nested interconnect.
    params : dict, optional
        The run-time params of the run (``Xf``, ``bound``, ``Df``, ...);
        default the response's own ``params`` (those given to
        :func:`nfblocks.simulate`), else the block's defaults.
    title : str, optional
        Figure title.
    window : (float, float), optional
        An event window (s), shaded and listed in the legend.
    window_label : str, optional
        Its legend text (default "event window").

    Returns
    -------
    matplotlib.figure.Figure
        NFN: axes in ``n`` rows (one per joint) and two columns; NN: one
        axes.  Term lines are labelled ``term l = 1 .. L`` (states
        ``W[i, l - 1, k]``).

    Raises
    ------
    TypeError
        `estimator` is neither an NFN nor a one-layer NN estimator block
        (nor the name of one), or `response` / `system` / `params` have the
        wrong type.
    ValueError
        `estimator` is a name without `system`, or not found, or the
        response lacks the estimator's states.

    Notes
    -----
    ``Xf`` and ``M_fi`` come from the block's model for the run's params
    (:func:`nfblocks.blocks.nfn.nfn_model`), the projections from
    :meth:`NFN.projections <nfblocks.NFN.projections>` of the weights
    read from the response's states.  An NFN built without hopping
    (``modification=None``) has no bound: none is drawn.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(1, 'nfn', T=0.2)
    >>> resp = s.simulate(backend='scheduled')
    >>> fig = nfb.plotting.plot_weight_norms(resp, 'nfn', system=s.system)
    >>> len(fig.axes), fig.axes[0].get_ylabel()
    (4, '|Xf1 . W1,l| (N m)')
    >>> float(fig.axes[0].lines[-1].get_ydata()[0])     # the bound M_f1
    2000.0
    """
    import control as ct
    from .blocks.estimators import estimator_model
    from .blocks.nfn import NFN
    if not isinstance(response, ct.TimeResponseData):
        raise TypeError(f"response must be a TimeResponseData, got "
                        f"{type(response).__name__}")
    if params is None:
        params = getattr(response, 'params', None)
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got "
                        f"{type(params).__name__}")
    window, label = _window(window, window_label)
    block, path = _estimator_block(estimator, system)
    try:
        model = estimator_model(block, params)
    except TypeError:
        raise TypeError(
            f"plot_weight_norms plots the weights of an NFN (nfn_estimator) "
            f"or one-layer NN (nn_estimator) block; {path!r} is a "
            f"{type(block).__name__} that is neither") from None
    W = _weights(response, path, model)
    t = np.asarray(response.time, dtype=float)
    if isinstance(model, NFN):
        fig = _nfn_norms(t, W, model, title, window, label)
    else:
        fig = _nn_norms(t, W, model, title, window, label)
    _xlimits(fig.axes, [response])
    _finish(fig)
    return fig


def _nfn_norms(t, W, model, title, window, label):
    import matplotlib
    n, L = model.n, model.L
    P = np.abs(np.array([model.projections(w) for w in W]))   # (K, n, L)
    norms = np.array([np.linalg.norm(model.weights(w), axis=(1, 2))
                      for w in W])                              # (K, n)
    bound = model.bound
    cmap = matplotlib.colormaps[STYLE['terms_cmap']]
    colour = (lambda l: cmap(l % cmap.N)) if L <= cmap.N else \
        (lambda l: matplotlib.colormaps['viridis'](l / max(L - 1, 1)))
    hop = 'against the hopping bound (eq. 31)' if bound is not None else \
        f'(no hopping bound: modification={model.modification!r})'
    fig, axes = _figure(n, 2, title or f'NFN weights {hop}',
                        width_ratios=(2.2, 1.0))
    tags = iter(_TAGS)
    for i in range(n):
        left, right = axes[i]
        _shade(left, window, label)
        _shade(right, window, label)
        for l in range(L):
            left.plot(t, P[:, i, l], color=colour(l), lw=0.9,
                      label=f'term l = {l + 1}')
        head = f'({next(tags)}) joint {i + 1}: |Xf_i . W_il|'
        if bound is not None:
            left.axhline(bound[i], label='hopping bound M_fi (eq. 31)',
                         **STYLE['bound'])
            head += f', M_f{i + 1} = {bound[i]:g}'
        left.set_title(head, loc='left')
        left.set_xlabel('time (s)')
        left.set_ylabel(f'|Xf{i + 1} . W{i + 1},l| (N m)')
        right.plot(t, norms[:, i], color='k', lw=STYLE['linewidth'],
                   label='||W_i|| (Frobenius)')
        right.set_title(f'({next(tags)}) joint {i + 1}: ||W_i||', loc='left')
        right.set_xlabel('time (s)')
        right.set_ylabel(f'||W{i + 1}||')
    return fig


def _nn_norms(t, W, model, title, window, label):
    Ws = np.array([model.weights(w) for w in W])               # (K, L, n)
    fig, axes = _figure(1, title=title or 'One-layer NN weights (eq. 38): '
                        'no hopping bound')
    ax = axes[0]
    _shade(ax, window, label)
    ax.plot(t, np.linalg.norm(Ws, axis=(1, 2)), color='k',
            lw=STYLE['linewidth'], label='||W|| (Frobenius)')
    for i in range(model.n):
        ax.plot(t, np.linalg.norm(Ws[:, :, i], axis=1),
                **dict(_run_style(i), ls='--'),
                label=f'||W[:, {i + 1}]|| (joint {i + 1})')
    ax.set_title('(a) weight norms', loc='left')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('||W||')
    return fig


def plot_weights(resp, prefix='nfn_W', title='Estimator weights',
                 max_lines=100):
    """Raw weight trajectories of an estimator, one line per weight.

    Parameters
    ----------
    resp : control.TimeResponseData
        A run with states.
    prefix : str, optional
        The states plotted are those whose name starts with it:
        python-control names a block's states inside a loop
        ``<block>_<state>``, so the NFN's are ``nfn_W[i,l,k]`` (the
        default), the NN's ``nn_W[l,i]``.
    title : str, optional
        Figure title.
    max_lines : int, optional
        At most this many weights are drawn (the first ones, in state
        order); the panel title says so when some are left out.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; no legend (the lines are the weights, by state order).

    Raises
    ------
    TypeError
        `resp` is not a TimeResponseData.
    ValueError
        No state starts with `prefix`, or `max_lines` is not a positive
        integer.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.scenarios.build(1, 'nn', T=0.2)
    >>> fig = nfb.plotting.plot_weights(s.simulate(backend='scheduled'),
    ...                                 prefix='nn_W')
    >>> len(fig.axes[0].lines)          # L n = 10 x 2 weights
    20
    """
    import control as ct
    if not isinstance(resp, ct.TimeResponseData):
        raise TypeError(f"resp must be a TimeResponseData, got "
                        f"{type(resp).__name__}")
    if isinstance(max_lines, bool) or not isinstance(
            max_lines, (int, np.integer)) or max_lines < 1:
        raise ValueError(f"max_lines must be a positive integer, got "
                         f"{max_lines!r}")
    idx = [k for k, s in enumerate(resp.state_labels or [])
           if s.startswith(prefix)]
    if not idx:
        raise ValueError(
            f"the response has no states starting with {prefix!r}")
    fig, axes = _figure(1, title=title)
    ax = axes[0]
    for k in idx[:max_lines]:
        ax.plot(resp.time, resp.states[k], lw=0.7)
    shown = min(len(idx), max_lines)
    ax.set_title(f"(a) {shown} of the {len(idx)} states {prefix}..."
                 if shown < len(idx) else f"(a) the {len(idx)} states "
                 f"{prefix}...", loc='left')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('weight')
    _xlimits(axes, [resp])
    _finish(fig)
    return fig


# the arm in motion (its own module: drawing and saving animations)
def plot_lyapunov(mon, *, axes=None, title=None):
    """Plot ``V(t)`` with its terms, and ``||r(t)||`` against the bound.

    Parameters
    ----------
    mon : nfblocks.analysis.LyapunovMonitor
        From :func:`nfblocks.lyapunov_monitor`.
    axes : sequence of two matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if axes is None:
        fig, axes = _figure(2)
    else:
        fig = axes[0].figure
    a0, a1 = axes[0], axes[1]
    tiny = 1e-300
    a0.semilogy(mon.time, np.maximum(mon.V, tiny), 'k', lw=1.4, label='V')
    a0.semilogy(mon.time, np.maximum(mon.V_r, tiny), 'tab:blue', lw=1,
                label=r'$\frac{1}{2} r^T M(q) r$')
    if np.any(mon.V_w > 0):
        a0.semilogy(mon.time, np.maximum(mon.V_w, tiny), 'tab:orange', lw=1,
                    label=r'$\frac{1}{2}\sum_i \|\tilde W_i\|^2/d_{fi}$')
    a0.set_xlabel('time (s)')
    a0.set_ylabel('V (J)')
    a0.grid(True, which='both', alpha=0.3)
    a1.semilogy(mon.time, np.maximum(mon.r_norm, tiny), 'tab:blue', lw=1,
                label='||r(t)||')
    if mon.bound is not None:
        a1.axhline(mon.bound, color='tab:red', ls='--', lw=1.2,
                   label=f'Theorem 2 bound (tau_B + mu_N)/lambda_min(Kv) '
                         f'= {mon.bound:.3g}')
    a1.set_xlabel('time (s)')
    a1.set_ylabel('||r|| (rad/s)')
    a1.grid(True, which='both', alpha=0.3)
    fig.suptitle(title or f'Lyapunov monitor (eq. 25) of {mon.name}',
                 fontsize=10)
    _finish(fig, (a0, a1))
    return fig


from ._animation import animate_arm, plot_arm  # noqa: E402
