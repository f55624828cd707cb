"""Runs that go wrong stop with an exception that keeps the partial
response, on every backend."""

import math
import os
import signal
import threading
import time

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks.engine import compiled
import nfblocks.paper.scenarios as sc


def _grow(t, x, u, p, dx):
    dx[0] = p.rate * x[0]


def _unstable():
    return nfb.Block(_grow, None, inputs=0, outputs=['y'], states=['y'],
                     params={'rate': 1.0}, x0=[1.0], name='unstable')


@pytest.mark.parametrize('backend', ['compiled', 'scheduled',
                                     'python-control'])
def test_a_diverging_run_raises_with_the_partial_response(backend):
    import control as ct
    loop = ct.interconnect([_unstable()], outlist=['y'], name='grow')
    # within 5 s: the divergence, not the wall-time limit, stops the run
    with pytest.raises(nfb.SimulationDiverged, match='max_state') as info:
        nfb.simulate(loop, 30.0, backend=backend, max_state=1e6,
                     max_wall_time=5.0)
    err = info.value
    resp = err.response
    # |x| = e^t passes 1e6 at t = ln(1e6) = 13.8 s
    assert np.log(1e6) - 0.5 < err.time < np.log(1e6) + 0.5
    assert resp.time.size > 0 and resp.time[-1] <= err.time
    assert resp.backend == backend and not resp.success
    np.testing.assert_allclose(resp.states[0], np.exp(resp.time), rtol=1e-5)
    assert err.signals == ['unstable_y']


def test_non_finite_states_stop_the_run_even_without_a_bound():
    import control as ct
    loop = ct.interconnect([_unstable()], outlist=['y'], name='grow')
    with pytest.raises(nfb.SimulationDiverged):
        nfb.simulate(loop, 1000.0, backend='scheduled', max_state=None,
                     params={'rate': 2.0}, dt=1.0)


BACKENDS = ['compiled', 'scheduled', 'python-control']
STIFF = {'Lambda': 1e4, 'Kv': 1e5}      # RK45 then needs steps of ~1e-5 s


@pytest.mark.parametrize('backend', BACKENDS)
def test_max_nfev_stops_a_stiff_run_with_what_it_computed(backend):
    loop = sc.build(1, 'nfn', T=1.0).system
    with pytest.raises(nfb.SimulationTimeout, match='max_nfev') as info:
        nfb.simulate(loop, 1.0, params=STIFF, backend=backend,
                     max_nfev=20000, dt=1e-4)
    err = info.value
    resp = err.response
    assert 0 < resp.time[-1] <= err.time < 1.0
    # the compiled backend checks between CyRK calls of at most
    # SLICE_STEPS steps (of <= 12 evaluations each, with the initial-step
    # estimate), the others after every step
    over = 12 * compiled.SLICE_STEPS + 2 if backend == 'compiled' else 40
    assert 20000 < resp.nfev <= 20000 + over
    # the partial run is the beginning of the full one: the solvers' first
    # step depends on the span, so a run to another end agrees to the
    # solver's tolerance (rtol=1e-7), not to round-off
    ref = nfb.simulate(loop, resp.time, params=STIFF, backend=backend)
    np.testing.assert_allclose(resp.states, ref.states, rtol=1e-5,
                               atol=1e-7)


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_wall_time_limit_of_1s_stops_a_stiff_run_within_2s(backend):
    loop = sc.build(1, 'nfn', T=20.0).system
    nfb.simulate(loop, 0.01, backend=backend)     # built and compiled
    with pytest.raises(nfb.SimulationTimeout, match='max_wall_time') as info:
        nfb.simulate(loop, 20.0, params=STIFF, backend=backend,
                     max_wall_time=1.0)
    resp = info.value.response
    assert 1.0 <= resp.wall_time < 2.0
    assert resp.time[-1] < 20.0 and not resp.success


@pytest.mark.skipif(signal.getsignal(signal.SIGINT)
                    is not signal.default_int_handler,
                    reason="Python's default SIGINT handler is not installed "
                           "(e.g. a background job, where SIGINT is ignored)")
def test_ctrl_c_stops_a_compiled_run_with_what_it_computed():
    loop = sc.build(1, 'nfn', T=20.0).system
    nfb.simulate(loop, 0.01, backend='compiled')  # compiled beforehand
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(nfb.SimulationInterrupted) as info:
            nfb.simulate(loop, 20.0, params=STIFF, backend='compiled')
    finally:
        timer.cancel()
    resp = info.value.response
    assert 0 < resp.time[-1] < 20.0 and resp.backend == 'compiled'
    # Python's handler is back: a later Ctrl-C raises as usual
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ref = nfb.simulate(loop, resp.time, params=STIFF, backend='compiled')
    np.testing.assert_allclose(resp.states, ref.states, rtol=1e-5,
                               atol=1e-7)


@pytest.mark.skipif(signal.getsignal(signal.SIGINT)
                    is not signal.default_int_handler,
                    reason="Python's default SIGINT handler is not installed "
                           "(e.g. a background job, where SIGINT is ignored)")
@pytest.mark.parametrize('backend', ['compiled', 'compiled-inline'])
def test_ctrl_c_between_short_compiled_runs_is_never_dropped(backend):
    # each run ends within one CyRK slice: a Ctrl-C held during it must
    # still stop the script, not be swallowed when the slice finishes
    loop = sc.build(1, 'nfn', T=30.0).system
    nfb.simulate(loop, 0.01, backend=backend)
    for delay in (0.31, 0.43, 0.57):
        timer = threading.Timer(delay, os.kill, (os.getpid(), signal.SIGINT))
        start = time.perf_counter()
        timer.start()
        try:
            with pytest.raises(KeyboardInterrupt):
                while time.perf_counter() - start < 5.0:
                    nfb.simulate(loop, 30.0, backend=backend)
        finally:
            timer.cancel()
        assert time.perf_counter() - start < delay + 1.0


@pytest.mark.parametrize('backend', ['compiled', 'compiled-inline'])
def test_run_limits_hold_on_a_short_compiled_run(backend):
    loop = sc.build(1, 'nfn', T=30.0).system
    full = nfb.simulate(loop, 30.0, backend=backend)     # 22034 evaluations
    assert full.nfev > 20000
    with pytest.raises(nfb.SimulationTimeout, match='max_nfev') as info:
        nfb.simulate(loop, 30.0, backend=backend, max_nfev=2000)
    resp = info.value.response
    # one CyRK call of as many RK45 steps (6 evaluations) as the budget
    # pays for, plus the initial-step estimate (2) and the evaluations of
    # the steps it rejected
    accepted = (2000 // 6 + 1) * 6 + 2
    assert accepted <= resp.nfev <= accepted + 6 * 20
    assert resp.time[-1] < 30.0
    np.testing.assert_allclose(resp.states, full.states[:, :resp.time.size],
                               rtol=1e-5, atol=1e-7)
    with pytest.raises(nfb.SimulationTimeout, match='max_wall_time'):
        nfb.simulate(loop, 30.0, backend=backend, max_wall_time=1e-4)


class _Interrupt:
    def __call__(self, t):
        if t > 0.5:
            raise KeyboardInterrupt
        return np.zeros(2)


def test_ctrl_c_keeps_the_partial_response():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           disturbance=nfb.disturbance(nfb.FunctionSignal(
                               _Interrupt())))
    with pytest.raises(nfb.SimulationInterrupted) as info:
        nfb.simulate(loop, 2.0)
    resp = info.value.response
    assert isinstance(info.value, KeyboardInterrupt)
    assert 0.3 < resp.time[-1] <= 0.51
    # before t = 0.5 the disturbance is zero: the partial run is the run of
    # the loop without it
    plain = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    ref = nfb.simulate(plain, resp.time, backend='scheduled')
    np.testing.assert_allclose(resp.states, ref.states, rtol=1e-6,
                               atol=1e-9)


def _nan_after(t, x, u, p, dx):
    dx[0] = -x[0] if t < p.t_bad else math.nan


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('t_bad', [0.0, 0.3])
def test_non_finite_derivatives_stop_the_run_instead_of_hanging(backend,
                                                                t_bad):
    import control as ct
    blk = nfb.Block(_nan_after, None, inputs=0, outputs=['y'], states=['y'],
                    params={'t_bad': t_bad}, x0=[1.0], name='bad')
    loop = ct.interconnect([blk], outlist=['y'], name='nan_loop')
    with pytest.raises(nfb.SimulationError) as info:
        nfb.simulate(loop, 1.0, backend=backend, max_wall_time=20.0)
    err = info.value
    assert not isinstance(err, nfb.SimulationTimeout)
    resp = err.response
    assert resp.time.size == 0 or resp.time[-1] <= t_bad + 1e-9
    np.testing.assert_allclose(resp.states[0], np.exp(-resp.time),
                               rtol=1e-6)
