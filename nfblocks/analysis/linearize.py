"""Linearization along trajectories and the Lyapunov monitor.

Two tools for reading a run of a loop (or of any python-control system):

* :func:`linearize_along` -- the Jacobians ``(A, B, C, D)`` of a system at
  the points ``(t, x(t), u(t))`` of a simulated response, as a
  :class:`TrajectoryLinearization` (stacked arrays, ``[k]`` a
  :class:`control.StateSpace` with the system's signal names, frozen-time
  poles, :func:`plot_frozen_poles`).  :func:`linearize_at` is the one-point
  version (an analytic drop-in for :func:`control.linearize`).
* :func:`lyapunov_monitor` -- the Lyapunov function of eq. (25),
  ``V = 1/2 r^T M(q) r + 1/2 sum_i ||W~_i||^2 / d_fi``, its terms and its
  predicted derivative along a response, against the ultimate bound of
  Theorem 2, ``||r|| <= (tau_B + mu_N) / lambda_min(Kv)``
  (:func:`plot_lyapunov`); :func:`fit_reference_weights` gives a reference
  weight matrix ``W*`` by least squares of the robot function ``f(x)`` of
  eq. (16) (:func:`robot_function`) on the estimator's regressor.

How a loop's Jacobian is assembled
----------------------------------
By :class:`nfblocks.engine.jacobian.LoopJacobian` (the same assembly the
implicit solvers of :func:`nfblocks.simulate` use): the loop is flattened
by the engine's one graph, each block contributes its declared analytic
Jacobian (a :class:`control.StateSpace` its matrices, any other block
central differences), and the static feedthrough chains are solved in one
step, ``(I - K D) U = K C x + L u``.

Readings and decisions
----------------------
* Where a block's law switches (weight hopping, dead zone, ``sign``), the
  Jacobian is that of the branch active at the point (the blocks' own
  convention); finite differences across a switch are meaningless anyway.
* Points not on the response's time grid are linearly interpolated
  between the two neighbouring samples (state and input); pass grid times
  for points exactly on the simulated trajectory.
* A response supplies the system's states and inputs by name: state ``s``
  is looked up among the response's states (as ``s`` or
  ``'<sysname>_s'``, python-control's name inside an interconnect), then
  among its outputs; input ``u`` among its inputs, then its outputs.  So a
  block (the plant, say) can be linearized along a closed-loop response.
  Without names, states and inputs are taken in order when the sizes
  agree.  A response without inputs means zero inputs.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import warnings

import numpy as np
import control as ct
from control.statesp import StateSpace

from ..engine.jacobian import FD_STEP, LoopJacobian as _Assembly

__all__ = ['FD_STEP', 'TrajectoryLinearization', 'linearize_along',
           'linearize_at', 'plot_frozen_poles', 'BlockTrajectory',
           'block_trajectory']




# ---------------------------------------------------------------------------
# Operating points from a response
# ---------------------------------------------------------------------------

def _response_arrays(response, trace):
    """(time, X (nt, nx), U (nt, nu), labels) from a response or a tuple."""
    if isinstance(response, ct.TimeResponseData):
        t = np.asarray(response.time, dtype=float).reshape(-1)
        X = response.x
        Uu = response.u
        if X is None:
            raise ValueError("response has no states (simulate with "
                             "return_x=True or use nfblocks.simulate)")
        X = np.asarray(X, dtype=float)
        Y = response.y
        Y = None if Y is None else np.asarray(Y, dtype=float)
        Uu = None if Uu is None else np.asarray(Uu, dtype=float)
        arrays = []
        for arr in (X, Uu, Y):
            if arr is not None and arr.ndim == 3:
                if arr.shape[1] != 1 and trace is None:
                    raise ValueError(
                        f"response has {arr.shape[1]} traces; pass trace=k")
                arr = arr[:, 0 if trace is None else trace, :]
            elif arr is not None and arr.ndim == 1:
                arr = arr.reshape(1, -1)
            arrays.append(arr)
        X, Uu, Y = arrays
        labels = (list(response.state_labels or []),
                  list(response.input_labels or []),
                  list(response.output_labels or []))
        return t, X.T, None if Uu is None else Uu.T, \
            None if Y is None else Y.T, labels
    try:
        t, X, Uu = response
    except (TypeError, ValueError):
        raise TypeError("response must be a control.TimeResponseData or a "
                        "tuple (time, states, inputs) with states of shape "
                        "(nstates, ntimes)") from None
    t = np.asarray(t, dtype=float).reshape(-1)
    X = np.asarray(X, dtype=float).reshape(-1, t.size)
    Uu = None if Uu is None else np.asarray(Uu, dtype=float).reshape(
        -1, t.size)
    return t, X.T, None if Uu is None else Uu.T, None, ([], [], [])


def _check_origin(sys, response):
    """Warn when a loop is linearized along the run of another system:
    the response names a system other than ``sys`` and its states are not
    ``sys``'s (a block of the run's loop is matched by name silently)."""
    run = getattr(response, 'sysname', None)
    if not isinstance(sys, ct.InterconnectedSystem) or not run or \
            run == sys.name:
        return
    states = list(getattr(response, 'state_labels', None) or [])
    if states != list(sys.state_labels):
        warnings.warn(
            f"linearizing the loop {sys.name!r} along a run of {run!r} "
            f"({len(states)} states, {sys.nstates} in {sys.name!r}): its "
            f"states and inputs are taken from the run by name; pass a run "
            f"of {sys.name!r} itself unless that is what you mean",
            UserWarning, stacklevel=4)


def _pick(sys, t, X, Uu, Y, labels):
    """Columns of the response that give sys's states and inputs."""
    slab, ilab, olab = labels
    nt = t.size
    cols = []
    for what, names, n, prim, primlab in (
            ('state', sys.state_labels, sys.nstates, X, slab),
            ('input', sys.input_labels, sys.ninputs, Uu, ilab)):
        if n == 0:
            cols.append(np.zeros((nt, 0)))
            continue
        if prim is None and what == 'input':
            by_name = [nm in olab for nm in names] if Y is not None else []
            if by_name and all(by_name):
                cols.append(Y[:, [olab.index(nm) for nm in names]])
            else:
                cols.append(np.zeros((nt, n)))       # zero inputs
            continue
        picked, missing = [], []
        for nm in names:
            cands = [nm, f'{sys.name}_{nm}'] if what == 'state' else [nm]
            src = None
            for c in cands:
                if c in primlab:
                    src = prim[:, primlab.index(c)]
                    break
            if src is None and Y is not None and nm in olab:
                src = Y[:, olab.index(nm)]
            if src is None:
                missing.append(nm)
            picked.append(src)
        if not missing:
            cols.append(np.column_stack(picked))
        elif prim is not None and prim.shape[1] == n and \
                len(missing) == n and (not primlab or primlab == [
                    f'{"x" if what == "state" else "u"}[{i}]'
                    for i in range(n)]):
            # a response without signal names (a tuple, or python-control's
            # generic x[i] / u[i]): taken by position
            cols.append(prim)
        else:
            raise ValueError(
                f"the response does not give the {what}s {missing} of "
                f"{sys.name!r} (looked among its {what}s "
                f"{primlab[:8]}{'...' if len(primlab) > 8 else ''} and "
                f"outputs)")
    return cols[0], cols[1]


def _at_times(t, Xs, times):
    """Rows of the arrays in Xs at ``times`` (grid or interpolated)."""
    if times is None:
        return t.copy(), [a.copy() for a in Xs]
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size == 0 or not np.all(np.isfinite(times)):
        raise ValueError(f"times must be finite, got {times!r}")
    span = max(abs(t[0]), abs(t[-1]), 1.0) * 1e-12
    if times.min() < t[0] - span or times.max() > t[-1] + span:
        raise ValueError(f"times must lie in the response's range "
                         f"[{t[0]}, {t[-1]}], got [{times.min()}, "
                         f"{times.max()}]")
    idx = np.clip(np.searchsorted(t, times), 1, max(t.size - 1, 1))
    out = []
    for a in Xs:
        rows = np.empty((times.size, a.shape[1]))
        for k, (tk, i) in enumerate(zip(times, idx)):
            if t.size == 1:
                rows[k] = a[0]
                continue
            if abs(t[i] - tk) <= span:
                rows[k] = a[i]
            elif abs(t[i - 1] - tk) <= span:
                rows[k] = a[i - 1]
            else:
                w = (tk - t[i - 1]) / (t[i] - t[i - 1])
                rows[k] = (1 - w) * a[i - 1] + w * a[i]
        out.append(rows)
    return times, out


def _operating_points(sys, response, times, trace=None):
    _check_origin(sys, response)
    t, X, Uu, Y, labels = _response_arrays(response, trace)
    if t.size == 0:
        raise ValueError("response has no time points")
    Xs, Us = _pick(sys, t, X, Uu, Y, labels)
    return _at_times(t, [Xs, Us], times)


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

class TrajectoryLinearization:
    """Linearizations of a system at the points of a trajectory.

    Attributes
    ----------
    times : ndarray, shape (K,)
    A, B, C, D : ndarray, shapes (K, n, n), (K, n, m), (K, p, n), (K, p, m)
        ``A[k] = d f/d x`` etc. at ``(times[k], states[k], inputs[k])``.
    states, inputs : ndarray, shapes (K, n), (K, m)
        The operating points.
    state_labels, input_labels, output_labels : list of str
        The system's signal names (kept by ``[k]``).
    name : str
        The system's name.
    method : {'analytic', 'numerical', 'mixed'}
        ``'analytic'`` when every leaf block gave its own Jacobian (or is a
        StateSpace), ``'numerical'`` when all were central differences,
        ``'mixed'`` otherwise.
    block_methods : dict
        Per leaf block (dotted name): ``'jacobian'``, ``'state-space'`` or
        ``'central-difference'``.
    step : float
        Relative central-difference step used (see :data:`FD_STEP`).

    Notes
    -----
    ``len(lin)`` is K; ``lin[k]`` is a :class:`control.StateSpace` with the
    system's state, input and output names (name
    ``'<sys>$linearized[k]'``, attribute ``time``); ``lin[a:b]`` or
    ``lin[index_array]``
    is a new :class:`TrajectoryLinearization`; iteration yields the
    StateSpace objects.
    """

    def __init__(self, times, A, B, C, D, states, inputs, *, state_labels,
                 input_labels, output_labels, name, method, block_methods,
                 step):
        self.times = np.asarray(times, dtype=float)
        self.A, self.B, self.C, self.D = A, B, C, D
        self.states, self.inputs = states, inputs
        self.state_labels = list(state_labels)
        self.input_labels = list(input_labels)
        self.output_labels = list(output_labels)
        self.name, self.method = name, method
        self.block_methods = dict(block_methods)
        self.step = step
        self._poles = None

    def __len__(self):
        return self.times.size

    def __repr__(self):
        return (f"<TrajectoryLinearization of {self.name!r}: {len(self)} "
                f"points in [{self.times[0]:g}, {self.times[-1]:g}] s, "
                f"{self.A.shape[1]} states, {self.B.shape[2]} inputs, "
                f"{self.C.shape[1]} outputs, {self.method}>")

    def _subset(self, idx):
        sub = TrajectoryLinearization(
            self.times[idx], self.A[idx], self.B[idx], self.C[idx],
            self.D[idx], self.states[idx], self.inputs[idx],
            state_labels=self.state_labels, input_labels=self.input_labels,
            output_labels=self.output_labels, name=self.name,
            method=self.method, block_methods=self.block_methods,
            step=self.step)
        if self._poles is not None:
            sub._poles = self._poles[idx]
        return sub

    def __getitem__(self, k):
        if isinstance(k, numbers.Integral):
            K = len(self)
            if not -K <= k < K:
                raise IndexError(f"index {k} out of range for {K} points")
            k = k % K
            ss = StateSpace(
                self.A[k], self.B[k], self.C[k], self.D[k], 0,
                states=self.state_labels, inputs=self.input_labels,
                outputs=self.output_labels,
                name=f'{self.name}$linearized[{k}]',
                remove_useless_states=False)
            ss.time = float(self.times[k])
            return ss
        if isinstance(k, slice):
            return self._subset(k)
        idx = np.asarray(k)
        if idx.dtype == bool or np.issubdtype(idx.dtype, np.integer):
            return self._subset(idx)
        raise TypeError(f"index must be an int, a slice or an index array, "
                        f"got {k!r}")

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def poles(self):
        """Frozen-time poles: eigenvalues of ``A[k]``, shape (K, n), each
        row sorted by decreasing real part (then imaginary part)."""
        if self._poles is None:
            if self.A.shape[1] == 0:
                self._poles = np.zeros((len(self), 0), dtype=complex)
            else:
                ev = np.linalg.eigvals(self.A).astype(complex)
                order = np.lexsort((-ev.imag, -ev.real), axis=-1)
                self._poles = np.take_along_axis(ev, order, axis=-1)
        return self._poles

    def spectral_abscissa(self):
        """Largest real part of the frozen-time poles at each point, (K,)."""
        p = self.poles()
        return p.real.max(axis=1) if p.shape[1] else np.full(len(self),
                                                            -np.inf)

    def plot_poles(self, **kwargs):
        """:func:`plot_frozen_poles` of this linearization."""
        return plot_frozen_poles(self, **kwargs)


def _check_params(params):
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {params!r}")
    return params


def linearize_along(sys, response, times=None, *, params=None,
                    method='auto', step=FD_STEP, trace=None):
    """Linearize a system at the points ``(t, x(t), u(t))`` of a response.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        A block, a :class:`control.StateSpace` or an interconnect (nested
        interconnects are flattened), continuous time.
    response : control.TimeResponseData or (time, states, inputs)
        A run with states (e.g. from :func:`nfblocks.simulate` or
        :func:`control.input_output_response`).  States and inputs are
        matched by name (see the module's Readings), so a block can be
        linearized along a run of a loop that contains it.  A tuple gives
        states of shape (nstates, ntimes) and inputs (ninputs, ntimes) or
        None (zero).
    times : array_like, optional
        Time points (default: all the response's).  Points between samples
        are linearly interpolated.
    params : dict, optional
        Parameters, as for :func:`control.linearize`.
    method : {'auto', 'analytic', 'numerical'}, optional
        ``'auto'``: each leaf block's ``jacobian`` where it has one (or its
        matrices for a StateSpace), central differences of that block
        otherwise.  ``'analytic'``: refuse blocks without ``jacobian``.
        ``'numerical'``: central differences of the whole system's
        right-hand side and output (any system; slow for big loops).
    step : float, optional
        Relative central-difference step, ``h_j = step * max(1, |z_j|)``
        (default :data:`FD_STEP` = ``eps**(1/3)``).
    trace : int, optional
        Trace of a multi-trace response.

    Returns
    -------
    TrajectoryLinearization
        ``.times``, ``.A``, ``.B``, ``.C``, ``.D`` (stacked), ``len()``,
        ``[k]`` (a StateSpace with the system's signal names), ``.poles()``,
        ``.method`` and ``.block_methods`` (which Jacobians were used).

    See Also
    --------
    linearize_at, plot_frozen_poles

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import linearize_along
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 1.0)
    >>> lin = linearize_along(loop, resp, times=[0.0, 0.5, 1.0])
    >>> len(lin), lin.method, lin[1].state_labels[:2]
    (3, 'analytic', ['plant_q[0]', 'plant_q[1]'])
    >>> np.allclose(np.poly(lin.A[2]), np.polymul([1, 20, 100], [1, 20, 100]))
    True
    """
    _check_params(params)
    asm = _Assembly(sys, method, step)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    K = times.size
    nx, nu, ny = sys.nstates, sys.ninputs, sys.noutputs
    A = np.empty((K, nx, nx))
    B = np.empty((K, nx, nu))
    C = np.empty((K, ny, nx))
    D = np.empty((K, ny, nu))
    asm.update_params(params)
    for k in range(K):
        A[k], B[k], C[k], D[k] = asm.jacobian(times[k], Xs[k], Us[k])
    return TrajectoryLinearization(
        times, A, B, C, D, Xs, Us, state_labels=sys.state_labels,
        input_labels=sys.input_labels, output_labels=sys.output_labels,
        name=str(sys.name), method=asm.label,
        block_methods=asm.block_methods, step=asm.step)


def linearize_at(sys, x, u=0.0, t=0.0, *, params=None, method='auto',
                 step=FD_STEP, name=None):
    """Linearize at one point; an analytic :func:`control.linearize`.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
    x : array_like or control.OperatingPoint
        State (or an operating point, whose inputs are then used).
    u : float or array_like, optional
        Input (a scalar is broadcast), default 0.
    t : float, optional
        Time, default 0.
    params, method, step
        As in :func:`linearize_along`.
    name : str, optional
        Name of the StateSpace (default ``'<sys>$linearized'``).

    Returns
    -------
    control.StateSpace
        With the system's state, input and output names; attributes
        ``method`` and ``block_methods`` say which Jacobians were used.

    Examples
    --------
    >>> import numpy as np, nfblocks as nfb
    >>> from nfblocks.analysis import linearize_at
    >>> plant = nfb.arm_plant(nfb.TwoLinkArm())
    >>> lin = linearize_at(plant, [-np.pi / 2, 0, 0, 0])   # hanging, tau = 0
    >>> lin.state_labels, lin.method
    (['q[0]', 'q[1]', 'dq[0]', 'dq[1]'], 'analytic')
    """
    _check_params(params)
    if isinstance(x, ct.OperatingPoint):
        u = x.inputs if u is None or np.ndim(u) == 0 and u == 0.0 else u
        x = x.states
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size != sys.nstates:
        raise ValueError(f"x must have {sys.nstates} entries, got {x.size}")
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.size == 1 and sys.ninputs != 1:
        u = np.full(sys.ninputs, float(u[0]))
    if u.size != sys.ninputs:
        raise ValueError(f"u must have {sys.ninputs} entries, got {u.size}")
    asm = _Assembly(sys, method, step)
    asm.update_params(params)
    A, B, C, D = asm.jacobian(float(t), x, u)
    ss = StateSpace(A, B, C, D, 0, states=sys.state_labels,
                    inputs=sys.input_labels, outputs=sys.output_labels,
                    name=name or f'{sys.name}$linearized',
                    remove_useless_states=False)
    ss.method = asm.label
    ss.block_methods = asm.block_methods
    return ss


def plot_frozen_poles(lin, *, kind='both', ax=None, zero_tol=1e-9,
                      show_zero=False, title=None):
    """Plot the frozen-time poles of a :class:`TrajectoryLinearization`.

    Parameters
    ----------
    lin : TrajectoryLinearization
    kind : {'both', 'real', 'cloud'}, optional
        ``'real'``: real parts against time (one dot per pole per point);
        ``'cloud'``: the poles in the complex plane, coloured by time;
        ``'both'``: side by side.
    ax : matplotlib Axes or sequence of two, optional
    zero_tol : float, optional
        Poles with ``|p| <= zero_tol * max(1, max|A|)`` count as zero.
    show_zero : bool, optional
        Plot the (numerically) zero poles too; by default they are left
        out and counted in the title (an adaptive loop has many: weight
        directions the update law never moves).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    if kind not in ('both', 'real', 'cloud'):
        raise ValueError(f"kind must be 'both', 'real' or 'cloud', got "
                         f"{kind!r}")
    p = lin.poles()
    t = np.repeat(lin.times[:, None], p.shape[1], axis=1)
    scale = np.maximum(1.0, np.abs(lin.A).max(axis=(1, 2)))[:, None] \
        if p.shape[1] else 1.0
    nonzero = np.abs(p) > zero_tol * scale
    keep = np.ones_like(nonzero) if show_zero else nonzero
    nzero = int((~nonzero).sum() / max(len(lin), 1) + 0.5)
    if ax is None:
        ncol = 2 if kind == 'both' else 1
        fig, axes = plt.subplots(1, ncol, figsize=(5.5 * ncol, 4.2),
                                 squeeze=False)
        axes = list(axes[0])
    else:
        axes = list(np.atleast_1d(ax))
        fig = axes[0].figure
    want = {'both': ['real', 'cloud'], 'real': ['real'],
            'cloud': ['cloud']}[kind]
    if len(axes) < len(want):
        raise ValueError(f"kind={kind!r} needs {len(want)} axes")
    for a, what in zip(axes, want):
        if what == 'real':
            a.scatter(t[keep], p.real[keep], s=4, c='tab:blue',
                      alpha=0.6, linewidths=0)
            a.axhline(0.0, color='k', lw=0.6)
            a.set_xlabel('t (s)')
            a.set_ylabel('Re(pole) (1/s)')
        else:
            sc = a.scatter(p.real[keep], p.imag[keep], s=5, c=t[keep],
                           cmap='viridis', linewidths=0)
            a.axvline(0.0, color='k', lw=0.6)
            if keep.any():      # do not blow round-off up to full height
                span = max(np.abs(p.imag[keep]).max(),
                           0.05 * np.abs(p[keep]).max())
                a.set_ylim(-1.1 * span, 1.1 * span)
            a.set_xlabel('Re (1/s)')
            a.set_ylabel('Im (1/s)')
            fig.colorbar(sc, ax=a, label='t (s)')
        a.grid(True, alpha=0.3)
    head = title or f'frozen-time poles of {lin.name}'
    if not show_zero and nzero:
        head += f' ({nzero} zero poles per point not shown)'
    fig.suptitle(head, fontsize=10)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------
# Signals of one block along a response
# ---------------------------------------------------------------------------

@dataclass
class BlockTrajectory:
    """States, inputs and outputs of one block along a response.

    Arrays are (K, size): ``time``, ``states``, ``inputs``, ``outputs``.
    """
    name: str
    block: object
    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray

    def signal(self, label):
        """The column of an input or output of the block, by name."""
        b = self.block
        if label in b.input_labels:
            return self.inputs[:, b.input_labels.index(label)]
        if label in b.output_labels:
            return self.outputs[:, b.output_labels.index(label)]
        if label in b.state_labels:
            return self.states[:, b.state_labels.index(label)]
        raise KeyError(f"{label!r} is not a signal of block {self.name!r}")


def _find_leaf(asm, block):
    if isinstance(block, str):
        hits = [lf for lf in asm.leaves if lf.name == block
                or lf.name.split('.')[-1] == block]
    else:
        hits = [lf for lf in asm.leaves if lf.sys is block]
    if len(hits) != 1:
        raise ValueError(f"block {block!r} is {'ambiguous' if hits else 'not'}"
                         f" a leaf of the system (leaves: "
                         f"{[lf.name for lf in asm.leaves]})")
    return hits[0]


def block_trajectory(sys, response, block, times=None, *, params=None,
                     trace=None):
    """Inputs, outputs and states of one leaf block along a response.

    Internal signals (the NFN's input ``x``, the plant's torque, ...) are
    recomputed from the response's states and inputs, as python-control
    computes them.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The (interconnected) system the response is a run of.
    response : control.TimeResponseData
    block : str or control.NonlinearIOSystem
        The leaf block: its name (dotted path for nested interconnects) or
        the object.
    times : array_like, optional
        Default all the response's time points.

    Returns
    -------
    BlockTrajectory
    """
    _check_params(params)
    asm = _Assembly(sys, 'auto')
    lf = _find_leaf(asm, block)
    times, (Xs, Us) = _operating_points(sys, response, times, trace)
    asm.update_params(params)
    K = times.size
    ins, outs = np.empty((K, lf.ni)), np.empty((K, lf.no))
    for k in range(K):
        U, Y = asm.signals(times[k], Xs[k], Us[k])
        ins[k], outs[k] = U[lf.us], Y[lf.ys]
    return BlockTrajectory(lf.name, lf.sys, times, Xs[:, lf.xs], ins, outs)
