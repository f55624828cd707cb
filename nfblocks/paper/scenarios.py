"""The paper's four simulation scenarios (section 6) as data.

>>> import nfblocks.paper.scenarios as sc
>>> s = sc.build(1, 'nfn')
>>> s.system.nstates, s.T, s.timepts[:3].tolist()
(104, 30.0, [0.0, 0.01, 0.02])
>>> sorted(sc.CONTROLLERS[2])
['ctpd', 'ctpd_kp400', 'ctpd_no_disturbance', 'nfn', 'nfn_no_disturbance']

Settings fixed by the paper (section 6): a1 = a2 = 1 m, m1 = m2 = 1 kg,
no friction, q_d = [sin t, cos t], Kv = diag{20, 20}, Lambda = diag{5, 5},
NFN with m = 5 output partitions (centres Xf_1 = [-35, -15, 30, 75, 100],
Xf_2 = [10, 20, 75, 110, 170]: the only increasing ordering of the
paper's garbled rows), first-order sigmoid
terms (a, beta, gamma) = (0.5, 0.4, 0.3), Df = diag{1.8, 1.5}; one-layer NN
with (0.6, 0.5, 0.4) and F = 50; CT-PD Kp = 100 (also 400), Kv = 20;
v(t) = 300 e in scenarios 2–4 (with the restoring sign: the paper's
minus sign in eq. 18 would push against the error).

Readings (beyond the paper):

* initial state q(0) = dq(0) = 0, all weights zero, horizon 30 s, MSE the
  mean of e_i(t)^2 over the uniform output grid ``0, 0.01, ..., 30`` s;
* the robustifying term ``v = 300 e`` of section 6.2 is kept for the
  NFN in scenarios 3 and 4 (the paper says the NFN "was the same as in the
  previous experiments" and adds v in 6.2; nothing says it was removed);
* weight hopping is on, with ``M_fi = 2000`` N m and ``kappa = 10``
  on both joints (the paper gives no values; kappa is above the
  ``kappa_min`` that makes the bound forward invariant, 2.7 and 7.1).
  Under the ideal law the runs reach ``max |Xf_i W_il|`` of about 1140, so
  the bound is not reached and the runs are those of the ideal law (24);
  results.json gives the largest value of each run
  (``max_abs_projection``).  A bound below that (1000) makes hopping act:
  the report's ablation runs scenario 1 that way (joint-1 MSE about 15 %
  lower);
* scenario 4's disturbance ``10 + 5 sin(18 pi t)`` acts on both
  joints, as scenario 2's constant 20 does ("in both cases" read as both
  joints);
* the event windows for the window MSE are scenario 2: t >= 5 s, scenario
  3: t >= 5 s, scenario 4: 10 <= t <= 20 s (the disturbance
  itself acts for 10 <= t < 20 s); scenario 1 has none;
* "CT-PD seriously affected, the NFN only slightly" is judged by
  the rise of each controller's window MSE over its run without the event
  (scenario 2's undisturbed runs): it holds when CT-PD's rise is at least
  5 times the NFN's on every joint concerned (the factor is our choice;
  the report also prints the absolute window MSE of both).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .._checks import floats, real, window as checked_window
from ..models.arm import TwoLinkArm
from ..blocks.ctpd import ctpd_controller
from ..blocks.disturbances import Constant, Sinusoid, Window, disturbance
from ..blocks.loops import closed_loop
from ..blocks.nfn import nfn_estimator, nfn_model
from ..blocks.nn import nn_estimator
from ..blocks.plant import arm_plant
from ..blocks.robust import robust_term
from ..engine.fixed_step import SOLVERS as FIXED_STEP
from ..engine.simulation import DEFAULT_ATOL, DEFAULT_RTOL, simulate

__all__ = ['CONTROLLERS', 'PAPER_MSE', 'SETTINGS', 'SOLVERS', 'Reading',
           'Scenario', 'build', 'run', 'metrics', 'grid_points_per_step']

#: The controller runs of each scenario (section 6), in report order.
CONTROLLERS = {
    1: ('nfn', 'nn'),
    2: ('nfn', 'ctpd', 'ctpd_kp400', 'nfn_no_disturbance',
        'ctpd_no_disturbance'),
    3: ('nfn', 'ctpd'),
    4: ('nfn', 'ctpd'),
}

#: MSE values printed in the paper (section 6.1); the other scenarios give
#: figures only.
PAPER_MSE = {1: {'nfn': [0.0843, 0.0274], 'nn': [0.1526, 0.0443]}}

#: The settings of section 6 and our readings, as used by :func:`build`.
SETTINGS = {
    'arm': {'m1': 1.0, 'm2': 1.0, 'a1': 1.0, 'a2': 1.0, 'g': 9.8},
    'reference': 'q_d = [sin t, cos t]',
    'Kv': 20.0,
    'Lambda': 5.0,
    'nfn': {'centres': [[-35.0, -15.0, 30.0, 75.0, 100.0],
                        [10.0, 20.0, 75.0, 110.0, 170.0]],
            'Df': [1.8, 1.5], 'sigmoid': [0.5, 0.4, 0.3],
            'terms': 'first order (Lf = 10)',
            'modification': 'hopping', 'bound': 2000.0, 'kappa': 10.0},
    'nn': {'F': 50.0, 'sigmoid': [0.6, 0.5, 0.4]},
    'ctpd': {'Kp': 100.0, 'Kp_high': 400.0, 'Kv': 20.0},
    'robust_gain': 300.0,
    'disturbance': {'2': 'tau_d = 20 on both joints',
                    '3': 'none; m2: 1 -> 0.8 kg at t = 5 s',
                    '4': 'tau_d = 10 + 5 sin(18 pi t), 10 <= t < 20 s, '
                         'both joints'},
    'initial_state': 'q = dq = 0, weights zero',
    'T': 30.0,
    'dt': 0.01,
    'windows': {'1': None, '2': [5.0, 30.0], '3': [5.0, 30.0],
                '4': [10.0, 20.0]},
    'solver': 'RK45, rtol 1e-7, atol 1e-9, restarts at breakpoints, '
              'max_step = 1/90 s in scenario 4',
}

_WINDOWS = {1: None, 2: (5.0, 30.0), 3: (5.0, 30.0), 4: (10.0, 20.0)}

_DESCRIPTIONS = {
    1: 'no disturbance, v = 0: NFN vs one-layer NN',
    2: 'tau_d = 20 on both joints; NFN with v = 300 e vs CT-PD',
    3: 'load dropped: m2 from 1 to 0.8 kg at t = 5 s; NFN vs CT-PD',
    4: 'tau_d = 10 + 5 sin(18 pi t) for 10 <= t < 20 s; NFN vs CT-PD',
}


#: The integration methods a :class:`Reading` names, as keywords of
#: :func:`nfblocks.simulate`: ``'RK45'`` is ours (tight tolerances);
#: ``'ode45'`` is the same Dormand-Prince pair at Simulink's default
#: tolerances (relative 1e-3, absolute 1e-6) and its default largest step
#: (a fiftieth of the horizon); ``'Euler'``, ``'Heun'`` and ``'RK4'`` are
#: fixed-step methods (Simulink's ode1, ode2 and ode4) at the reading's
#: ``step``.
SOLVERS = {
    'RK45': {'method': 'RK45', 'rtol': DEFAULT_RTOL, 'atol': DEFAULT_ATOL},
    'ode45': {'method': 'RK45', 'rtol': 1e-3, 'atol': 1e-6},
    **{name: {'method': name} for name in FIXED_STEP},
}
_FIXED = tuple(FIXED_STEP)
_MEASURES = ('e', 'r')
_SAMPLINGS = ('grid', 'steps')


def grid_points_per_step(step, dt):
    """How many points of an output grid of spacing ``dt`` one ``step``
    spans (a whole number >= 1), or None when the step is not a multiple
    of ``dt``.

    Examples
    --------
    >>> grid_points_per_step(0.05, 0.01), grid_points_per_step(0.015, 0.01)
    (5, None)
    """
    k = round(step / dt)
    return k if k >= 1 and abs(k * dt - step) <= 1e-9 * step else None


@dataclass(frozen=True)
class Reading:
    """The settings section 6 leaves unstated: how a run starts, how it is
    integrated and what its MSE measures.

    The default is our reading: the arm at rest at zero, our RK45, the MSE
    of the position error ``e`` over the whole run on the output grid.

    Parameters
    ----------
    initial_state : (4,) sequence of float
        ``[q1, q2, dq1, dq2]`` at t = 0 (rad, rad/s); the estimator's
        weights start at zero either way.
    solver : str
        A key of :data:`SOLVERS`.
    step : float or None
        The step (s) of a fixed-step solver (required for those, None for
        the adaptive ones).
    mse_window : (float, float) or None
        The MSE's window ``[t_start, t_end]`` (s), cut at the horizon;
        None: the whole run.  The event windows of scenarios 2-4 are
        separate and kept.
    measure : {'e', 'r'}
        The signal whose mean square is taken: the position error
        ``e = q_d - q`` or the filtered error ``r = de + Lambda e``.
    sampling : {'grid', 'steps'}
        The error sampled on the output grid (every ``dt``), or, for a
        fixed-step solver, at its steps only (every ``step``, as
        Simulink logs a fixed-step run; ``step`` must then be a multiple
        of ``dt``).

    Examples
    --------
    >>> r = Reading(initial_state=[0.5, 0, 0, 0], solver='RK4', step=0.02,
    ...             mse_window=[0, 10], sampling='steps')
    >>> r.simulate_kwargs()
    {'method': 'RK4', 'max_step': 0.02}
    >>> Reading.from_dict(r.to_dict()) == r
    True
    >>> Reading().is_default()
    True
    """

    initial_state: tuple = (0.0, 0.0, 0.0, 0.0)
    solver: str = 'RK45'
    step: float | None = None
    mse_window: tuple | None = None
    measure: str = 'e'
    sampling: str = 'grid'

    def __post_init__(self):
        x0 = floats('initial_state', self.initial_state, finite=True)
        if x0.shape != (4,):
            raise ValueError(f"initial_state must be [q1, q2, dq1, dq2], "
                             f"got {self.initial_state!r}")
        object.__setattr__(self, 'initial_state', tuple(x0.tolist()))
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {sorted(SOLVERS)}, got "
                             f"{self.solver!r}")
        if self.solver in _FIXED:
            if self.step is None:
                raise ValueError(f"solver {self.solver!r} is a fixed-step "
                                 f"method: give its step")
            object.__setattr__(self, 'step',
                               real('step', self.step, positive=True))
        elif self.step is not None:
            raise ValueError(f"solver {self.solver!r} is adaptive: step "
                             f"must be None, got {self.step!r}")
        if self.mse_window is not None:
            w = checked_window('mse_window', self.mse_window)
            if w[0] < 0:
                raise ValueError(f"mse_window must start at t >= 0, got "
                                 f"{self.mse_window!r}")
            object.__setattr__(self, 'mse_window', w)
        if self.measure not in _MEASURES:
            raise ValueError(f"measure must be one of {list(_MEASURES)}, got "
                             f"{self.measure!r}")
        if self.sampling not in _SAMPLINGS:
            raise ValueError(f"sampling must be one of {list(_SAMPLINGS)}, "
                             f"got {self.sampling!r}")
        if self.sampling == 'steps' and self.solver not in _FIXED:
            raise ValueError("sampling='steps' needs a fixed-step solver "
                             "(the adaptive ones' steps are not returned)")

    def simulate_kwargs(self, T=None):
        """The keywords of :func:`nfblocks.simulate` for this reading's
        solver (``T``: the horizon, for ode45's largest step)."""
        kw = dict(SOLVERS[self.solver])
        if self.step is not None:
            kw['max_step'] = self.step
        elif self.solver == 'ode45':
            kw['max_step'] = (SETTINGS['T'] if T is None else T) / 50.0
        return kw

    def stride(self, dt):
        """Output-grid points per sample of the MSE (1 on the grid)."""
        if self.sampling == 'grid':
            return 1
        k = grid_points_per_step(self.step, dt)
        if k is None:
            raise ValueError(f"sampling='steps' needs a step that is a "
                             f"multiple of the output grid's {dt:g} s, got "
                             f"{self.step:g}")
        return k

    def is_default(self):
        """True for our reading (the package's default)."""
        return self == Reading()

    def to_dict(self):
        """The reading as JSON data (lists for the tuples)."""
        return {'initial_state': list(self.initial_state),
                'solver': self.solver, 'step': self.step,
                'mse_window': None if self.mse_window is None
                else list(self.mse_window),
                'measure': self.measure, 'sampling': self.sampling}

    @classmethod
    def from_dict(cls, data):
        """A reading from :meth:`to_dict`'s data (missing keys: ours)."""
        if not isinstance(data, dict):
            raise TypeError(f"a reading must be a dict, got {data!r}")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"a reading has no settings {unknown}; it has "
                             f"{sorted(cls.__dataclass_fields__)}")
        return cls(**data)

    def describe(self):
        """One line in words."""
        q1, q2, dq1, dq2 = self.initial_state
        solver = self.solver + (f' at step {self.step:g} s' if self.step
                                else '')
        window = ('the whole run' if self.mse_window is None else
                  f'{self.mse_window[0]:g} <= t <= {self.mse_window[1]:g} s')
        return (f"q(0) = [{q1:.4g}, {q2:.4g}] rad, dq(0) = [{dq1:.4g}, "
                f"{dq2:.4g}] rad/s; {solver}; MSE of {self.measure} over "
                f"{window}, sampled on the "
                f"{'output grid' if self.sampling == 'grid' else 'steps'}")


@dataclass(frozen=True)
class Scenario:
    """One controller run of one scenario, ready to simulate.

    Attributes
    ----------
    scenario : int
    controller : str
    system : control.InterconnectedSystem
        The closed loop.
    T : float
        Horizon (s).
    X0 : ndarray
        Initial state.
    timepts : ndarray
        Output grid (s), the grid the MSE is taken over.
    U : float
        External input (the loops without a disturbance block take tau_d as
        input; it is zero).
    window : (float, float) or None
        The event window of the window MSE, cut at the horizon T; None for
        scenario 1 and for a run that ends before its event starts.
    description : str
    extra : dict
        The build's other arguments, for the record.
    reading : Reading
        How the run starts (already in ``X0``), is integrated and measured
        (:meth:`simulate` and :func:`run` use it).
    """

    scenario: int
    controller: str
    system: object
    T: float
    X0: np.ndarray
    timepts: np.ndarray
    U: float = 0.0
    window: tuple | None = None
    description: str = ''
    extra: dict = field(default_factory=dict)
    reading: Reading = field(default_factory=Reading)

    def simulate(self, **kwargs):
        """Run :func:`nfblocks.simulate` on this scenario, with its
        reading's solver (``kwargs`` win)."""
        kw = self.reading.simulate_kwargs(self.T)
        kw.update(kwargs)
        return simulate(self.system, self.timepts, self.U, self.X0, **kw)


def _nfn(name='nfn', bound=None):
    p = SETTINGS['nfn']
    return nfn_estimator(p['centres'], p['Df'], sigmoid=tuple(p['sigmoid']),
                         modification=p['modification'],
                         bound=p['bound'] if bound is None else bound,
                         kappa=p['kappa'], name=name)


def _nn(name='nn'):
    p = SETTINGS['nn']
    return nn_estimator(2, p['F'], sigmoid=tuple(p['sigmoid']), name=name)


def build(scenario, controller, *, T=None, dt=None, tau_d=None,
          arm=None, bound=None, start_on_reference=False, reading=None):
    """Build one controller run of one of the paper's scenarios.

    Parameters
    ----------
    scenario : int
        1, 2, 3 or 4 (section 6.1–6.4).
    controller : str
        One of ``CONTROLLERS[scenario]``.
    T, dt : float, optional
        Horizon and output grid spacing (default 30 s and 0.01 s): the
        output grid runs from 0 to ``T``, its points ``dt`` apart, or
        slightly less where ``dt`` does not divide ``T`` (``T=1, dt=0.3``
        gives the points 0, 0.25, ..., 1).
    tau_d : float, optional
        Scenario 3 only: a constant disturbance kept on both joints, for
        the alternative reading of scenario 3 (default none).
    arm : TwoLinkArm, optional
        The true arm (default the paper's).
    bound : float, optional
        NFN runs only: the hopping bound ``M_fi`` (both joints) instead of
        ``SETTINGS['nfn']['bound']``, for ablations where hopping acts.
    start_on_reference : bool, optional
        Start the arm on the reference, ``q(0) = qd(0)``, ``dq(0) =
        dqd(0)``, instead of at rest at zero (our reading of the paper's
        unstated initial state): the check
        that the comparisons do not hinge on the start-up transient.
    reading : Reading, optional
        The unstated settings (initial state, solver, what the MSE
        measures); default ours, ``Reading()``.  Not together with
        ``start_on_reference`` (which is ``Reading(initial_state=[0, 1, 1,
        0])``).

    Returns
    -------
    Scenario

    Examples
    --------
    >>> s = build(2, 'ctpd_kp400')
    >>> s.system.nstates, s.window
    (4, (5.0, 30.0))
    """
    if scenario not in CONTROLLERS:
        raise ValueError(
            f"scenario must be one of {sorted(CONTROLLERS)}, got "
            f"{scenario!r}")
    if controller not in CONTROLLERS[scenario]:
        raise ValueError(
            f"controller for scenario {scenario} must be one of "
            f"{list(CONTROLLERS[scenario])}, got {controller!r}")
    if tau_d is not None:
        if scenario != 3:
            raise ValueError("tau_d applies to scenario 3 only")
        tau_d = real('tau_d', tau_d)
    T = real('T', SETTINGS['T'] if T is None else T, positive=True)
    dt = real('dt', SETTINGS['dt'] if dt is None else dt, positive=True)
    if bound is not None:
        if not controller.startswith('nfn'):
            raise ValueError("bound applies to the NFN runs only")
        bound = real('bound', bound, positive=True)
    arm = TwoLinkArm(**SETTINGS['arm']) if arm is None else arm
    if not isinstance(arm, TwoLinkArm):
        raise TypeError(
            f"arm must be a TwoLinkArm (the scenarios are the paper's "
            f"two-link runs), got {arm!r}")
    nominal = TwoLinkArm(**SETTINGS['arm'])
    schedule = [(5.0, arm.replace(m2=0.8))] if scenario == 3 else None
    if reading is None:
        reading = Reading()
    elif not isinstance(reading, Reading):
        raise TypeError(f"reading must be a Reading, got {reading!r}")
    if start_on_reference:              # qd(0) = [sin 0, cos 0], dqd(0)
        if not reading.is_default():
            raise ValueError("give start_on_reference or a reading, not "
                             "both")
        reading = Reading(initial_state=[0.0, 1.0, 1.0, 0.0])
    q0 = dq0 = None
    if any(reading.initial_state):
        q0, dq0 = list(reading.initial_state[:2]), \
            list(reading.initial_state[2:])
    if reading.sampling == 'steps':
        reading.stride(dt)          # the steps must fall on the grid
    plant = arm_plant(arm, schedule=schedule, q0=q0, dq0=dq0)

    dist = None
    if scenario == 2 and not controller.endswith('no_disturbance'):
        dist = disturbance(Constant(20.0))
    elif scenario == 3 and tau_d is not None:
        dist = disturbance(Constant(float(tau_d)))
    elif scenario == 4:
        dist = disturbance(Window(Constant(10.0) + Sinusoid(5.0, 18 * math.pi),
                                  10.0, 20.0))
    kind = controller.split('_')[0]
    Kv, Lam = SETTINGS['Kv'], SETTINGS['Lambda']
    if kind == 'nfn':
        robust = None if scenario == 1 else robust_term(
            'linear', SETTINGS['robust_gain'])
        system = closed_loop(plant, _nfn(bound=bound), disturbance=dist,
                             robust=robust,
                             Kv=Kv, Lambda=Lam,
                             name=f'scenario{scenario}_{controller}')
    elif kind == 'nn':
        system = closed_loop(plant, _nn(), disturbance=dist, Kv=Kv,
                             Lambda=Lam,
                             name=f'scenario{scenario}_{controller}')
    else:
        p = SETTINGS['ctpd']
        Kp = p['Kp_high'] if controller == 'ctpd_kp400' else p['Kp']
        system = closed_loop(plant, ctpd_controller(nominal, Kp, p['Kv']),
                             disturbance=dist, Lambda=Lam,
                             name=f'scenario{scenario}_{controller}')
    # the horizon ends at T, the points at most dt apart (dt itself when it
    # divides T, as the defaults do)
    n = max(1, math.ceil(T / dt - 1e-9))
    timepts = np.linspace(0.0, T, n + 1)
    window = _WINDOWS[scenario]
    if window is not None:
        window = (window[0], min(window[1], T)) if T > window[0] else None
    return Scenario(scenario, controller, system, T, system.x0.copy(),
                    timepts, 0.0, window, _DESCRIPTIONS[scenario],
                    {'tau_d': tau_d, 'bound': bound,
                     'start_on_reference': bool(start_on_reference)},
                    reading)


def _signal(resp, base):
    labels = resp.output_labels
    idx = [i for i, s in enumerate(labels) if s.startswith(base + '[')]
    return resp.outputs[idx]


def metrics(resp, window=None, reading=None):
    """MSE and other figures of a run.

    Parameters
    ----------
    resp : control.TimeResponseData
        With outputs ``e[i]`` and ``tau[i]`` (and ``r[i]`` for a reading
        that measures ``r``).
    window : (float, float), optional
        Event window for ``mse_window``.
    reading : Reading, optional
        What the MSE measures (signal, window of ``mse``, sampling); default
        ours: ``e`` over the whole run, on the output grid.

    Returns
    -------
    dict
        ``mse`` (per joint, over the reading's window: the whole grid by
        default), ``mse_window`` (over the event window, or None),
        ``max_abs_e`` (whole run: for joint 2 of the paper's runs this is
        the initial error e2(0) = 1), ``max_abs_e_window`` (or None),
        ``rms_tau``.

    Examples
    --------
    >>> import numpy as np, control as ct
    >>> t = np.linspace(0, 1, 5)
    >>> resp = ct.TimeResponseData(t, np.vstack([t, 2 * t, 0 * t, t]),
    ...     output_labels=['e[0]', 'e[1]', 'tau[0]', 'tau[1]'], issiso=False)
    >>> m = metrics(resp, (0.5, 1.0))    # e[0] = t at t = 0.5, 0.75, 1
    >>> m['mse_window'] == [(0.25 + 0.5625 + 1) / 3, 4 * (0.25 + 0.5625 + 1) / 3]
    True
    >>> late = Reading(mse_window=(0.5, 1))     # the same points
    >>> metrics(resp, reading=late)['mse'] == m['mse_window']
    True
    """
    window = None if window is None else checked_window('window', window)
    reading = Reading() if reading is None else reading
    e = _signal(resp, 'e')
    tau = _signal(resp, 'tau')
    if e.shape[0] == 0:
        raise ValueError("resp has no outputs named e[i]")
    t = resp.time
    y = e if reading.measure == 'e' else _signal(resp, reading.measure)
    if y.shape[0] == 0:
        raise ValueError(f"resp has no outputs named {reading.measure}[i]")
    sampled = np.zeros(t.size, dtype=bool)
    sampled[::reading.stride(t[1] - t[0]) if t.size > 1 else 1] = True

    def within(w):
        return sampled if w is None else sampled & (
            t >= w[0] - 1e-12) & (t <= w[1] + 1e-12)

    whole = within(reading.mse_window)
    if not whole.any():
        raise ValueError(f"the reading's mse_window {reading.mse_window} "
                         f"holds no sample of the run (0 to {t[-1]:g} s)")
    out = {
        'mse': np.mean(y[:, whole] ** 2, axis=1).tolist(),
        'mse_window': None,
        'max_abs_e': np.max(np.abs(e), axis=1).tolist(),
        'max_abs_e_window': None,
        'rms_tau': np.sqrt(np.mean(tau ** 2, axis=1)).tolist(),
    }
    if window is not None:
        sel = within(window)
        out['mse_window'] = np.mean(y[:, sel] ** 2, axis=1).tolist()
        out['max_abs_e_window'] = np.max(np.abs(e[:, sel]), axis=1).tolist()
    return out


def run(scenario, controllers=None, *, progress=True, backend='auto',
        **build_kwargs):
    """Run the controllers of one scenario.

    Parameters
    ----------
    scenario : int
    controllers : sequence of str, optional
        Default all of ``CONTROLLERS[scenario]``.
    progress : bool, optional
        Print progress to stderr.
    backend : str, optional
        The backend of :func:`nfblocks.simulate` (default ``'auto'``: compiled
        when numba compiles every block, else scheduled; the same MSE to
        round-off on every backend).
    **build_kwargs
        Passed to :func:`build` (``T``, ``dt``, ``tau_d``, ``arm``,
        ``reading``, ...).

    Returns
    -------
    dict
        ``{controller: {'scenario': Scenario, 'response': TimeResponseData,
        'metrics': dict, 'seconds': float}}``.
    """
    if scenario not in CONTROLLERS:
        raise ValueError(
            f"scenario must be one of {sorted(CONTROLLERS)}, got "
            f"{scenario!r}")
    controllers = CONTROLLERS[scenario] if controllers is None \
        else controllers
    results = {}
    for c in controllers:
        sc = build(scenario, c, **build_kwargs)
        t0 = _time.perf_counter()
        resp = sc.simulate(
            progress=f'scenario {scenario} {c:<20}' if progress else False,
            backend=backend)
        seconds = _time.perf_counter() - t0
        m = metrics(resp, sc.window, sc.reading)
        est = [s for s in sc.system.syslist if s.name == 'nfn']
        if est:
            model = nfn_model(est[0])
            start = sc.system.state_offset[sc.system.syslist.index(est[0])]
            W = resp.states[start:start + est[0].nstates]
            proj = np.array([np.abs(model.projections(w)).max()
                             for w in W.T])
            m['max_abs_projection'] = float(proj.max())
        results[c] = {'scenario': sc, 'response': resp, 'metrics': m,
                      'seconds': seconds, 'nfev': resp.nfev,
                      'backend': resp.backend}
    return results
