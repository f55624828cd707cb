"""The shared parts of the figures of :mod:`nfblocks.plotting`: the style
:data:`~nfblocks.plotting.STYLE`, the checks of the figures' inputs and the
helpers that make, shade, label and lay out a figure.

Inputs: :func:`signal` (one output trace of a response, by name) and the
checks of what the figure functions take: the runs (one response, a list or
a dict of them) and their joint count, the joints to plot, an event window
and a ``(low, high)`` pair.  Figures: :func:`_figure` makes a figure of
panels in the module style (placed once by :func:`nfblocks._layout._layout`
when :func:`_finish` applies the font sizes and adds the one legend outside
the axes); :func:`_run_style`, :func:`_shade` and :func:`_xlimits` give a
run its colour and line style, shade an event window and set the time span.
"""

from __future__ import annotations

import math

import numpy as np

from ._layout import _PANELS, _layout

#: The style of every figure of :mod:`nfblocks.plotting` (and of
#: :func:`~nfblocks.plotting.plot_lyapunov`).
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
