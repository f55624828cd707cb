"""Plots of closed-loop responses: tracking, errors, weights.

Each function takes python-control ``TimeResponseData`` objects whose
outputs carry nfblocks' signal names (``q[i]``, ``qd[i]``, ``e[i]``, ...)
and returns the matplotlib figure, so a script can save or tweak it.
"""

from __future__ import annotations

import numpy as np

__all__ = ['signal', 'plot_tracking', 'plot_errors', 'plot_weights']

_STYLES = ['-', '--', '-.', ':']


def signal(resp, name):
    """The output trace named ``name`` (e.g. ``'e[1]'``) of a response.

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


def _axes(n, title, sharey=False):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.8 * n), sharex=True,
                             sharey=sharey, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def _decorate(ax, i, tag, ylabel, window):
    """Label, shade and finish the panel of joint ``i``."""
    ax.set_ylabel(ylabel)
    ax.set_title(f'({tag}) joint {i + 1}', loc='left', fontsize=10)
    if window is not None:
        ax.axvspan(*window, color='0.9', zorder=0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)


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
    if isinstance(responses, dict):
        out = dict(responses)
    else:
        out = {}
        for k, r in enumerate(responses):
            name = getattr(r, 'sysname', None) or f'run {k}'
            out[name if name not in out else f'{name} ({k})'] = r
    if not out or not all(isinstance(r, ct.TimeResponseData)
                          for r in out.values()):
        raise TypeError("responses must be a TimeResponseData, a list of "
                        "them or a dict of labelled ones")
    return out


def plot_tracking(responses, title='Trajectory tracking', joints=None,
                  window=None):
    """Desired vs actual joint angles, one panel per joint.

    Parameters
    ----------
    responses : TimeResponseData, list of them, or dict of str -> them
        Runs (each with outputs ``q[i]`` and ``qd[i]``); the desired
        trajectory is drawn from the first.
    title : str, optional
    joints : sequence of int, optional
        Joints to plot (default all).
    window : (float, float), optional
        Shade an event window.

    Returns
    -------
    matplotlib.figure.Figure
    """
    responses = _labelled(responses)
    first = next(iter(responses.values()))
    joints = range(_joints(first)) if joints is None else joints
    fig, axes = _axes(len(joints), title)
    for ax, i, tag in zip(axes, joints, 'abcdefgh'):
        ax.plot(first.time, signal(first, f'qd[{i}]'), 'k', lw=2.5,
                alpha=0.35, label='desired')
        for k, (label, resp) in enumerate(responses.items()):
            ax.plot(resp.time, signal(resp, f'q[{i}]'),
                    _STYLES[k % len(_STYLES)], lw=1.2, label=label)
        _decorate(ax, i, tag, f'q{i + 1} (rad)', window)
    axes[-1].set_xlabel('time (s)')
    fig.tight_layout()
    return fig


def plot_errors(responses, title='Tracking errors', joints=None,
                window=None, ylim=None):
    """Tracking errors ``e_i = qd_i - q_i``, one panel per joint.

    Parameters
    ----------
    responses : TimeResponseData, list of them, or dict of str -> them
        Runs with outputs ``e[i]``.
    title : str, optional
    joints : sequence of int, optional
    window : (float, float), optional
        Shade an event window.
    ylim : (float, float), optional
        Common y-limits (rad); default fitted to the data after the first
        second, so the start-up transient does not flatten the rest.

    Returns
    -------
    matplotlib.figure.Figure
    """
    responses = _labelled(responses)
    first = next(iter(responses.values()))
    joints = range(_joints(first)) if joints is None else joints
    fig, axes = _axes(len(joints), title)
    for ax, i, tag in zip(axes, joints, 'abcdefgh'):
        lim = 0.0
        for k, (label, resp) in enumerate(responses.items()):
            e = signal(resp, f'e[{i}]')
            ax.plot(resp.time, e, _STYLES[k % len(_STYLES)], lw=1.1,
                    label=label)
            late = resp.time >= min(1.0, resp.time[-1] / 2)
            lim = max(lim, np.abs(e[late]).max())
        ax.set_ylim(ylim if ylim is not None else
                    (-1.15 * lim - 1e-6, 1.15 * lim + 1e-6))
        ax.axhline(0, color='k', lw=0.5)
        _decorate(ax, i, tag, f'e{i + 1} (rad)', window)
    axes[-1].set_xlabel('time (s)')
    fig.tight_layout()
    return fig


def plot_weights(resp, prefix='nfn_W', title='Estimator weights',
                 max_lines=100):
    """Weight trajectories of an estimator (states whose name starts with
    ``prefix``: python-control names a block's states inside a loop
    ``<block>_<state>``, so the NFN's are ``nfn_W[i,l,k]``, the NN's
    ``nn_W[l,i]``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    idx = [k for k, s in enumerate(resp.state_labels)
           if s.startswith(prefix)]
    if not idx:
        raise ValueError(
            f"the response has no states starting with {prefix!r}")
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k in idx[:max_lines]:
        ax.plot(resp.time, resp.states[k], lw=0.7)
    ax.set_xlabel('time (s)')
    ax.set_ylabel('weight')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
