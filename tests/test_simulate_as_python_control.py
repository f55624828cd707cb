"""nfblocks.simulate takes control.input_output_response's arguments with
their meanings: each case here is compared with python-control's own
answer on the same system (python-control's whole test files, routed
through simulate, are in test_python_control_suite.py)."""

import warnings

import numpy as np
import pytest
import control as ct

import nfblocks as nfb

PC_TOL = dict(rtol=1e-3, atol=1e-6)          # python-control's (scipy's)
T = np.linspace(0, 2, 21)


def lag2():
    """Two first-order lags in series: dx0 = -x0 + u0, dx1 = x0 - 2 x1."""
    return ct.nlsys(lambda t, x, u, p: np.array([-x[0] + u[0],
                                                 x[0] - 2 * x[1]]),
                    lambda t, x, u, p: x, states=2, inputs=1, outputs=2,
                    name='lag2')


def lag1():
    return ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs=1,
                    outputs=1, name='lag1')


def pc(sys, *args, **kw):
    return ct.input_output_response(sys, *args, **kw)


def test_python_controls_tolerances_give_python_controls_numbers():
    """At rtol 1e-3, atol 1e-6 on python-control's evaluation, simulate
    steps scipy's RK45 as solve_ivp does: the same numbers."""
    u = np.sin(T)
    ours = nfb.simulate(lag2(), T, u, [1, 0], backend='python-control',
                        **PC_TOL)
    theirs = pc(lag2(), T, u, [1, 0])
    np.testing.assert_allclose(ours.states, theirs.states, rtol=0,
                               atol=1e-12)
    # and nfblocks' own tolerances are closer to the exact solution of
    # dx0 = -x0 (u = 0): x0 = exp(-t)
    exact = np.exp(-T)
    tight = nfb.simulate(lag2(), T, 0.0, [1, 0])
    loose = pc(lag2(), T, 0.0, [1, 0])
    assert np.abs(tight.states[0] - exact).max() < 1e-7 < np.abs(
        loose.states[0] - exact).max()


@pytest.mark.parametrize('kw', [
    dict(), dict(transpose=True), dict(return_x=True),
    dict(return_states=True, transpose=True), dict(squeeze=True),
    dict(squeeze=False), dict(squeeze=False, transpose=True)])
@pytest.mark.parametrize('make', [lag1, lag2])
def test_layout_keywords_shape_the_response_as_python_control(make, kw):
    ours = nfb.simulate(make(), T, 1.0, 0.0, **kw, **PC_TOL)
    theirs = pc(make(), T, 1.0, 0.0, **kw)
    assert len(tuple(ours)) == len(tuple(theirs))
    for a, b in zip(ours, theirs):
        assert np.shape(a) == np.shape(b)
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    for name in ('outputs', 'states', 'inputs', 'time'):
        assert np.shape(getattr(ours, name)) == np.shape(getattr(theirs,
                                                                 name))
    assert ours.title == theirs.title == f'Input/output response for ' \
        f'{make().name}'


def test_list_forms_of_inputs_and_initial_state():
    sys = ct.nlsys(lambda t, x, u, p: -x + u[:3], None, states=3, inputs=4,
                   outputs=3, name='three')
    U = [np.sin(T), 2.0, np.vstack([np.cos(T), T])]     # 1 + 1 + 2 rows
    X0 = [np.array([1.0]), [[0.5, 0.25]]]                # flattened: 3
    ours = nfb.simulate(sys, T, U, X0, **PC_TOL)
    theirs = pc(sys, T, U, X0)
    np.testing.assert_allclose(ours.inputs, theirs.inputs, atol=1e-15)
    np.testing.assert_allclose(ours.inputs[1], 2.0)
    np.testing.assert_allclose(ours.states[:, 0], [1.0, 0.5, 0.25])
    np.testing.assert_allclose(ours.states, theirs.states, atol=1e-9)


@pytest.mark.parametrize('shape', [(2,), (2, 1), (1, 2)])
def test_an_initial_state_as_a_row_or_a_column_is_flattened(shape):
    # as python-control does; only arrays of two non-singleton axes (which
    # it flattens too) are refused as ambiguous
    X0 = np.array([1.0, 0.5]).reshape(shape)
    ours = nfb.simulate(lag2(), T, 0.0, X0, **PC_TOL)
    theirs = pc(lag2(), T, 0.0, X0)
    np.testing.assert_allclose(ours.states[:, 0], [1.0, 0.5])
    np.testing.assert_allclose(ours.states, theirs.states, atol=1e-9)


def test_a_short_initial_state_is_padded_with_zeros_and_warns():
    with pytest.warns(UserWarning, match='X0 too short; padding with zeros'):
        ours = nfb.simulate(lag2(), T, 0.0, [1])
    assert ours.states[:, 0].tolist() == [1.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter('error')                  # a zero last entry
        zero = nfb.simulate(lag2(), T, 0.0, [0])        # pads silently
    assert zero.states[:, 0].tolist() == [0.0, 0.0]
    # a scalar fills every state, as in python-control
    assert nfb.simulate(lag2(), T, 0.0, 2.0).states[:, 0].tolist() == [2, 2]


def test_aliases_and_the_legacy_x0():
    a = nfb.simulate(lag1(), T=T, U=1.0, X0=[0.5], return_x=True)
    b = nfb.simulate(lag1(), T, 1.0, [0.5])
    np.testing.assert_array_equal(a.states, b.states)
    assert len(tuple(a)) == 3 and len(tuple(b)) == 2
    with pytest.warns(PendingDeprecationWarning, match='alias `x0` is legacy'):
        c = nfb.simulate(lag1(), T, 1.0, x0=[0.5])
    np.testing.assert_array_equal(c.states, b.states)
    with pytest.raises(TypeError, match='unrecognized keyword'):
        nfb.simulate(lag1(), T, bogus=1)


def test_evaluation_times_start_the_run_at_timepts0():
    te = np.array([0.5, 1.0, 1.7])
    ours = nfb.simulate(lag1(), T, 1.0, [0.0], t_eval=te)
    np.testing.assert_array_equal(ours.time, te)
    np.testing.assert_allclose(ours.outputs, 1 - np.exp(-te), atol=1e-8)
    theirs = pc(lag1(), T, 1.0, [0.0], t_eval=te)
    np.testing.assert_allclose(ours.outputs, theirs.outputs, atol=1e-3)
    # in solve_ivp_kwargs, as python-control takes it too
    inner = nfb.simulate(lag1(), T, 1.0, [0.0],
                         solve_ivp_kwargs={'t_eval': te})
    np.testing.assert_array_equal(inner.outputs, ours.outputs)


@pytest.mark.parametrize('method', ['RK23', 'Radau', 'LSODA'])
def test_solve_ivp_kwargs_method_is_the_method(method):
    a = nfb.simulate(lag2(), T, 1.0, [1, 0], backend='scheduled',
                     solve_ivp_kwargs={'method': method})
    b = nfb.simulate(lag2(), T, 1.0, [1, 0], backend='scheduled',
                     solve_ivp_method=method)
    assert a.solver['method'] == method
    np.testing.assert_array_equal(a.states, b.states)
    # a scipy option goes to the solver: auto runs the scheduled backend
    c = nfb.simulate(lag2(), T, 1.0, [1, 0],
                     solve_ivp_kwargs={'method': method, 'first_step': 1e-4})
    assert c.backend == 'scheduled' and c.solver['first_step'] == 1e-4
    np.testing.assert_allclose(c.states, b.states, atol=1e-5)


def test_a_system_without_states_is_evaluated_at_the_time_points():
    gain = ct.nlsys(None, lambda t, x, u, p: 3 * u + t, inputs=1, outputs=1,
                    name='gain')
    ours = nfb.simulate(gain, T, np.cos(T))
    np.testing.assert_allclose(ours.outputs, 3 * np.cos(T) + T, atol=1e-15)
    np.testing.assert_array_equal(ours.outputs, pc(gain, T, np.cos(T)).outputs)
    assert ours.states.shape == (0, T.size) and ours.nfev == 0


def test_a_block_without_states_runs_on_every_backend():
    def out(t, x, u, p, y):
        y[0] = p.k * u[0] + t
    g = nfb.Block(None, out, inputs=['u'], outputs=['y'],
                  params={'k': 2.0}, name='g_static')
    for backend in ('compiled', 'scheduled', 'python-control'):
        resp = nfb.simulate(g, T, np.cos(T), params={'k': 3.0},
                            backend=backend)
        assert resp.backend == backend
        np.testing.assert_allclose(resp.outputs, 3 * np.cos(T) + T,
                                   atol=1e-15)


def test_a_system_declared_without_sizes_is_sized_by_its_arguments():
    free = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x[:1])
    assert free.nstates is None
    ours = nfb.simulate(free, T, [0, 1], X0=[0, 0])
    theirs = pc(free, T, [0, 1], X0=[0, 0])
    assert ours.states.shape == (2, T.size)
    assert ours.outputs.shape == theirs.outputs.shape == (1, T.size)
    np.testing.assert_allclose(ours.states, theirs.states, atol=1e-3)
    np.testing.assert_allclose(ours.states[1], 1 - np.exp(-T), atol=1e-8)


def test_a_discrete_time_system_steps_as_in_python_control():
    d = ct.ss([[0.5, 0.1], [0, 0.9]], [[1], [0.5]], [[1, 0]], [[0]], dt=0.1,
              name='dz')
    t = np.arange(0, 3.0, 0.1)
    ours = nfb.simulate(d, t, np.sin(t), [1, -1])
    theirs = pc(d, t, np.sin(t), [1, -1])
    np.testing.assert_array_equal(ours.outputs, theirs.outputs)
    np.testing.assert_array_equal(ours.states, theirs.states)
    assert ours.backend == 'python-control' and ours.nfev == t.size - 1
    # a horizon gives the grid of its sampling time
    assert np.allclose(np.diff(nfb.simulate(d, 1.0).time), 0.1)


def test_ignore_errors_returns_the_run_so_far():
    blowup = ct.nlsys(lambda t, x, u, p: x ** 2, None, states=1, inputs=0,
                      outputs=1, name='blowup')     # x = 1 / (1 - t)
    with pytest.raises(nfb.SimulationDiverged) as err:
        nfb.simulate(blowup, T, 0.0, [1.0])
    assert isinstance(err.value, RuntimeError)
    resp = nfb.simulate(blowup, T, 0.0, [1.0], ignore_errors=True)
    assert not resp.success and resp.message.startswith('solve_ivp failed: ')
    assert 0.9 <= resp.time[-1] <= 1 and resp.time.size < T.size
    before = resp.time < 0.95
    np.testing.assert_allclose(resp.states[0, before],
                               1 / (1 - resp.time[before]), rtol=1e-6)
    # the sixth positional argument, as in python-control
    assert not nfb.simulate(blowup, T, 0.0, [1.0], None, True).success


def test_a_list_of_systems_gives_a_list_of_responses():
    resps = nfb.simulate([lag1(), lag2()], T, 1.0, 0.0)
    assert isinstance(resps, ct.TimeResponseList) and len(resps) == 2
    assert [r.states.shape[0] for r in resps] == [1, 2]


def test_an_output_function_of_the_wrong_size_is_an_error():
    bad = ct.nlsys(lambda t, x, u, p: -x, lambda t, x, u, p: x[0], states=1,
                   inputs=1, outputs=2, name='bad')
    loop = ct.interconnect([bad, lag1()], connections=[['lag1.u[0]',
                                                        'bad.y[0]']],
                           inplist=['bad.u[0]'], outlist=['lag1.y[0]'],
                           check_unused=False)
    for sys in (bad, loop):
        for backend in ('auto', 'scheduled', 'python-control'):
            with pytest.raises(RuntimeError, match="inconsistent size of "
                               "outputs: system 'bad' declares 2 outputs, "
                               "its output function returned 1 value"):
                nfb.simulate(sys, T, backend=backend)


def test_the_backend_notice_is_said_once_per_loop_and_reason():
    """A Block in a loop with a python-control system that numba cannot
    compile: auto says once why it runs scheduled; a loop of python-control
    systems alone, or a chosen backend, says nothing."""
    def out(t, x, u, p, y):
        y[0] = 2 * u[0]
    g = nfb.Block(None, out, inputs=['u'], outputs=['y'], name='g_notice')
    loop = ct.interconnect([lag1(), g], connections=[['g_notice.u',
                                                      'lag1.y[0]']],
                           inplist=['lag1.u[0]'], outlist=['g_notice.y'])
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter('always')
        for _ in range(3):
            nfb.simulate(loop, T, 1.0)
        nfb.simulate(loop, T, 1.0, backend='scheduled')
        nfb.simulate(lag2(), T, 1.0)
    notices = [w for w in seen if issubclass(w.category, nfb.BackendNotice)]
    assert len(notices) == 1, [str(w.message) for w in notices]
    assert "block 'lag1'" in str(notices[0].message)
    assert 'pass backend= to choose one and silence this' in str(
        notices[0].message)


def test_a_block_that_declares_it_does_not_compile_runs_scheduled_silently():
    class Outside(nfb.Block):
        compilable = False            # say, its kernels call a C library

    def out(t, x, u, p, y):
        y[0] = 2 * u[0]
    g = Outside(None, out, inputs=['u'], outputs=['y'], name='outside')
    with warnings.catch_warnings():
        warnings.simplefilter('error', nfb.BackendNotice)
        resp = nfb.simulate(g, T, 1.0)
    assert resp.backend == 'scheduled'
    np.testing.assert_array_equal(resp.outputs, 2.0)


def test_decreasing_time_points_run_backwards_in_time():
    """dx/dt = -x + u + t, u = 0.5, x(2) = 1, integrated from t = 2 down
    to 0: x = t - 0.5 - 0.5 exp(2 - t), as python-control computes it."""
    sys = ct.nlsys(lambda t, x, u, p: -x + u + t, None, inputs=1, states=1,
                   name='back')
    tb = np.linspace(2, 0, 41)
    exact = tb - 0.5 - 0.5 * np.exp(2 - tb)
    resp = nfb.simulate(sys, tb, 0.5, [1.0], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(resp.time, tb)
    assert resp.backend == 'scheduled' and resp.segments == [(2.0, 0.0)]
    np.testing.assert_allclose(resp.outputs, exact, rtol=1e-8)
    theirs = pc(sys, tb, 0.5, [1.0])
    np.testing.assert_allclose(resp.outputs, theirs.outputs, rtol=1e-2)
    some = nfb.simulate(sys, tb, 0.5, [1.0], t_eval=[1.5, 0.5], rtol=1e-10,
                        atol=1e-12)
    np.testing.assert_allclose(some.outputs, exact[[10, 30]], rtol=1e-8)
    with pytest.raises(ValueError, match='integrates forward in time only'):
        nfb.simulate(sys, tb, backend='compiled')
