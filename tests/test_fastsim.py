"""Tests for nfblocks.engine.scheduled: the scheduled evaluator must reproduce
python-control's InterconnectedSystem exactly (to round-off)."""

import warnings

import numpy as np
import pytest

import control as ct
from nfblocks.engine import scheduled as fs

RTOL = 1e-9


def assert_close(a, b, rtol=RTOL):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    assert np.max(np.abs(a - b), initial=0.0) <= rtol * scale


# --- blocks --------------------------------------------------------------

def _plant_upd(t, x, u, p):
    return np.array([x[1], -p['k'] * np.sin(x[0]) - p['c'] * x[1] + u[0]])


def make_plant(declare=True, outfcn=True, name='plant'):
    sys = ct.nlsys(_plant_upd, (lambda t, x, u, p: x) if outfcn else None,
                   states=['q', 'dq'], inputs=['tau'],
                   outputs=['q', 'dq'], name=name,
                   params={'k': 2.0, 'c': 0.1})
    if declare and outfcn:
        fs.declare_feedthrough(sys, False)
    return sys


def make_ref():
    return ct.nlsys(None, lambda t, x, u, p: np.array([np.sin(t), np.cos(t)]),
                    inputs=0, outputs=['qd', 'dqd'], name='ref')


def make_err():
    return ct.nlsys(
        None, lambda t, x, u, p: np.array([u[0] - u[2], u[1] - u[3]]),
        inputs=['qd', 'dqd', 'q', 'dq'], outputs=['e', 'de'], name='err')


def make_pi():
    return ct.ss([[0.]], [[1., 0.]], [[3.0]], [[20., 5.]],
                 inputs=['e', 'de'], outputs=['uc'], name='pi')


def make_adaptive():
    """A stateful nonlinear block with feedthrough from e only."""
    def upd(t, x, u, p):
        return p['gamma'] * u[0] * np.tanh(u[1]) - 0.01 * x
    def out(t, x, u, p):
        return np.array([x[0] * np.tanh(u[1])])
    sys = ct.nlsys(upd, out, states=['w'], inputs=['e', 'de'],
                   outputs=['ua'], name='adapt', params={'gamma': 4.0})
    fs.declare_feedthrough(sys, [[False, True]])
    return sys


def make_loop(declare=True):
    sumj = ct.summing_junction(inputs=['uc', 'ua', 'w'], output='tau',
                               name='sum')
    return ct.interconnect(
        [make_plant(declare), make_ref(), make_err(), make_pi(),
         make_adaptive(), sumj],
        inplist=['w'], inputs=['w'],
        outlist=['q', 'dq', 'e', 'tau', '-pi.e'],
        outputs=['q', 'dq', 'e', 'tau', 'mine'], name='loop')


def random_points(sys, n=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(0, 5), rng.normal(size=sys.nstates),
               rng.normal(size=sys.ninputs))


def scheduled_response(sys, *args, **kwargs):
    """python-control's input_output_response through the scheduled
    evaluator (the same solver call), or on ``sys`` itself when there is
    no schedule (an algebraic loop)."""
    fast = sys if isinstance(sys, fs.FastSystem) else \
        fs.compile_interconnect(sys, warn=True)
    target = sys if fast is None else fast
    if fast is not None:
        fast.rhs_count = 0
    res = ct.input_output_response(target, *args, **kwargs)
    res.nfev = fast.rhs_count if fast is not None else 1
    res.sim_path = 'python-control' if fast is None else 'scheduled'
    return res


def compare_response(sys, *args, **kwargs):
    ref = ct.input_output_response(sys, *args, **kwargs)
    res = scheduled_response(sys, *args, **kwargs)
    assert np.array_equal(ref.time, res.time)
    assert ref.output_labels == res.output_labels
    assert ref.input_labels == res.input_labels
    assert ref.state_labels == res.state_labels
    assert ref.sysname == res.sysname and ref.title == res.title
    if ref.x is not None:
        assert_close(res.states, ref.states)
    assert_close(res.outputs, ref.outputs)
    assert_close(res.inputs, ref.inputs)
    assert res.nfev > 0 or sys.nstates == 0
    return ref, res


# --- rhs / out equality ---------------------------------------------------

def test_rhs_out_equal_at_random_points():
    loop = make_loop()
    fast = fs.compile_interconnect(loop)
    assert isinstance(fast, fs.FastSystem)
    loop._update_params(None)
    for t, x, u in random_points(loop):
        assert_close(fast.rhs(t, x, u), loop._rhs(t, x, u), 1e-14)
        assert_close(fast.out(t, x, u), loop._out(t, x, u), 1e-14)


def test_each_output_function_called_once_per_rhs():
    calls = []
    def out(t, x, u, p):
        calls.append(1)
        return np.array([u[0] - u[2], u[1] - u[3]])
    err = ct.nlsys(None, out, inputs=['qd', 'dqd', 'q', 'dq'],
                   outputs=['e', 'de'], name='err')
    loop = ct.interconnect(
        [make_plant(), make_ref(), err, make_pi(),
         ct.summing_junction(inputs=['uc'], output='tau', name='sum')],
        outlist=['q'])
    fast = fs.compile_interconnect(loop)
    fast.rhs(0.0, np.ones(3))
    assert len(calls) == 1
    assert fast.rhs_count == 1
    calls.clear()
    loop._rhs(0.0, np.ones(3), np.zeros(0))
    assert len(calls) > 1            # python-control iterates


def test_schedule_order():
    fast = fs.compile_interconnect(make_loop())
    order = [n for n, kind in fast.schedule if kind == 'output']
    assert order.index('plant') < order.index('err')
    assert order.index('ref') < order.index('err')
    assert order.index('err') < order.index('pi') < order.index('sum')
    updates = [n for n, kind in fast.schedule if kind == 'update']
    assert updates == ['plant', 'pi', 'adapt']


# --- responses ------------------------------------------------------------

def test_response_equal_basic():
    loop = make_loop()
    T = np.linspace(0, 8, 401)
    compare_response(loop, T, 0.3 * np.sin(3 * T), [0.1, 0.0],
                     return_x=True)


def test_response_argument_forms():
    loop = make_loop()
    T = np.linspace(0, 4, 201)
    # aliases, list input, padded X0, solver settings, t_eval, squeeze
    with pytest.warns(UserWarning, match='padding'):
        compare_response(loop, T=T, U=[0.5], X0=[0.2], return_x=True,
                         solve_ivp_method='LSODA',
                         solve_ivp_kwargs={'rtol': 1e-8, 'atol': 1e-10})
    compare_response(loop, T, 0.0, 0.0, t_eval=T[::7])
    ref, res = compare_response(loop, T, 0.0, [0.1, 0.2, 0.0, 0.0],
                                evaluation_times=None)
    assert len(res.time) < len(T) * 5
    compare_response(loop, T, 0.1, 0.0, squeeze=False, transpose=True)
    with pytest.raises(TypeError, match='unrecognized'):
        scheduled_response(loop, T, bogus=1)


def test_response_vector_input_and_gains():
    plant = make_plant()
    gain = ct.nlsys(None, lambda t, x, u, p: np.array([u[0] * u[1]]),
                    inputs=['a', 'b'], outputs=['tau'], name='prod')
    loop = ct.interconnect(
        [plant, gain],
        connections=[['prod.a', ('plant', 'q', -2.5)], ['prod.b', 'plant.dq'],
                     ['plant.tau', 'prod.tau']],
        inplist=['prod.b'], inputs=['extra'], outlist=['plant.q', 'prod.tau'],
        outputs=['q', 'tau'])
    T = np.linspace(0, 3, 151)
    compare_response(loop, T, np.cos(T), [0.5, 0.0])


def test_params_merge_like_python_control():
    loop = make_loop()
    T = np.linspace(0, 4, 101)
    for params in (None, {'k': 5.0}, {'gamma': 0.5, 'c': 1.0}):
        compare_response(loop, T, 0.0, [0.3, 0.0], params=params,
                         return_x=True)
    # interconnect-level params override block defaults
    loop2 = ct.interconnect(loop.syslist, inplist=['w'], inputs=['w'],
                            outlist=['q'], params={'k': 9.0, 'c': 0.1,
                                                   'gamma': 4.0})
    compare_response(loop2, T, 0.0, [0.3, 0.0])
    fast = fs.compile_interconnect(loop2)
    ct_r = ct.input_output_response(loop2, T, 0.0, [0.3, 0.0])
    assert not np.allclose(ct_r.outputs, ct.input_output_response(
        loop, T, 0.0, [0.3, 0.0]).outputs[0])
    assert_close(ct.input_output_response(fast, T, 0.0, [0.3, 0.0]).outputs,
                 ct_r.outputs)


def test_nested_interconnect():
    inner = ct.interconnect(
        [make_err(), make_pi(), make_adaptive(),
         ct.summing_junction(inputs=['uc', 'ua'], output='tau', name='sum')],
        inplist=['err.qd', 'err.dqd', 'err.q', 'err.dq'],
        inputs=['qd', 'dqd', 'q', 'dq'],
        outlist=['sum.tau', 'err.e', 'err.q'],    # err.q: an input, passed on
        outputs=['tau', 'e', 'qcopy'], name='ctrl')
    outer = ct.interconnect([make_plant(), make_ref(), inner],
                            outlist=['q', 'e', 'qcopy', 'tau'],
                            outputs=['q', 'e', 'qcopy', 'tau'], name='outer',
                            check_unused=False)
    fast = fs.compile_interconnect(outer)
    assert fast is not None
    outer._update_params(None)
    for t, x, u in random_points(outer):
        assert_close(fast.rhs(t, x, u), outer._rhs(t, x, u), 1e-13)
        assert_close(fast.out(t, x, u), outer._out(t, x, u), 1e-13)
    T = np.linspace(0, 5, 251)
    compare_response(outer, T, 0.0, [0.3, 0.0], return_x=True,
                     params={'gamma': 2.0})
    # a compiled system nested in another interconnect is expanded again
    outer2 = ct.interconnect([make_plant(), make_ref(),
                              fs.compile_interconnect(inner)],
                             outlist=['q', 'tau'], check_unused=False)
    assert fs.compile_interconnect(outer2) is not None


def test_linear_interconnect_and_transfer_function():
    tf = ct.tf([2.0, 1.0], [1.0, 3.0, 2.0], inputs='e', outputs='uc',
               name='tf')
    ss_plant = ct.ss([[0, 1], [-2, -0.5]], [[0], [1]], [[1, 0]], [[0]],
                     inputs='tau', outputs='y', name='lin')
    err = ct.summing_junction(inputs=['r', '-y'], output='e', name='e')
    lin = ct.interconnect([tf, ss_plant, err], connections=[
        ['lin.tau', 'tf.uc'], ['tf.e', 'e.e'], ['e.y', 'lin.y']],
        inplist=['e.r'], inputs=['r'],
        outlist=['lin.y'], outputs=['y'])
    assert isinstance(lin, ct.LinearICSystem)
    T = np.linspace(0, 6, 301)
    compare_response(lin, T, np.sin(T), 0.0, return_x=True)
    # nested inside a nonlinear interconnect, with a direct-feedthrough D
    sat = ct.nlsys(None, lambda t, x, u, p: np.tanh(u), inputs=['y'],
                   outputs=['ys'], name='sat')
    top = ct.interconnect([lin, sat], inplist=['r'], inputs=['r'],
                          outlist=['ys'], outputs=['ys'])
    compare_response(top, T, np.sin(T), 0.0)


def test_stateout_block_and_duplicates():
    # outfcn=None: the outputs are the states, no declaration needed
    plant = make_plant(outfcn=False)
    k = ct.nlsys(None, lambda t, x, u, p: -3.0 * u, inputs=1, outputs=1,
                 name='k')
    loop = ct.interconnect(
        [plant, k, k], connections=[[(1, 0), 'plant.q'],
                                    ['plant.tau', (2, 0)],
                                    [(2, 0), (1, 0)]],
        outlist=['plant.q'], warn_duplicate=False, check_unused=False)
    # (python-control 0.10.2 keeps the same object twice in syslist)
    assert fs.compile_interconnect(loop) is not None
    T = np.linspace(0, 3, 101)
    compare_response(loop, T, 0.0, [0.4, 0.0])


def test_partial_feedthrough_block_evaluated_twice():
    # y0 = x (no feedthrough), y1 = 2 u0; u0 = tanh(y0) through another block
    blk = ct.nlsys(lambda t, x, u, p: -x + u[0:1],
                   lambda t, x, u, p: np.array([x[0], 2.0 * u[0]]),
                   states=1, inputs=['a'], outputs=['y0', 'y1'], name='blk')
    fs.declare_feedthrough(blk, [[False], [True]])
    th = ct.nlsys(None, lambda t, x, u, p: np.tanh(u) + 0.5, inputs=['i'],
                  outputs=['o'], name='th')
    integ = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=['v'],
                     outputs=['z'], name='integ')
    loop = ct.interconnect([blk, th, integ], connections=[
        ['th.i', 'blk.y0'], ['blk.a', 'th.o'], ['integ.v', 'blk.y1']],
        outlist=['blk.y1', 'integ.z'])
    fast = fs.compile_interconnect(loop)
    outputs = [n for n, k in fast.schedule if k == 'output']
    assert outputs.count('blk') == 2
    T = np.linspace(0, 3, 101)
    compare_response(loop, T, 0.0, [1.0, 0.0], return_x=True)


def test_safe_path_for_odd_return_shapes():
    plant = ct.nlsys(lambda t, x, u, p: [[x[1]], [-x[0] + u[0]]],
                     lambda t, x, u, p: x.reshape(-1, 1), states=2,
                     inputs=['tau'], outputs=['q', 'dq'], name='plant')
    plant.feedthrough = False
    ctrl = ct.nlsys(None, lambda t, x, u, p: [-u[0] - u[1]],
                    inputs=['q', 'dq'], outputs=['tau'], name='ctrl')
    loop = ct.interconnect([plant, ctrl], outlist=['q'])
    T = np.linspace(0, 3, 101)
    compare_response(loop, T, 0.0, [1.0, 0.0])


def test_discrete_time_and_static_systems():
    dplant = ct.nlsys(lambda t, x, u, p: 0.9 * x + 0.1 * u,
                      lambda t, x, u, p: x, states=1, inputs=['u'],
                      outputs=['y'], name='dp', dt=0.1)
    dplant.feedthrough = False
    gain = ct.nlsys(None, lambda t, x, u, p: -0.5 * u + 1.0, inputs=['y'],
                    outputs=['u'], name='g', dt=0.1)
    dl = ct.interconnect([dplant, gain], outlist=['y'])
    T = np.arange(0, 3, 0.1)
    compare_response(dl, T, 0.0, [2.0])
    static = ct.interconnect(
        [ct.nlsys(None, lambda t, x, u, p: u ** 2, inputs=['a'],
                  outputs=['b'], name='sq'),
         ct.nlsys(None, lambda t, x, u, p: u + 1, inputs=['b'],
                  outputs=['c'], name='inc')],
        inplist=['sq.a'], outlist=['inc.c'])
    compare_response(static, np.linspace(0, 1, 11), np.linspace(0, 1, 11))


def test_python_control_functions_accept_fastsystem():
    loop = make_loop()
    fast = fs.compile_interconnect(loop)
    x0, u0 = np.array([0.1, 0.0, 0.0, 0.0]), np.array([0.2])
    lin_ref = ct.linearize(loop, x0, u0)
    lin = ct.linearize(fast, x0, u0)
    for name in 'ABCD':
        assert_close(getattr(lin, name), getattr(lin_ref, name), 1e-12)
    assert fast.state_labels == loop.state_labels
    assert 'Schedule' in str(fast)


# --- algebraic loops and fallback -----------------------------------------

def test_undeclared_feedthrough_falls_back_with_notice():
    loop = make_loop(declare=False)       # plant: conservative full FT
    with pytest.warns(fs.AlgebraicLoopWarning, match='algebraic loop'):
        assert fs.compile_interconnect(loop) is None
    T = np.linspace(0, 2, 51)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter('always')
        ref, res = compare_response(loop, T, 0.0, [0.2, 0.0])
    notices = [w for w in rec if issubclass(w.category,
                                            fs.AlgebraicLoopWarning)]
    assert len(notices) == 1 and len(str(notices[0].message).splitlines()) == 1
    assert 'plant' in str(notices[0].message)
    assert res.sim_path == 'python-control' and res.nfev > 0


def test_true_algebraic_loop_falls_back_to_python_control_error():
    half = ct.nlsys(None, lambda t, x, u, p: 0.5 * u + 1.0, inputs=['a'],
                    outputs=['b'], name='half')
    plus = ct.summing_junction(inputs=['b', 'w'], output='a', name='plus')
    integ = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=['b'],
                     outputs=['z'], name='integ')
    loop = ct.interconnect([half, plus, integ], inplist=['w'],
                           outlist=['z'])
    T = np.linspace(0, 1, 11)
    with pytest.raises(RuntimeError, match='algebraic loop'):
        ct.input_output_response(loop, T)
    with pytest.warns(fs.AlgebraicLoopWarning, match='half'):
        with pytest.raises(RuntimeError, match='algebraic loop'):
            scheduled_response(loop, T)


def test_feedthrough_declarations():
    blk = ct.nlsys(None, lambda t, x, u, p: u, inputs=2, outputs=2,
                   name='b')
    assert fs.feedthrough_matrix(blk).all()
    fs.declare_feedthrough(blk, np.eye(2, dtype=bool))
    assert (fs.feedthrough_matrix(blk) == np.eye(2, dtype=bool)).all()
    with pytest.raises(ValueError, match="'b'.*shape"):
        fs.declare_feedthrough(blk, [[True, False]])
    blk.feedthrough = 'yes'
    with pytest.raises(ValueError, match='feedthrough'):
        fs.feedthrough_matrix(blk)
    with pytest.raises(TypeError, match='NonlinearIOSystem'):
        fs.declare_feedthrough(3.0, True)
    with pytest.raises(TypeError, match='NonlinearIOSystem'):
        fs.compile_interconnect('loop')
    ss = ct.ss([[-1.0]], [[1.0, 0.0]], [[1.0]], [[0.0, 2.0]])
    assert fs.feedthrough_matrix(ss).tolist() == [[False, True]]
    # interconnect: output tau depends on input w only through 'sum'
    loop_ft = fs.feedthrough_matrix(make_loop())
    assert loop_ft.tolist() == [[False], [False], [False], [True], [False]]


def test_compile_params_are_defaults_for_later_calls():
    loop = make_loop()
    T = np.linspace(0, 3, 61)
    fast = fs.compile_interconnect(loop, params={'k': 6.0})
    ref = ct.input_output_response(loop, T, 0.0, [0.3, 0.0],
                                   params={'k': 6.0})
    assert_close(scheduled_response(fast, T, 0.0, [0.3, 0.0]).outputs,
                 ref.outputs)
    ref2 = ct.input_output_response(loop, T, 0.0, [0.3, 0.0],
                                    params={'k': 6.0, 'c': 0.7})
    assert_close(scheduled_response(fast, T, 0.0, [0.3, 0.0],
                                    params={'c': 0.7}).outputs,
                 ref2.outputs)


# --- the bundled blocks ------------------------------------------------------

nfb = pytest.importorskip('nfblocks')


def _bundled_loops():
    """Loops that together use every bundled block kind."""
    from nfblocks.blocks.disturbances import Constant, Sinusoid, Window
    from nfblocks.blocks.nfn import nfn_estimator
    from nfblocks.blocks.nn import nn_estimator
    arm = nfb.TwoLinkArm()
    Xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    # NFN with hopping (the hop branch is hit at the random points of the
    # rhs tests: large weights), payload switch, robust
    # term, windowed disturbance
    plant = nfb.arm_plant(arm, schedule=[(0.2, arm.replace(m2=0.8))])
    est = nfn_estimator(Xf, [1.8, 1.5], bound=2000.0, kappa=10.0)
    dist = nfb.disturbance(Window(Constant(10.0) + Sinusoid(5.0, 18 * np.pi),
                                  0.1, 0.3))
    loop_a = nfb.closed_loop(plant, est, disturbance=dist,
                             robust=nfb.robust_term('linear', 300.0))
    # CT-PD drives the arm; an NN estimator runs alongside (output only);
    # the disturbance reaches the plant through a StateSpace filter
    ctpd = nfb.ctpd_controller(arm, Kp=100.0, Kv=20.0)
    nn = nn_estimator()
    raw = nfb.disturbance(Sinusoid(3.0, 2.0), outputs=['w[0]', 'w[1]'],
                          name='raw')
    filt = ct.ss(-5 * np.eye(2), 5 * np.eye(2), np.eye(2), np.zeros((2, 2)),
                 inputs=['w[0]', 'w[1]'], outputs=['tau_d[0]', 'tau_d[1]'],
                 name='filter')
    loop_b = ct.interconnect(
        [nfb.arm_plant(arm), nfb.sinusoid_reference(),
         nfb.filtered_error(5.0), ctpd, nn, raw, filt],
        outlist=['q[0]', 'q[1]', 'e[0]', 'tau[1]', 'fhat[0]', 'fhat[1]'],
        check_unused=False, name='loop_b')
    return {'nfn': loop_a, 'ctpd_nn_ss': loop_b}


@pytest.fixture(scope='module')
def bundled():
    return _bundled_loops()


@pytest.mark.parametrize('which', ['nfn', 'ctpd_nn_ss'])
def test_bundled_loops_equal_python_control(bundled, which):
    loop = bundled[which]
    assert fs.compile_interconnect(loop) is not None
    T = np.linspace(0, 0.4, 41)
    compare_response(loop, T, 0.0, 0.0, return_x=True,
                     solve_ivp_kwargs={'rtol': 1e-7, 'atol': 1e-9})


def test_simulate_uses_the_schedule(bundled):
    loop = bundled['nfn']
    T = np.linspace(0, 0.4, 41)
    res = nfb.simulate(loop, T, backend='scheduled')
    assert res.backend == 'scheduled'
    # the same integration with python-control's own evaluation of the
    # interconnect: equal to round-off
    ref = nfb.simulate(loop, T, backend='python-control')
    assert ref.backend == 'python-control' and ref.nfev == res.nfev
    assert_close(res.states, ref.states)


def test_block_kernels_are_called_in_the_schedule():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    fast = fs.compile_interconnect(loop)
    assert 'PT[' in fast.source and 'YB' in fast.source
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = rng.normal(size=loop.nstates)
        assert_close(fast.rhs(0.2, x, [0.0, 0.0]),
                     loop._rhs(0.2, x, np.zeros(2)), 1e-12)
        # a solver may pass a strided column of its states
        col = np.repeat(x[:, None], 3, axis=1)[:, 1]
        assert not col.flags['C_CONTIGUOUS']
        assert_close(fast.fast_rhs(0.2, col, np.zeros(2)),
                     loop._rhs(0.2, x, np.zeros(2)), 1e-12)


def test_fmu_plant_loop_equal_python_control():
    pytest.importorskip('fmpy')
    import nfblocks.fmu as nfmu
    try:
        fmu = nfmu.bundled_arm_fmu()
    except Exception as exc:          # no compiler to build the FMU
        pytest.skip(f"bundled FMU unavailable: {exc}")
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfmu.fmu_plant(fmu), nfb.ctpd_controller(arm))
    fast = fs.compile_interconnect(loop)
    assert fast is not None
    # the error block is not needed by the dynamics: not evaluated in rhs
    assert ('error', 'output') not in fast.schedule
    T = np.linspace(0, 0.3, 31)
    X0 = np.zeros(loop.nstates)
    X0[:2] = [0.2, -0.1]
    compare_response(loop, T, 0.0, X0, return_x=True,
                     solve_ivp_kwargs={'rtol': 1e-7, 'atol': 1e-9})
