"""Runs that go wrong stop with an exception that keeps the partial
response, on every backend."""

import numpy as np
import pytest

import nfblocks as nfb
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
    with pytest.raises(nfb.SimulationDiverged, match='max_state') as info:
        nfb.simulate(loop, 30.0, backend=backend, max_state=1e6)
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


def test_max_nfev_stops_a_stiff_run_with_what_it_computed():
    loop = sc.build(1, 'nfn', T=1.0).system
    stiff = {'Lambda': 1e4, 'Kv': 1e5}
    with pytest.raises(nfb.SimulationTimeout, match='max_nfev') as info:
        nfb.simulate(loop, 1.0, params=stiff, backend='scheduled',
                     max_nfev=5000, dt=1e-4)
    resp = info.value.response
    assert 0 < resp.time[-1] < 1.0
    # the partial run is the beginning of the full one
    ref = nfb.simulate(loop, resp.time, params=stiff, backend='scheduled')
    np.testing.assert_allclose(resp.states, ref.states, rtol=1e-6,
                               atol=1e-9)


def test_max_wall_time_stops_a_run():
    loop = sc.build(1, 'nfn', T=1.0).system
    with pytest.raises(nfb.SimulationTimeout, match='max_wall_time') as info:
        nfb.simulate(loop, 1.0, params={'Lambda': 1e4, 'Kv': 1e5},
                     backend='scheduled', max_wall_time=0.2)
    assert info.value.response.time[-1] < 1.0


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
