"""The fixed-step methods of nfblocks.engine.fixed_step (Simulink's ode1,
ode2, ode4) as scipy OdeSolvers and as ``simulate`` methods: every value
checked here is derived (a stability polynomial, an exact solution, a step
count, a Hermite interpolant), not recorded from a run; the scenario-1
bounds are measured ones, with the measurement in the test's docstring."""

import math
import warnings

import numpy as np
import pytest
import control as ct
from scipy.integrate import solve_ivp

import nfblocks as nfb
from nfblocks.engine import fixed_step as fs
from nfblocks.engine.fixed_step import RK4, Euler, Heun

METHODS = {'Euler': Euler, 'Heun': Heun, 'RK4': RK4}
ORDER = {'Euler': 1, 'Heun': 2, 'RK4': 4}
STAGES = {'Euler': 1, 'Heun': 2, 'RK4': 4}


def stability(name, z):
    """The method's stability polynomial R(z): one step of y' = lam y
    multiplies y by R(lam h) (for a matrix A: by R(h A))."""
    terms = {'Euler': 2, 'Heun': 3, 'RK4': 5}[name]
    eye = np.eye(z.shape[0]) if np.ndim(z) == 2 else 1.0
    R, power = 0 * eye, eye
    for k in range(terms):
        R = R + power / math.factorial(k)
        power = power @ z if np.ndim(z) == 2 else power * z
    return R


def steps_of(span, h):
    """Steps a fixed-step solver makes over ``span``: whole steps, and one
    shorter last step unless the remainder is rounding (< MERGE * h)."""
    return max(1, math.ceil(span / h - fs.MERGE))


# -- dx/dt = lam x, as an nfblocks Block (kernel at module level) ----------

def lam_update(t, x, u, p, dx):
    dx[0] = p.lam * x[0]


def lam_block(max_step=math.inf):
    return nfb.Block(lam_update, None, inputs=[], outputs=['x'],
                     states=['x'], params={'lam': -1.0}, x0=[1.0],
                     max_step=max_step, name='lam')


def oscillator(w=2.0, c=0.3):
    """x'' + c x' + w^2 x = 0 as an nlsys: dX/dt = A X."""
    A = np.array([[0.0, 1.0], [-w * w, -c]])
    return A, ct.nlsys(lambda t, x, u, p: A @ x, None, states=2, inputs=0,
                       outputs=2, name='osc')


# -- the stepping: stability polynomials, order, step times, nfev ----------

@pytest.mark.parametrize('name', METHODS)
@pytest.mark.parametrize('backend', ['scheduled', 'python-control'])
def test_scalar_run_is_the_stability_polynomial(name, backend):
    """On dx/dt = lam x (a Block, lam a run-time param) the state at the
    k-th step end is R(lam h)^k x0."""
    lam, h, n = -3.0, 0.05, 20
    t = np.linspace(0.0, n * h, n + 1)
    resp = nfb.simulate(lam_block(), t, method=name, max_step=h,
                        params={'lam': lam}, backend=backend)
    expected = stability(name, lam * h) ** np.arange(n + 1)
    np.testing.assert_allclose(resp.states[0], expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize('name', METHODS)
def test_matrix_run_is_the_stability_polynomial_of_hA(name):
    """On dX/dt = A X (a damped oscillator: complex eigenvalues) n steps
    give R(h A)^n X0 (the matrix polynomial)."""
    A, sys = oscillator()
    h, n, X0 = 0.1, 30, np.array([1.0, -0.5])
    resp = nfb.simulate(sys, np.linspace(0, n * h, n + 1), 0, X0,
                        method=name, max_step=h, backend='scheduled')
    step = stability(name, h * A)
    expected = np.stack([np.linalg.matrix_power(step, k) @ X0
                         for k in range(n + 1)], axis=1)
    np.testing.assert_allclose(resp.states, expected, rtol=1e-12,
                               atol=1e-12 * np.abs(expected).max())


def _error(cls, fun, y0, T, exact, h):
    sol = solve_ivp(fun, (0.0, T), y0, method=cls, max_step=h)
    return np.abs(sol.y[:, -1] - exact).max()


@pytest.mark.parametrize('name', METHODS)
def test_observed_order_on_nonlinear_and_oscillating_problems(name):
    """Halving h divides the global error by 2**order: dx/dt = -x^2 (x = 1
    / (1 + t)) and the harmonic oscillator (x = cos t, v = -sin t)."""
    cls, order = METHODS[name], ORDER[name]
    problems = [
        (lambda t, y: -y * y, [1.0], 2.0, np.array([1 / 3])),
        (lambda t, y: np.array([y[1], -y[0]]), [1.0, 0.0], 2.0,
         np.array([math.cos(2.0), -math.sin(2.0)])),
    ]
    hs = [0.02, 0.01, 0.005] if name == 'Euler' else [0.1, 0.05, 0.025]
    for fun, y0, T, exact in problems:
        errs = [_error(cls, fun, y0, T, exact, h) for h in hs]
        rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        assert np.all(np.abs(rates - order) < 0.3), (name, errs, rates)


@pytest.mark.parametrize('name', METHODS)
@pytest.mark.parametrize('T, h, n', [
    (1.0, 0.3, 4),            # 3 whole steps and a last one of 0.1
    (1.0, 0.1, 10),
    (2.0, 0.01, 200),         # k h computed, not accumulated, for 200 k
    (0.07, 0.01, 7),          # 0.07 / 0.01 rounds to 7.000000000000001
    (2.7, 0.3, 9),            # 9.000000000000002
    (0.3 - 1e-13, 0.1, 3),    # a last step 1e-12 h short of h
    (0.3 + 1e-13, 0.1, 3),    # a remainder of 1e-12 h: merged
    (0.3 + 1e-6, 0.1, 4),     # a remainder of 1e-5 h: a step of its own
])
def test_step_times_and_nfev(name, T, h, n):
    """Steps end at t0 + k h, the last exactly at T (shortened when h does
    not divide T, merged when the remainder is below 1e-9 h: rounding);
    nfev is one evaluation at the start plus one per stage per step."""
    cls = METHODS[name]
    solver = cls(lambda t, y: -y, 0.0, [1.0], T, max_step=h)
    ends = []
    while solver.status == 'running':
        solver.step()
        ends.append(solver.t)
    assert solver.status == 'finished' and len(ends) == n
    assert steps_of(T, h) == n
    assert ends[:-1] == [0.0 + k * h for k in range(1, n)]
    assert ends[-1] == T
    assert solver.nfev == 1 + STAGES[name] * n
    # solve_ivp reports the solver's count; simulate counts the same calls
    sol = solve_ivp(lambda t, y: -y, (0.0, T), [1.0], method=cls,
                    max_step=h)
    assert sol.nfev == 1 + STAGES[name] * n and sol.t[-1] == T
    resp = nfb.simulate(lam_block(), [0.0, T], method=name, max_step=h,
                        backend='scheduled')
    assert resp.nfev == 1 + STAGES[name] * n


@pytest.mark.parametrize('name', METHODS)
def test_backwards_in_time(name):
    """t_bound < t0 steps by -h from t0, and is the stability polynomial
    with z = -lam h; simulate over decreasing time points does the same."""
    lam, h, t0 = -1.5, 0.3, 1.0
    solver = METHODS[name](lambda t, y: lam * y, t0, [1.0], 0.0,
                           max_step=h)
    ends = []
    while solver.status == 'running':
        solver.step()
        ends.append(solver.t)
    assert ends[:-1] == [t0 - k * h for k in range(1, 4)] and ends[-1] == 0.0
    lengths = -np.diff([t0] + ends)
    expected = np.prod([stability(name, -lam * s) for s in lengths])
    assert abs(solver.y[0] - expected) <= 1e-12 * expected
    resp = nfb.simulate(lam_block(), [t0, 0.0], method=name, max_step=h,
                        params={'lam': lam}, backend='scheduled')
    assert abs(resp.states[0, -1] - expected) <= 1e-12 * expected


# -- dense output ----------------------------------------------------------

def hermite(t, t0, y0, f0, t1, y1, f1):
    """The cubic Hermite interpolant, in its textbook basis."""
    x = (t - t0) / (t1 - t0)
    h = t1 - t0
    return ((2 * x**3 - 3 * x**2 + 1) * y0 + (x**3 - 2 * x**2 + x) * h * f0
            + (-2 * x**3 + 3 * x**2) * y1 + (x**3 - x**2) * h * f1)


@pytest.mark.parametrize('name', METHODS)
def test_dense_output_is_the_hermite_interpolant(name):
    """Between step ends, solve_ivp's t_eval values are the cubic Hermite
    interpolant of the states and derivatives at the ends of each step."""
    def fun(t, y):
        return np.array([-y[0] * y[0] + math.sin(t), y[0] - y[1]])
    h, T = 0.25, 1.1
    solver = METHODS[name](fun, 0.0, [1.0, 0.0], T, max_step=h)
    rows = []
    while solver.status == 'running':
        t_old, y_old = solver.t, solver.y.copy()
        solver.step()
        sol = solver.dense_output()
        ts = t_old + np.array([0.1, 0.5, 0.77]) * (solver.t - t_old)
        want = hermite(ts[None, :], t_old, y_old[:, None],
                       fun(t_old, y_old)[:, None], solver.t,
                       solver.y[:, None], fun(solver.t, solver.y)[:, None])
        np.testing.assert_allclose(sol(ts), want, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(sol(ts[1]), want[:, 1], rtol=1e-13)
        rows.append((ts, want))
    teval = np.concatenate([ts for ts, _ in rows])
    got = solve_ivp(fun, (0, T), [1.0, 0.0], method=METHODS[name],
                    max_step=h, t_eval=teval)
    np.testing.assert_allclose(got.y, np.hstack([w for _, w in rows]),
                               rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize('name, degree', [('Euler', 0), ('Heun', 1),
                                          ('RK4', 2)])
def test_dense_output_exact_for_the_polynomials_the_method_integrates(
        name, degree):
    """On dx/dt = g(t), a method is a quadrature rule: Euler the left
    rectangle (exact for constant g), Heun the trapezoid (linear g), RK4
    Simpson's rule (cubic g).  With g of degree <= 2 the solution is a
    cubic at most and the steps are exact, and the Hermite interpolant
    (exact values and derivatives at both ends) reproduces a cubic: so
    the dense output is exact everywhere, including the short last step."""
    coef = [1.0, -2.0, 3.0][:degree + 1]          # g = 1 - 2 t + 3 t^2

    def g(t, y):
        return [sum(c * t**k for k, c in enumerate(coef))]

    def x(t):
        return 0.5 + sum(c * t**(k + 1) / (k + 1) for k, c in
                         enumerate(coef))
    T, h = 1.3, 0.3
    teval = np.linspace(0, T, 53)
    sol = solve_ivp(g, (0, T), [0.5], method=METHODS[name], max_step=h,
                    t_eval=teval)
    np.testing.assert_allclose(sol.y[0], x(teval), rtol=1e-12, atol=1e-14)


def test_rk4_steps_are_exact_for_a_quartic_but_its_dense_output_is_not():
    """x = t^4 (g = 4 t^3): Simpson's rule is still exact, so RK4's step
    ends are; the cubic Hermite interpolant of a quartic is not, and its
    error is x''''/4! (t - a)^2 (t - b)^2 = (t - a)^2 (t - b)^2 exactly
    (the fourth derivative is the constant 24): h^4 / 16 at a midpoint."""
    h = 0.25
    ends = np.arange(0, 5) * h
    mids = ends[:-1] + h / 2
    sol = solve_ivp(lambda t, y: [4 * t**3], (0, 1.0), [0.0], method=RK4,
                    max_step=h, t_eval=np.sort(np.r_[ends, mids]))
    got = dict(zip(sol.t, sol.y[0]))
    for t in ends:
        assert abs(got[t] - t**4) < 1e-14
    for t in mids:
        np.testing.assert_allclose(t**4 - got[t], h**4 / 16, rtol=1e-10)


# -- simulate: backends, names, the step's source, errors ------------------

@pytest.mark.parametrize('name', METHODS)
def test_backends_agree_and_auto_runs_scheduled(name):
    """A Block loop from the package: the scheduled and python-control
    evaluations step the same solver through the same right-hand side;
    'auto' runs the scheduled backend (the compiled one runs CyRK's
    methods only), giving its numbers."""
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    h = 0.002 if name == 'Euler' else 0.005
    runs = {be: nfb.simulate(loop, 0.5, method=name, max_step=h,
                             backend=be)
            for be in ('scheduled', 'python-control', 'auto')}
    assert runs['auto'].backend == 'scheduled'
    np.testing.assert_array_equal(runs['auto'].states,
                                  runs['scheduled'].states)
    scale = np.abs(runs['scheduled'].states).max()
    np.testing.assert_allclose(runs['python-control'].states,
                               runs['scheduled'].states, rtol=0,
                               atol=1e-12 * scale)
    n = steps_of(0.5, h)
    assert all(r.nfev == 1 + STAGES[name] * n for r in runs.values())
    assert runs['auto'].solver['method'] == name
    assert runs['auto'].solver['max_step'] == h


def test_python_controls_own_response_takes_the_solver_class():
    """control.input_output_response with solve_ivp_method=RK4 (a class)
    and max_step in solve_ivp_kwargs gives simulate's numbers."""
    A, sys = oscillator()
    t = np.linspace(0, 3, 31)
    ours = nfb.simulate(sys, t, 0, [1, 0], method='RK4', max_step=0.07,
                        backend='python-control')
    theirs = ct.input_output_response(sys, t, 0, [1, 0],
                                      solve_ivp_method=RK4,
                                      solve_ivp_kwargs={'max_step': 0.07})
    np.testing.assert_allclose(ours.states, theirs.states, rtol=0,
                               atol=1e-14)


def test_names_aliases_and_the_class_give_one_run():
    A, sys = oscillator()
    t = np.linspace(0, 1, 11)
    runs = [nfb.simulate(sys, t, 0, [1, 0], max_step=0.03, **kw)
            for kw in (dict(method='Heun'), dict(solve_ivp_method='Heun'),
                       dict(solve_ivp_method=Heun),
                       dict(solve_ivp_kwargs={'method': 'Heun'}))]
    runs.append(nfb.simulate(sys, t, 0, [1, 0], method='Heun',
                             solve_ivp_kwargs={'max_step': 0.03}))
    for r in runs[1:]:
        np.testing.assert_array_equal(r.states, runs[0].states)


def test_a_blocks_max_step_is_the_step_and_an_explicit_one_wins():
    h_block, h = 0.04, 0.1
    resp = nfb.simulate(lam_block(max_step=h_block), 1.0, method='RK4',
                        backend='scheduled')
    assert resp.solver['max_step'] == h_block
    assert resp.nfev == 1 + 4 * steps_of(1.0, h_block)
    resp = nfb.simulate(lam_block(max_step=h_block), 1.0, method='RK4',
                        max_step=h, backend='scheduled')
    assert resp.nfev == 1 + 4 * steps_of(1.0, h)


def test_breakpoints_restart_the_step_grid():
    """Each interval between breakpoints starts its own grid: [0, 0.25]
    and [0.25, 1] at h = 0.1 are 3 + 8 steps (0.25 and 0.75 are not
    multiples of h), each with its own start evaluation; the state is the
    product of the stability polynomial over those step lengths."""
    lam, h = -2.0, 0.1
    resp = nfb.simulate(lam_block(), [0.0, 1.0], method='RK4', max_step=h,
                        params={'lam': lam}, breakpoints=[0.25],
                        backend='scheduled')
    n1, n2 = steps_of(0.25, h), steps_of(0.75, h)
    assert (n1, n2) == (3, 8)
    assert resp.nfev == (1 + 4 * n1) + (1 + 4 * n2)
    lengths = [h, h, 0.05] + [h] * 7 + [0.05]
    expected = np.prod([stability('RK4', lam * s) for s in lengths])
    assert abs(resp.states[0, -1] - expected) <= 1e-12 * expected


@pytest.mark.parametrize('name', METHODS)
def test_missing_step_is_an_error_before_anything_runs(name):
    calls = []

    def rhs(t, x, u, p):
        calls.append(t)
        return -x
    sys = ct.nlsys(rhs, None, states=1, inputs=0, outputs=1, name='lag')
    for kw in ({}, {'max_step': math.inf}, {'max_step': None}):
        with pytest.raises(ValueError, match=(
                rf"method '{name}' is a fixed-step method: give its step "
                rf"as max_step=")):
            nfb.simulate(sys, 1.0, 0, [1.0], method=name, **kw)
    assert calls == []
    with pytest.raises(ValueError, match=rf"method '{name}' is a fixed-"):
        solve_ivp(lambda t, y: -y, (0, 1), [1.0], method=METHODS[name])
    with pytest.raises(ValueError, match=rf"method '{name}': max_step must "
                                         rf"be > 0, got 0"):
        nfb.simulate(sys, 1.0, 0, [1.0], method=name, max_step=0)


@pytest.mark.parametrize('backend', ['compiled', 'compiled-inline'])
def test_compiled_backends_refuse_a_fixed_step_method(backend):
    with pytest.raises(ValueError, match=(
            rf"backend='{backend}' integrates with CyRK's methods .* not "
            rf"the fixed-step method 'RK4'; pass backend='scheduled'")):
        nfb.simulate(lam_block(), 1.0, method='RK4', max_step=0.1,
                     backend=backend)


def test_solver_options():
    """rtol and atol are accepted and change nothing; other options warn
    and are ignored (as scipy's solvers do); vectorized is refused."""
    fun = lambda t, y: -y                                   # noqa: E731
    base = solve_ivp(fun, (0, 1), [1.0], method=RK4, max_step=0.1)
    tol = solve_ivp(fun, (0, 1), [1.0], method=RK4, max_step=0.1,
                    rtol=1e-1, atol=1e-1)
    np.testing.assert_array_equal(base.y, tol.y)
    with pytest.warns(UserWarning, match='first_step'):
        solve_ivp(fun, (0, 1), [1.0], method=RK4, max_step=0.1,
                  first_step=1e-3)
    with pytest.raises(ValueError, match='vectorized=False only'):
        solve_ivp(fun, (0, 1), [1.0], method=RK4, max_step=0.1,
                  vectorized=True)


# -- the paper's scenario 1 --------------------------------------------------

@pytest.fixture(scope='module')
def scenario1():
    s = nfb.scenarios.build(1, 'nfn', T=2.0)
    ref = nfb.simulate(s.system, s.timepts, 0, s.X0, backend='scheduled')
    labels = s.system.output_labels
    rows = [labels.index(f'e[{i}]') for i in range(2)]
    return s, ref, rows


def _e_error(s, ref, rows, method, h):
    resp = nfb.simulate(s.system, s.timepts, 0, s.X0, method=method,
                        max_step=h, backend='scheduled')
    return np.abs(resp.outputs[rows] - ref.outputs[rows]).max()


def test_scenario1_rk4_agrees_with_rk45(scenario1):
    """Scenario 1 (NFN, T = 2 s) against the default adaptive RK45 run
    (rtol 1e-7: its e is within 3e-9 of a run at rtol 1e-11).  The loop's
    linearization has eigenvalues up to |lam| ~ 250 1/s, so h = 0.01 s puts
    |lam h| ~ 2.5, near the edge of RK4's stability region: the error is
    the pre-asymptotic one.  Measured max |e - e_RK45| (e starts at 1 rad):
    7.6e-3 rad at h = 0.01, 4.2e-4 at 0.005, 3.4e-5 at 0.0025 (fourth
    order, ratios 18 and 12).  Bounds: twice the measurements, and the
    ratio of one halving above 8 (third order, at least)."""
    s, ref, rows = scenario1
    e10 = _e_error(s, ref, rows, 'RK4', 0.01)
    e05 = _e_error(s, ref, rows, 'RK4', 0.005)
    assert e10 < 1.5e-2
    assert e05 < 1e-3
    assert e10 / e05 > 8


def test_scenario1_euler_is_worse_than_rk4(scenario1):
    """At h = 0.01 s Euler is unstable on this loop (|1 + lam h| > 1 for
    its eigenvalues near -60 +- 240j, while RK4's region holds them): it
    diverges where RK4 finishes.  At h = 0.002 s, stable for all three,
    the errors are ordered by the methods' orders (measured 1.4e-2, 1.4e-3
    and well under 1e-4)."""
    s, ref, rows = scenario1
    with pytest.raises(nfb.SimulationDiverged):
        nfb.simulate(s.system, s.timepts, 0, s.X0, method='Euler',
                     max_step=0.01, backend='scheduled')
    errs = {m: _e_error(s, ref, rows, m, 0.002)
            for m in ('Euler', 'Heun', 'RK4')}
    assert errs['Euler'] > 5 * errs['Heun'] > 5 * 5 * errs['RK4']
    assert errs['RK4'] < _e_error(s, ref, rows, 'RK4', 0.01)


def test_scenario1_backends_agree(scenario1):
    s, ref, rows = scenario1
    with warnings.catch_warnings():
        warnings.simplefilter('error', nfb.BackendNotice)
        runs = [nfb.simulate(s.system, 0.5, 0, s.X0, method='RK4',
                             max_step=0.01, backend=be)
                for be in ('scheduled', 'python-control', 'auto')]
    assert [r.backend for r in runs] == ['scheduled', 'python-control',
                                         'scheduled']
    scale = np.abs(runs[0].states).max()
    for r in runs[1:]:
        np.testing.assert_allclose(r.states, runs[0].states, rtol=0,
                                   atol=1e-12 * scale)
