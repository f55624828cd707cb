"""The figures of what the adaptation and the stability analysis do:
:func:`plot_weight_norms` (an estimator's weight sizes against the hopping
bound), :func:`plot_weights` (raw weight trajectories) and
:func:`plot_lyapunov` (the Lyapunov function and ``||r||`` against the
bound of Theorem 2); re-exported by :mod:`nfblocks.plotting`, where they
are documented.

The weights are read from a response's states by the names python-control
gives an estimator block's states inside a loop (:func:`_estimator_block`
finds the block, :func:`_weights` reads them).
"""

from __future__ import annotations

import numpy as np

from ._checks import integer
from ._plots_base import (STYLE, _TAGS, _figure, _finish, _run_style, _shade,
                          _window, _xlimits)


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
        `resp` is not a TimeResponseData, or `max_lines` is not an integer.
    ValueError
        No state starts with `prefix`, or `max_lines` is below 1.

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
    max_lines = integer('max_lines', max_lines, minimum=1)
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
