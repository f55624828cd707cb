"""simulate(events=...): solve_ivp's events, located on every scipy backend
and across breakpoints, against the crossing times of analytic
solutions."""

import math
import warnings

import control as ct
import numpy as np
import pytest

import nfblocks as nfb


def _osc(t, x, u, p, dx):
    dx[0] = x[1]
    dx[1] = -p.w ** 2 * x[0]


def _oscillator():
    """x0 = cos(w t), x1 = -w sin(w t) from x(0) = (1, 0)."""
    blk = nfb.Block(_osc, None, inputs=0, outputs=['p', 'v'], states=['p', 'v'],
                    params={'w': 1.0}, x0=[1.0, 0.0], name='osc')
    return ct.interconnect([blk], outlist=['osc.p'], outputs=['p'],
                           name='osc_loop')


def _position(t, x):
    return x[0]


@pytest.mark.parametrize('backend', ['auto', 'scheduled', 'python-control'])
def test_every_crossing_is_located_across_breakpoints(backend):
    loop = _oscillator()
    resp = nfb.simulate(loop, 10.0, events=_position, backend=backend,
                        breakpoints=[1.0, math.pi / 2 + 1e-3, 7.0])
    # cos t = 0 at pi/2 + k pi
    expect = math.pi / 2 + math.pi * np.arange(3)
    np.testing.assert_allclose(resp.t_events[0], expect, atol=1e-7)
    np.testing.assert_allclose(resp.x_events[0][:, 0], 0, atol=1e-7)
    np.testing.assert_allclose(resp.x_events[0][:, 1],
                               -np.sin(expect), atol=1e-6)
    assert resp.terminated_at is None and resp.time[-1] == 10.0
    # events never go to the compiled backend
    assert resp.backend != 'compiled'


def test_direction_and_a_terminal_count():
    loop = _oscillator()

    def falling(t, x):
        return x[0]
    falling.direction = -1
    falling.terminal = 2

    def rising(t, x):
        return x[0]
    rising.direction = 1
    resp = nfb.simulate(loop, 20.0, events=[falling, rising],
                        params={'w': 2.0})
    # cos 2t falls through zero at pi/4 + k pi and rises at 3 pi/4 + k pi;
    # the second fall ends the run
    t_end = math.pi / 4 + math.pi
    np.testing.assert_allclose(resp.t_events[0], [math.pi / 4, t_end],
                               atol=1e-7)
    np.testing.assert_allclose(resp.t_events[1], [3 * math.pi / 4],
                               atol=1e-7)
    assert resp.terminated_at == pytest.approx(t_end, abs=1e-7)
    assert resp.time[-1] <= t_end < resp.time[-1] + 0.01
    np.testing.assert_allclose(resp.states[0], np.cos(2 * resp.time),
                               atol=1e-6)


def test_an_event_that_is_zero_at_the_start_is_not_counted():
    loop = _oscillator()

    def velocity(t, x):
        return x[1]                     # zero at t = 0, then at k pi
    resp = nfb.simulate(loop, 4.0, events=velocity)
    np.testing.assert_allclose(resp.t_events[0], [math.pi], atol=1e-7)


def test_events_on_the_paper_loop():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    i = loop.state_labels.index('plant_q[0]')

    def q1_hits_half(t, x):
        return x[i] - 0.5
    q1_hits_half.terminal = True
    resp = nfb.simulate(loop, 10.0, events=q1_hits_half)
    (t_hit,), = resp.t_events
    assert resp.terminated_at == t_hit
    assert resp.x_events[0][0, i] == pytest.approx(0.5, abs=1e-9)
    # the trajectory up to the hit is the one of the run without events
    # (step for step, up to the last output point, where the run without
    # events clips its last step to end there)
    ref = nfb.simulate(loop, resp.time, backend='scheduled')
    np.testing.assert_allclose(resp.states[:, :-1], ref.states[:, :-1],
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(resp.states[:, -1], ref.states[:, -1],
                               rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize('bad, exc, phrase', [
    (3.0, TypeError, 'events must be a callable'),
    ([_position, 'x'], TypeError, r'events\[1\] must be a callable'),
])
def test_bad_events(bad, exc, phrase):
    with pytest.raises(exc, match=phrase):
        nfb.simulate(_oscillator(), 1.0, events=bad)


def test_compiled_refuses_events_and_solve_ivp_kwargs_events_are_events():
    loop = _oscillator()
    with pytest.raises(ValueError, match='does not locate events'):
        nfb.simulate(loop, 1.0, events=_position, backend='compiled')
    # python-control passes solve_ivp_kwargs to solve_ivp: events there
    # are events
    a = nfb.simulate(loop, 3.0, backend='scheduled',
                     solve_ivp_kwargs={'events': _position})
    b = nfb.simulate(loop, 3.0, backend='scheduled', events=_position)
    assert len(a.t_events[0]) > 0
    np.testing.assert_array_equal(a.t_events[0], b.t_events[0])


def test_bad_terminal():
    def ev(t, x):
        return x[0]
    ev.terminal = -1
    with pytest.raises(ValueError, match='terminal must be'):
        nfb.simulate(_oscillator(), 1.0, events=ev)


# ------------------------------------------- events through an algebraic loop
def _sawtooth_loop(nested=False):
    """A plant Block with a reset event that declares feedthrough it does
    not use, in a cycle with a python-control static controller: an
    algebraic loop by the declarations, which python-control's fixed-point
    evaluation resolves (the plant's output is its state)."""
    def rate(t, x, u, p, dx):
        dx[0] = u[0]

    def state(t, x, u, p, y):
        y[0] = x[0]

    def half(t, x, u, p, z):
        z[0] = x[0] - 0.5

    def reset(t, x, u, p, info):
        return nfb.EventResult(x=[0.0])

    plant = nfb.Block(rate, state, inputs=['u'], outputs=['y'],
                      states=['x'], name='plant', feedthrough=True,
                      events=nfb.Events(half, n=1, direction=1,
                                        update=reset))
    ctrl = ct.nlsys(None, lambda t, x, u, params: 1.0 + 0.0 * u,
                    inputs=['y'], outputs=['u'], name='ctrl')
    if nested:
        inner = ct.interconnect([ctrl], inplist=['ctrl.y'], inputs=['y'],
                                outlist=['ctrl.u'], outputs=['u'],
                                name='inner')
        return ct.interconnect([plant, inner], inplist=[],
                               outlist=['plant.y'], outputs=['y'],
                               name='nested')
    return ct.interconnect([plant, ctrl], inplist=[], outlist=['plant.y'],
                           outputs=['y'], name='sawtooth')


@pytest.mark.parametrize('backend', ['auto', 'python-control'])
def test_events_run_through_an_algebraic_loop(backend):
    # x' = 1, reset to 0 at x = 0.5: x(t) = t mod 0.5 (it raised a private
    # _AlgebraicLoop on every backend)
    t = np.linspace(0, 1.9, 39)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nfb.BackendNotice)
        r = nfb.simulate(_sawtooth_loop(), t, backend=backend)
    assert r.run_info.backend == 'python-control'
    assert np.allclose(r.outputs, np.mod(t, 0.5), atol=1e-9)
    assert np.allclose([e.time for e in r.block_events], [0.5, 1.0, 1.5],
                       atol=1e-9)


def test_events_through_a_nested_algebraic_loop_say_what_to_do():
    with pytest.raises(ValueError, match=r"the events of 'nested' need its "
                       r"signals, which run through an algebraic loop .* "
                       r"nested interconnect"):
        nfb.simulate(_sawtooth_loop(nested=True), np.linspace(0, 1, 3))
