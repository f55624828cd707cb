"""Fixed-step explicit Runge-Kutta solvers: Simulink's ode1, ode2, ode4.

:class:`Euler` (ode1, order 1), :class:`Heun` (ode2, order 2) and
:class:`RK4` (ode4, the classical fourth-order method) are
:class:`scipy.integrate.OdeSolver` subclasses: they run in
:func:`scipy.integrate.solve_ivp` (``method=RK4``), in
:func:`control.input_output_response` (``solve_ivp_method=RK4``) and in
:func:`nfblocks.simulate` (``method='RK4'``, on the scipy backends).  One
base class, :class:`FixedStep`, does the stepping; each method is its
Butcher tableau.

The step ``h`` is the solver option ``max_step`` (the option solve_ivp
passes to every solver; there is no default).  The steps end at
``t0 + k h`` (computed so, not accumulated, so rounding does not drift),
except the last, which ends exactly at ``t_bound``: it is shorter when
``h`` does not divide the interval, and it absorbs a remainder below
:data:`MERGE` ``* h`` (rounding of ``(t_bound - t0) / h``) instead of
making a step of that length.  ``rtol`` and ``atol`` are accepted and
ignored (there is no error control: the error is set by ``h`` alone).

Each step evaluates the right-hand side once per stage, the first stage
being the derivative at the end of the previous step (the derivative at
the start is evaluated once, when the solver is made): ``nfev`` is
``1 + stages * steps``.  The derivative at the end of each step also
gives the dense output, the cubic Hermite interpolant of the states and
derivatives at both ends of the step (:class:`HermiteDenseOutput`).

Examples
--------
>>> import numpy as np
>>> from scipy.integrate import solve_ivp
>>> from nfblocks.engine.fixed_step import RK4
>>> sol = solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=RK4,
...                 max_step=0.1)
>>> sol.t.size, sol.nfev                     # 10 steps of 4 stages, plus 1
(11, 41)
>>> z = -0.1                                 # lam * h
>>> R = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
>>> bool(abs(sol.y[0, -1] - R**10) < 1e-15)
True
>>> solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0],
...           method=RK4)                       # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: method 'RK4' is a fixed-step method: give its step as ...
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.integrate import DenseOutput, OdeSolver

from .._checks import real

__all__ = ['FixedStep', 'Euler', 'Heun', 'RK4', 'HermiteDenseOutput',
           'integrate', 'SOLVERS', 'MERGE']

#: A last step shorter than this fraction of ``h`` is merged into the step
#: before it (it is rounding in ``(t_bound - t0) / h``, not a step).
MERGE = 1e-9


class FixedStep(OdeSolver):
    """Base class of the fixed-step explicit Runge-Kutta methods.

    A subclass gives its Butcher tableau (:attr:`A`, :attr:`B`, :attr:`C`)
    and :attr:`order`; nothing else.

    Parameters
    ----------
    fun : callable
        Right-hand side ``fun(t, y)``, returning an array of shape (n,).
    t0 : float
        Initial time.
    y0 : array_like, shape (n,)
        Initial state (real).
    t_bound : float
        End of the integration; ``t_bound < t0`` integrates backwards
        (steps of ``-h``).
    max_step : float
        The step ``h`` (finite, > 0); required.
    rtol, atol : optional
        Accepted (solve_ivp and :func:`nfblocks.simulate` pass them) and
        ignored: a fixed-step method controls no error.
    vectorized : bool, optional
        Only False.
    **extraneous
        Other solver options (``first_step``, ``jac``, ...): ignored, with a
        warning, as scipy's solvers do.

    Attributes
    ----------
    h : float
        The step (positive; the steps go in ``direction``).
    n_steps : int
        Steps from ``t0`` to ``t_bound``.
    f : ndarray
        The derivative at the current time.
    """

    #: Butcher tableau: the stage coefficients (lower triangular), the
    #: weights and the nodes.
    A: np.ndarray = NotImplemented
    B: np.ndarray = NotImplemented
    C: np.ndarray = NotImplemented
    #: Order of the method.
    order: int = NotImplemented

    def __init__(self, fun, t0, y0, t_bound, max_step=None, rtol=None,
                 atol=None, vectorized=False, **extraneous):
        name = type(self).__name__
        if vectorized:
            raise ValueError(f"method {name!r} takes vectorized=False only")
        if extraneous:
            warnings.warn(f"method {name!r} is a fixed-step method; these "
                          f"options have no effect: "
                          f"{', '.join(sorted(extraneous))}", stacklevel=3)
        self.h = self.step_of(max_step)
        super().__init__(fun, t0, y0, t_bound, vectorized=False)
        self.t0 = t0
        span = abs(t_bound - t0) / self.h
        self.n_steps = 0 if t_bound == t0 else max(1, math.ceil(span - MERGE))
        self._k = 0                       # steps made
        self.f = self.fun(self.t, self.y)
        self.K = np.empty((len(self.B), self.n), dtype=self.y.dtype)
        self.y_old = self.f_old = None

    @classmethod
    def step_of(cls, max_step):
        """The step ``h`` a ``max_step`` gives (a ValueError or TypeError
        naming the method when it gives none)."""
        name = cls.__name__
        if max_step is None or (isinstance(max_step, (int, float, np.number))
                                and not isinstance(max_step, bool)
                                and math.isinf(max_step) and max_step > 0):
            raise ValueError(f"method {name!r} is a fixed-step method: give "
                             f"its step as max_step=... (a finite number > "
                             f"0), got {max_step!r}")
        return real(f"method {name!r}: max_step", max_step, positive=True)

    @classmethod
    def stages(cls, fun, t, y, f, t_new, K):
        """One step of the method: ``y`` at ``t_new`` from ``y`` at ``t``
        and ``f = fun(t, y)`` (``K``: room for the stages, shape
        (stages, n)).  The one place the tableau is applied: the solver's
        steps and :func:`integrate` both take it."""
        A, B, C = cls.A, cls.B, cls.C
        h = t_new - t
        K[0] = f
        for s in range(1, len(B)):
            ts = t_new if C[s] == 1 else t + C[s] * h
            K[s] = fun(ts, y + h * (A[s, :s] @ K[:s]))
        return y + h * (B @ K)

    def _step_impl(self):
        t, y = self.t, self.y
        k = self._k + 1
        t_new = self.t0 + self.direction * k * self.h
        if k >= self.n_steps or self.direction * (t_new - self.t_bound) >= 0:
            t_new = self.t_bound
        h = t_new - t
        if h == 0:
            return False, self.TOO_SMALL_STEP
        y_new = self.stages(self.fun, t, y, self.f, t_new, self.K)
        f_new = self.fun(t_new, y_new)
        self.y_old, self.f_old = y, self.f
        self.t, self.y, self.f = t_new, y_new, f_new
        self._k = k
        return True, None

    def _dense_output_impl(self):
        return HermiteDenseOutput(self.t_old, self.t, self.y_old, self.f_old,
                                  self.y, self.f)


class HermiteDenseOutput(DenseOutput):
    """The cubic Hermite interpolant of a step: states ``y_old``, ``y`` and
    derivatives ``f_old``, ``f`` at its ends ``t_old``, ``t``.

    It is exact when the solution is a cubic polynomial of time and the
    states at the ends are (:class:`RK4` on ``dy/dt = g(t)`` with ``g``
    quadratic, :class:`Heun` with ``g`` linear).
    """

    def __init__(self, t_old, t, y_old, f_old, y, f):
        super().__init__(t_old, t)
        h = t - t_old
        dy = y - y_old
        self.h, self.y_old = h, y_old
        # y(t_old + x h) = y_old + Q @ (x, x^2, x^3)
        self.Q = np.stack([h * f_old, 3 * dy - h * (2 * f_old + f),
                           h * (f_old + f) - 2 * dy], axis=1)

    def _call_impl(self, t):
        x = (t - self.t_old) / self.h
        powers = np.arange(1, 4)
        if t.ndim == 0:
            return self.y_old + self.Q @ (x ** powers)
        return self.y_old[:, None] + self.Q @ (x[None, :] ** powers[:, None])


class Euler(FixedStep):
    """Explicit Euler (Simulink's ode1): order 1, one stage.

    Examples
    --------
    >>> from scipy.integrate import solve_ivp
    >>> sol = solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=Euler,
    ...                 max_step=0.25)
    >>> bool(sol.y[0, -1] == 0.75 ** 4), sol.nfev
    (True, 5)
    """

    A = np.array([[0.0]])
    B = np.array([1.0])
    C = np.array([0.0])
    order = 1


class Heun(FixedStep):
    """Heun's method (Simulink's ode2, explicit trapezoidal rule): order 2,
    two stages.

    Examples
    --------
    >>> from scipy.integrate import solve_ivp
    >>> sol = solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=Heun,
    ...                 max_step=0.25)
    >>> bool(abs(sol.y[0, -1] - (1 - 0.25 + 0.25**2 / 2) ** 4) < 1e-15)
    True
    """

    A = np.array([[0.0, 0.0],
                  [1.0, 0.0]])
    B = np.array([0.5, 0.5])
    C = np.array([0.0, 1.0])
    order = 2


class RK4(FixedStep):
    """The classical Runge-Kutta method (Simulink's ode4): order 4, four
    stages.

    Examples
    --------
    >>> from scipy.integrate import solve_ivp
    >>> sol = solve_ivp(lambda t, y: [3 * t**2], (0.0, 1.0), [0.0],
    ...                 method=RK4, max_step=0.3, t_eval=[0.5, 0.95, 1.0])
    >>> [float(v) for v in sol.y[0].round(14)]   # t**3, exactly
    [0.125, 0.857375, 1.0]
    """

    A = np.array([[0.0, 0.0, 0.0, 0.0],
                  [0.5, 0.0, 0.0, 0.0],
                  [0.0, 0.5, 0.0, 0.0],
                  [0.0, 0.0, 1.0, 0.0]])
    B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
    C = np.array([0.0, 0.5, 0.5, 1.0])
    order = 4


def integrate(method, fun, t0, y0, t1, steps):
    """The state at ``t1`` after ``steps`` equal steps of a fixed-step
    method from ``y0`` at ``t0``, outside :func:`scipy.integrate.solve_ivp`
    (no dense output; ``stages`` evaluations of ``fun`` per step, none
    more), for a caller that steps a system itself, such as a
    co-simulation master between communication points.

    Parameters
    ----------
    method : str or FixedStep subclass
        ``'Euler'``, ``'Heun'``, ``'RK4'`` or the class.
    fun : callable
        ``fun(t, y)``.
    t0, t1 : float
    y0 : array_like
    steps : int
        Steps of ``(t1 - t0) / steps``; the step times are ``t0 + k h``.

    Examples
    --------
    >>> y = integrate('RK4', lambda t, y: -y, 0.0, [1.0], 1.0, 10)
    >>> z = -0.1
    >>> bool(abs(y[0] - (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)**10) < 1e-15)
    True
    """
    cls = SOLVERS[method] if isinstance(method, str) else method
    y = np.array(y0, dtype=float)
    h = (t1 - t0) / steps
    K = np.empty((len(cls.B), y.size))
    for k in range(steps):
        t = t0 + k * h
        y = cls.stages(fun, t, y, fun(t, y), t1 if k == steps - 1 else
                       t0 + (k + 1) * h, K)
    return y


#: The methods by name (``nfblocks.simulate(..., method='RK4')``).
SOLVERS = {'Euler': Euler, 'Heun': Heun, 'RK4': RK4}
