"""Bad input across the public API: each case raises the documented
exception type with a message that names the argument, the value received
or what was expected."""

import re
import warnings

import numpy as np
import control as ct
import pytest

import nfblocks as nfb
import nfblocks.paper.scenarios as sc

nan = np.nan
arm = nfb.TwoLinkArm()
C = np.tile(np.linspace(-1, 1, 5), (2, 1))       # NFN centres, 2 joints
C3 = np.tile(np.linspace(-1, 1, 5), (3, 1))      # ... 3 joints


def _loop():
    return nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))


L = _loop()


def _other():
    return nfb.closed_loop(nfb.arm_plant(arm, name='p2'),
                           nfb.ctpd_controller(arm, name='c2'), name='o')


def _zeros(t):
    return [0.0, 0.0]


def _zeros3(t):
    return [0.0, 0.0, 0.0]


def _nan_after_03(t):
    return (np.array([nan if t > 0.3 else 0.0, 0.0]), np.zeros(2),
            np.zeros(2))


def _decay(t, x, u, p, dx):
    dx[0] = -p.rate * x[0]


def _own():
    """A loop of a user's own Block (params are checked for it too)."""
    import control as ct
    blk = nfb.Block(_decay, None, inputs=0, outputs=['y'], states=['y'],
                    params={'rate': 1.0}, x0=[1.0], name='own')
    return ct.interconnect([blk], outlist=['own.y'], outputs=['y'],
                           name='own_loop')


CASES = [
    ('arm m1 str', TypeError, "m1 must be a real number, got '2.5'",
     lambda: nfb.TwoLinkArm(m1='2.5')),
    ('arm m1 bool', TypeError, 'm1 must be a real number, got True',
     lambda: nfb.TwoLinkArm(m1=True)),
    ('arm m1 nan', ValueError, 'm1 must be finite, got nan',
     lambda: nfb.TwoLinkArm(m1=nan)),
    ('arm m1 neg', ValueError, 'm1 must be > 0, got -1.0',
     lambda: nfb.TwoLinkArm(m1=-1.0)),
    ('arm a2 zero', ValueError, 'a2 must be > 0, got 0.0',
     lambda: nfb.TwoLinkArm(a2=0.0)),
    ('arm g inf', ValueError, 'g must be finite, got inf',
     lambda: nfb.TwoLinkArm(g=np.inf)),
    ('planar sizes', ValueError, 'masses and lengths must have the same',
     lambda: nfb.PlanarArm(masses=[1, 1, 1], lengths=[1, 1])),
    ('planar masses str', TypeError, "masses[0] must be a real number, got '2.5'",
     lambda: nfb.PlanarArm(masses=['2.5', 1], lengths=[1, 1])),
    ('planar empty', ValueError, 'masses and lengths must have the same',
     lambda: nfb.PlanarArm(masses=[], lengths=[])),
    ('planar length neg', ValueError, 'lengths[1] must be > 0, got -1',
     lambda: nfb.PlanarArm(masses=[1, 1], lengths=[1, -1])),
    ('plant model', TypeError, 'model must meet the nfblocks.Manipulator',
     lambda: nfb.arm_plant('arm')),
    ('plant q0 size', ValueError, 'q0 must be a finite array of shape (2,)',
     lambda: nfb.arm_plant(arm, q0=[0, 0, 0])),
    ('plant q0 nan', ValueError, 'q0 must be a finite array of shape (2,)',
     lambda: nfb.arm_plant(arm, q0=[nan, 0])),
    ('ctpd Kp bool', TypeError, 'Kp must be a number or an array of numbers',
     lambda: nfb.ctpd_controller(arm, Kp=True)),
    ('ctpd Kp str', TypeError, 'Kp must be a number or an array of numbers',
     lambda: nfb.ctpd_controller(arm, Kp='3')),
    ('ctpd Kp neg', ValueError, 'Kp must be positive definite, got -100.0',
     lambda: nfb.ctpd_controller(arm, Kp=-100.0)),
    ('ctpd Kv 3 joints', ValueError, 'Kv must be a scalar, a vector of 2 diagonal',
     lambda: nfb.ctpd_controller(arm, Kv=[1, 2, 3])),
    ('ctpd Kp not pd', ValueError, 'Kp must be positive definite, got [[1, 2]',
     lambda: nfb.ctpd_controller(arm, Kp=[[1, 2], [2, 1]])),
    ('ctpd Kp nan', ValueError, 'Kp must be finite, got nan',
     lambda: nfb.ctpd_controller(arm, Kp=nan)),
    ('error Lambda 0', ValueError, 'Lambda must be positive definite, got 0.0',
     lambda: nfb.filtered_error(0.0)),
    ('error Lambda nan', ValueError, 'Lambda must be finite, got nan',
     lambda: nfb.filtered_error(nan)),
    ('error n 0', ValueError, 'n must be an integer >= 1, got 0',
     lambda: nfb.filtered_error(5.0, n=0)),
    ('error n float', TypeError, 'n must be an integer >= 1, got 2.5',
     lambda: nfb.filtered_error(5.0, n=2.5)),
    ('torque Kv neg', ValueError, 'Kv must be positive definite, got -20.0',
     lambda: nfb.torque_sum(-20.0)),
    ('robust kind', ValueError, "kind must be one of ('linear', 'tanh'",
     lambda: nfb.robust_term('cubic')),
    ('robust gain neg', ValueError, 'gain must be >= 0, got -1.0',
     lambda: nfb.robust_term('tanh', -1.0)),
    ('robust width 0', ValueError, 'width must be > 0, got 0.0',
     lambda: nfb.robust_term('tanh', 300.0, width=0.0)),
    ('sinusoid amp nan', ValueError, 'amplitude must be finite, got [nan, 1]',
     lambda: nfb.sinusoid_reference([nan, 1])),
    ('sinusoid omega str', TypeError, "omega must be a number or an array of numbers, got 'fast'",
     lambda: nfb.sinusoid_reference(1.0, 'fast')),
    ('sinusoid 3 vs n2', ValueError, 'amplitude must be a number or 2 numbers, got shape (3,)',
     lambda: nfb.sinusoid_reference([1, 1, 1], n=2)),
    ('disturbance 3', TypeError, 'signal must be a Signal or a callable, got 3',
     lambda: nfb.disturbance(3)),
    ('disturbance n 0', ValueError, 'n must be an integer >= 1, got 0',
     lambda: nfb.disturbance(nfb.FunctionSignal(_zeros), n=0)),
    ('nfn centres 1d', ValueError, 'centres must be an n x m array of',
     lambda: nfb.nfn_estimator(np.zeros(5), 10.0, bound=5.0)),
    ('nfn centres flat', ValueError, 'centres must be strictly increasing along',
     lambda: nfb.nfn_estimator(np.zeros((2, 5)), 10.0, bound=5.0)),
    ('nfn no bound', ValueError, "modification='hopping' requires bound (no",
     lambda: nfb.nfn_estimator(C, 10.0)),
    ('nfn Df neg', ValueError, 'Df must be > 0, got -1.0',
     lambda: nfb.nfn_estimator(C, -1.0, bound=5.0)),
    ('nfn Df nan', ValueError, 'Df must be finite, got nan',
     lambda: nfb.nfn_estimator(C, nan, bound=5.0)),
    ('nfn bound neg', ValueError, 'bound must be > 0, got -5.0',
     lambda: nfb.nfn_estimator(C, 10.0, bound=-5.0)),
    ('nfn modification', ValueError, 'modification must be one of (None',
     lambda: nfb.nfn_estimator(C, 10.0, modification='magic')),
    ('nfn W0 shape', ValueError, 'W0 must be an array of shape (2, 10, 5) or',
     lambda: nfb.nfn_estimator(C, 10.0, bound=5.0, W0=np.zeros(3))),
    ('nn n 0', ValueError, 'n must be an integer >= 1 (the number of joints), got 0',
     lambda: nfb.nn_estimator(0)),
    ('nn F neg', ValueError, 'F must be > 0, got -1.0',
     lambda: nfb.nn_estimator(2, -1.0)),
    ('loop plant', TypeError, 'plant must be a control.InputOutputSystem',
     lambda: nfb.closed_loop('plant', nfb.ctpd_controller(arm))),
    ('loop controller outputs', ValueError, 'controller must output fhat[0..1] (an',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.filtered_error())),
    ('loop 3-joint reference', ValueError, 'reference has 3 joints (outputs qd[0..2])',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm), reference=nfb.sinusoid_reference([1, 1, 1], n=3))),
    ('loop 3-joint nfn', ValueError, 'controller has 3 joints (outputs',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.nfn_estimator(C3, 10.0, bound=5.0))),
    ('loop 3-joint nn', ValueError, 'controller has 3 joints (outputs',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.nn_estimator(3))),
    ('loop 3-joint disturbance', ValueError, 'disturbance has 3 joints (outputs',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm), disturbance=nfb.disturbance(nfb.FunctionSignal(_zeros3), n=3))),
    ('loop Kv with ctpd', ValueError, 'Kv=-20 is the gain of the torque sum of',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm), Kv=-20)),
    ('loop robust with ctpd', ValueError, 'robust is only used with an estimator (a',
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm), robust='tanh')),
    ('loop duplicate names', ValueError, "the blocks must have distinct names; ['x']",
     lambda: nfb.closed_loop(nfb.arm_plant(arm, name='x'), nfb.ctpd_controller(arm, name='x'))),
    ('loop outputs unknown', ValueError, "outputs ['zz'] are not outputs of any",
     lambda: nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm), outputs=['zz'])),
    ('sim sys str', TypeError, 'sys must be a control.NonlinearIOSystem (a StateSpace',
     lambda: nfb.simulate('loop', 1.0)),
    ('sim no timepts', TypeError, 'simulate() needs timepts (a horizon or time',
     lambda: nfb.simulate(L)),
    ('sim T nan', ValueError, 'timepts must be a positive finite horizon',
     lambda: nfb.simulate(L, nan)),
    ('sim T neg', ValueError, 'timepts must be a positive finite horizon',
     lambda: nfb.simulate(L, -1.0)),
    ('sim T str', TypeError, 'timepts must be a horizon (s) or an array',
     lambda: nfb.simulate(L, 'long')),
    ('sim timepts nan', ValueError, 'timepts must be a horizon or at least two',
     lambda: nfb.simulate(L, [0, nan, 1])),
    ('sim timepts decreasing', ValueError, 'timepts must be a horizon or at least two',
     lambda: nfb.simulate(L, [0, 2, 1])),
    ('sim dt 0', ValueError, 'dt must be a positive finite number, got 0.0',
     lambda: nfb.simulate(L, 1.0, dt=0)),
    ('sim U nan', ValueError, 'inputs must be finite',
     lambda: nfb.simulate(L, 1.0, U=nan)),
    ('sim U shape', ValueError, 'inputs (U): Wrong shape (2, 5); give a scalar, 2 values',
     lambda: nfb.simulate(L, [0, 1, 2], U=np.zeros((2, 5)))),
    ('sim X0 size', ValueError, "determine size of X0: initial_state has 5 entries, 'closed_loop' 4 states",
     lambda: nfb.simulate(L, 1.0, X0=[0, 1, 0, 0, 0])),
    ('sim X0 nan', ValueError, 'initial_state must be finite',
     lambda: nfb.simulate(L, 1.0, X0=np.full(4, nan))),
    ('sim params list', TypeError, 'params must be a dict, got [1, 2]',
     lambda: nfb.simulate(L, 1.0, params=[1, 2])),
    ('sim params typo', ValueError, "params ['Kpp'] are not params of any block",
     lambda: nfb.simulate(L, 1.0, params={'Kpp': 1.0})),
    ('sim params str', TypeError, "block 'ctpd': Kp must be a number or an",
     lambda: nfb.simulate(L, 1.0, params={'Kp': 'a'})),
    ('sim params nan', ValueError, "block 'ctpd': Kp must be finite, got nan",
     lambda: nfb.simulate(L, 1.0, params={'Kp': nan})),
    ('sim params bool', TypeError, "block 'plant': masses must be a number or an array of numbers, got True",
     lambda: nfb.simulate(L, 1.0, params={'masses': True})),
    ('sim params masses size', ValueError, "block 'plant': masses must be a number or 2 numbers, got shape (3,)",
     lambda: nfb.simulate(L, 1.0, params={'masses': [1, 1, 1]})),
    ('sim backend', ValueError, "backend must be one of ('auto', 'compiled'",
     lambda: nfb.simulate(L, 1.0, backend='gpu')),
    ('sim method', ValueError, "solve_ivp_method must be one of ['BDF', 'DOP853', 'Euler', 'Heun', 'LSODA', 'RK23', 'RK4', 'RK45', 'Radau'] or an OdeSolver class, got 'ode45'",
     lambda: nfb.simulate(L, 1.0, method='ode45')),
    ('sim method twice', ValueError, 'ivp_method specified more than once',
     lambda: nfb.simulate(L, 1.0, method='RK45', solve_ivp_method='RK45')),
    ('sim rtol neg', ValueError, 'rtol must be > 0 and finite, got -1',
     lambda: nfb.simulate(L, 1.0, rtol=-1)),
    ('sim atol nan', ValueError, 'atol must be > 0 and finite, got nan',
     lambda: nfb.simulate(L, 1.0, atol=nan)),
    ('sim max_step 0', ValueError, 'max_step must be > 0, got 0',
     lambda: nfb.simulate(L, 1.0, max_step=0)),
    ('sim breakpoints nan', ValueError, 'breakpoints must be finite, got [nan]',
     lambda: nfb.simulate(L, 1.0, breakpoints=[nan])),
    ('sim max_state 0', ValueError, 'max_state must be a positive number or',
     lambda: nfb.simulate(L, 1.0, max_state=0)),
    ('sim max_wall_time bool', ValueError, 'max_wall_time must be a positive number or',
     lambda: nfb.simulate(L, 1.0, max_wall_time=True)),
    ('sim kwargs t_eval twice', ValueError, 't_eval specified more than once',
     lambda: nfb.simulate(L, 1.0, t_eval=[0, 1], solve_ivp_kwargs={'t_eval': [0, 1]})),
    ('sim kwargs events twice', TypeError, 'events given twice (as a keyword of simulate() and in',
     lambda: nfb.simulate(L, 1.0, events=lambda t, x: x[0], solve_ivp_kwargs={'events': lambda t, x: x[0]})),
    ('sim kwargs rtol twice', TypeError, 'rtol given twice',
     lambda: nfb.simulate(L, 1.0, rtol=1e-6, solve_ivp_kwargs={'rtol': 1e-6})),
    ('sim kwargs args', TypeError, "solve_ivp_kwargs: simulate() does not take 'args'",
     lambda: nfb.simulate(L, 1.0, solve_ivp_kwargs={'args': (1,)})),
    ('sim t_eval outside', ValueError, 'evaluation_times must lie within timepts, [0, 1] s, got [0, 2] s',
     lambda: nfb.simulate(L, 1.0, t_eval=[0, 2])),
    ('sim t_eval None', ValueError, "evaluation_times=None (the solver's own steps) is not taken",
     lambda: nfb.simulate(L, 1.0, t_eval=None)),
    ('sim unknown keyword', TypeError, 'simulate() got unrecognized keyword(s): Tf',
     lambda: nfb.simulate(L, 1.0, Tf=2.0)),
    ('sim discrete backend', ValueError, "backend='scheduled': 'dz' is a discrete-time system",
     lambda: nfb.simulate(ct.ss([[0.5]], [[1]], [[1]], [[0]], dt=0.1, name='dz'), 1.0, backend='scheduled')),
    ('sim discrete steps', ValueError, "Time steps `T` must be equal to sampling time: 0.2 s, 'dz' samples every 0.1 s",
     lambda: nfb.simulate(ct.ss([[0.5]], [[1]], [[1]], [[0]], dt=0.1, name='dz'), [0, 0.2, 0.4])),
    ('sim transfer function', TypeError, 'control.ss converts a transfer function',
     lambda: nfb.simulate(ct.tf([1], [1, 1]), 1.0)),
    ('sim output size', RuntimeError, "inconsistent size of outputs: system 'two' declares 2 outputs, its output function returned 1 value",
     lambda: nfb.simulate(ct.nlsys(lambda t, x, u, p: -x, lambda t, x, u, p: x[0], states=1, inputs=0, outputs=2, name='two'), 1.0)),
    ('sim events not callable', TypeError, 'events must be a callable event(t, x) or a',
     lambda: nfb.simulate(L, 1.0, events=3.0)),
    ('sim compiled events', ValueError, "backend='compiled' does not locate events",
     lambda: nfb.simulate(L, 1.0, backend='compiled', events=lambda t, x: x[0])),
    ('sim compiled kwargs', ValueError, 'the compiled backend takes no',
     lambda: nfb.simulate(L, 1.0, backend='compiled', solve_ivp_kwargs={'first_step': 1e-3})),
    ('sim timepts str', TypeError, "timepts must be a horizon (s) or an array of time points, got the string '1.0'",
     lambda: nfb.simulate(L, '1.0')),
    ('sim timepts 2-D', ValueError, 'timepts must be a 1-D array of time points, got shape (2, 2)',
     lambda: nfb.simulate(L, [[0, 1], [2, 3]])),
    ('sim max_nfev str', ValueError, "max_nfev must be a positive number or None, got '100'",
     lambda: nfb.simulate(L, 1.0, max_nfev='100')),
    ('sim horizon too long', MemoryError, 'timepts=1e+12 s at dt=0.01 s is 1e+14 time points, more than fit in memory',
     lambda: nfb.simulate(L, 1e12)),
    ('sim T twice', TypeError, 'multiple values for parameter `timepts` (via T)',
     lambda: nfb.simulate(L, 1.0, T=2.0)),
    ('lin response type', TypeError, 'response must be a control.TimeResponseData',
     lambda: nfb.linearize_along(L, 3.0)),
    ('lin other system', ValueError, 'the response does not give the states',
     lambda: nfb.linearize_along(L, nfb.simulate(_other(), 0.2))),
    ('lin times outside', ValueError, "times must lie in the response's range",
     lambda: nfb.linearize_along(L, nfb.simulate(L, 0.2), times=[5.0])),
    ('lin method', ValueError, "method must be one of ('auto', 'analytic'",
     lambda: nfb.linearize_along(L, nfb.simulate(L, 0.2), method='magic')),
    ('lin_at x size', ValueError, 'x must have 4 entries, got 1',
     lambda: nfb.linearize_at(L, 0.0, [0, 0])),
    ('sc scenario', ValueError, 'scenario must be one of [1, 2, 3, 4], got 5',
     lambda: sc.build(5, 'nfn')),
    ('sc controller', ValueError, 'controller for scenario 1 must be one of',
     lambda: sc.build(1, 'pid')),
    ('sc T neg', ValueError, 'T must be > 0, got -1',
     lambda: sc.build(1, 'nfn', T=-1)),
    ('sc T str', TypeError, "T must be a real number, got 'x'",
     lambda: sc.build(1, 'nfn', T='x')),
    ('sc dt nan', ValueError, 'dt must be finite, got nan',
     lambda: sc.build(1, 'nfn', dt=nan)),
    ('sweep settings', TypeError, 'settings must be a grid(...), samples(...)',
     lambda: nfb.sweep(L, 3, T=1.0)),
    ('sweep unknown param', ValueError, "params ['Kpp'] are not params of any block",
     lambda: nfb.sweep(L, nfb.grid(Kpp=[1, 2]), T=1.0)),
    ('grid empty', ValueError, "grid axis 'Kv' is empty",
     lambda: nfb.grid(Kv=[])),
    ('samples n 0', ValueError, 'n must be an integer >= 1 (the number of settings), got 0',
     lambda: nfb.samples(0, Kv=nfb.uniform(1, 2))),
    ('uniform bad', ValueError, 'uniform needs finite low <= high, got 2, 1',
     lambda: nfb.uniform(2, 1)),
    ('own block params typo', ValueError, "params ['rat'] are not params "
     "of any block of 'own_loop'; its blocks declare ['rate']",
     lambda: nfb.simulate(_own(), 1.0, params={'rat': 2.0})),
    ('own block params nan', ValueError,
     "block 'own': param 'rate' must be finite, got nan",
     lambda: nfb.simulate(_own(), 1.0, params={'rate': nan})),
    ('own block params numeric str list', TypeError,
     "block 'own': param 'rate' must be a number or an array of numbers, "
     "got ['2']", lambda: nfb.simulate(_own(), 1.0, params={'rate': ['2']})),
    ('paper horizon', ValueError, "T must be > 10 s (scenario 4's "
     "disturbance starts at 10 s)",
     lambda: nfb.paper.report.run_all(progress=False, T=5.0)),
    # numeric strings and bools are refused, not converted (one checker)
    ('nfn Df numeric str', TypeError, "Df must be a number or an array of "
     "numbers, got '1.8'", lambda: nfb.nfn_estimator(C, '1.8')),
    ('error Lambda numeric str', TypeError, "Lambda must be a number or an "
     "array of numbers, got '5'", lambda: nfb.filtered_error(Lambda='5')),
    ('block max_step numeric str', TypeError, "max_step of block 'own' must "
     "be a real number, got '0.1'",
     lambda: nfb.Block(_decay, None, inputs=0, outputs=0, states=1,
                       max_step='0.1', name='own')),
    ('robust gain list of str', TypeError, "gain must be a number or an "
     "array of numbers, got ['1', '2']",
     lambda: nfb.robust_term('tanh', ['1', '2'])),
    ('saturation none', ValueError, 'limits must have one entry per joint, '
     'got none', lambda: nfb.torque_saturation([])),
    # the arm's public methods refuse non-finite joint values
    ('arm inertia nan', ValueError, 'q must be finite, got [0, nan]',
     lambda: arm.inertia([0, nan])),
    ('arm forward tau inf', ValueError, 'tau must be finite, got [inf, 0]',
     lambda: arm.forward_dynamics([0, 0], [0, 0], tau=[np.inf, 0])),
    ('arm singular inertia', ValueError, 'the inertia matrix M(q) is '
     'singular at q = [0.0, 0.0] (condition number inf): a mass or length '
     'is too small beside the others (masses [1e-300, 1.0]',
     lambda: nfb.TwoLinkArm(m1=1e-300)),
    # an initial state is a vector of numbers (python-control flattens a
    # (2, 2) array silently; a row or a column is still taken)
    ('sim X0 2x2', ValueError, "initial_state must be a vector (or a single "
     "row or column) of 4 values, got shape (2, 2)",
     lambda: nfb.simulate(L, 0.1, initial_state=np.zeros((2, 2)))),
    ('sim X0 str', TypeError, "initial_state must be a real number, got "
     "'0'", lambda: nfb.simulate(L, 0.1, initial_state='0')),
    ('sim X0 list of str', TypeError, "initial_state must be a number or an "
     "array of numbers, got '0'",
     lambda: nfb.simulate(L, 0.1, initial_state=[[0, 0], '0'])),
    # a reference's check: its own params only, and a finite reference
    ('limits unknown param', ValueError, "params ['amp'] are not params of "
     "the reference 'reference'; it declares ['qd_amplitude', 'qd_offset', "
     "'qd_omega', 'qd_phase']",
     lambda: nfb.check_reference_limits(nfb.sinusoid_reference(), -2, 2,
                                        T=1.0, params={'amp': 5.0})),
    ('limits nan reference', ValueError, "reference 'reference': qd[0] is "
     "not finite (nan) at t = 0.301 s",
     lambda: nfb.check_reference_limits(nfb.function_reference(
         _nan_after_03, 2), -2, 2, T=1.0)),
    # FMU entry points (their broken-file cases: tests/test_fmu_broken.py)
    ('fmu missing file', ValueError, "the FMU '/nonexistent/arm.fmu' does "
     "not exist", lambda: nfb.fmu_plant('/nonexistent/arm.fmu')),
    ('fmu path type', ValueError, 'the FMU path must be a str or path-like',
     lambda: nfb.fmu_plant(3)),
    ('cosimulate missing file', ValueError, "the FMU '/nonexistent/arm.fmu' "
     "does not exist",
     lambda: nfb.cosimulate('/nonexistent/arm.fmu', [], 1.0, 0.1)),
]


def test_there_are_at_least_60_cases():
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize('name, exc, phrase, call', CASES,
                         ids=[c[0] for c in CASES])
def test_bad_input(name, exc, phrase, call):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')      # python-control's notices
        with pytest.raises(exc, match=re.escape(phrase)):
            call()
