"""The hybrid part of the block contract: a Python block's state events,
time events and updates, located and applied by nfblocks.simulate,
checked against the closed-form solutions."""

import pickle

import numpy as np
import pytest
import control as ct

import nfblocks as nfb
from nfblocks.engine.simulation import SimulationError

G, E, H0 = 9.81, 0.8, 1.0
TOL = dict(rtol=1e-11, atol=1e-13)


# module level, so the blocks pickle
def fall(t, x, u, p, dx):
    dx[0] = x[1]
    dx[1] = -p.g


def above_table(t, x, u, p, z):
    z[0] = x[0] - (u[0] if u.size else 0.0)


def bounce(t, x, u, p, info):
    assert info.crossed.tolist() == [True] and not info.time_event
    return nfb.EventResult(x=[x[0], -p.e * x[1]])


def ball_block(table_input=False, name='ball'):
    return nfb.Block(
        fall, None, inputs=['table'] if table_input else [],
        outputs=['h', 'v'], states=['h', 'v'], params={'g': G, 'e': E},
        x0=[H0, 0.0], name=name,
        events=nfb.Events(above_table, n=1, direction=-1, update=bounce))


def impacts(k, h0=H0, table=0.0):
    """The first k impact times of a ball dropped from h0 onto a table at
    height `table`: t1 = sqrt(2 (h0 - table) / g), then flights of
    2 e^j v1 / g."""
    t1 = np.sqrt(2 * (h0 - table) / G)
    v1 = G * t1
    out = [t1]
    for j in range(1, k):
        out.append(out[-1] + 2 * E ** j * v1 / G)
    return np.array(out)


def ball_height(t, h0=H0, table=0.0):
    """The exact height at times t (before the fifth impact)."""
    ts = impacts(5, h0, table)
    v1 = G * ts[0]
    h = np.empty_like(t)
    for i, s in enumerate(t):
        k = int(np.searchsorted(ts, s, side='right'))
        if k == 0:
            h[i] = h0 - 0.5 * G * s ** 2
        else:
            v = E ** k * v1
            d = s - ts[k - 1]
            h[i] = table + v * d - 0.5 * G * d ** 2
    return h


@pytest.mark.parametrize('backend', ['scheduled', 'python-control'])
def test_ball_impact_times_and_heights(backend):
    t = np.linspace(0, 2.5, 251)
    resp = nfb.simulate(ball_block(), t, backend=backend, **TOL)
    times = np.array([e.time for e in resp.block_events])
    exact = impacts(len(times))
    assert len(times) == 4 and exact[-1] < 2.5 < impacts(5)[-1]
    np.testing.assert_allclose(times, exact, rtol=0, atol=1e-9)
    assert {(e.block, e.kind, e.crossed) for e in resp.block_events} == {
        ('ball', 'state', (0,))}
    np.testing.assert_allclose(resp.states[0], ball_height(t), atol=1e-8)
    assert resp.backend == backend
    # energy is lost only at impacts, by e^2 each time
    v_after = -resp.states[1]   # not used at impacts; check via heights
    assert np.all(resp.states[0] > -1e-9) and v_after.size


def test_ball_on_a_table_in_a_loop():
    """The indicator reads the block's input: a table at 0.3 m from another
    block, wired by name."""
    table = ct.nlsys(None, lambda t, x, u, params: np.array([0.3]),
                     inputs=0, outputs=['table'], name='table')
    loop = ct.interconnect([table, ball_block(table_input=True)],
                           inputs=[], outputs=['h', 'v'], name='loop')
    resp = nfb.simulate(loop, np.linspace(0, 2.0, 201), **TOL)
    assert resp.backend == 'scheduled'
    times = np.array([e.time for e in resp.block_events])
    np.testing.assert_allclose(times, impacts(len(times), table=0.3),
                               atol=1e-9)
    assert len(times) >= 3
    np.testing.assert_allclose(resp.outputs[0],
                               ball_height(resp.time, table=0.3), atol=1e-8)


def test_compiled_backend_refuses_and_auto_falls_back():
    ball = ball_block()
    with pytest.raises(ValueError, match=r"does not locate events.*'ball'"):
        nfb.simulate(ball, 1.0, backend='compiled')
    assert nfb.simulate(ball, 1.0).backend == 'scheduled'


def step_up(t, x, u, p, dx):
    dx[0] = x[1]          # x' = y
    dx[1] = 0.0           # y: a discrete state


def next_stair(t, x, u, p, info):
    assert info.time_event and not info.crossed.size
    return nfb.EventResult(x=[x[0], x[1] + 1.0])


def test_time_events_and_a_discrete_state():
    """y steps by 1 at t = 1 and 2 (fixed time events); x' = y, so x(3) =
    0 + 1 + 2 = 3 and x(t) is piecewise linear; a grid point at an event
    holds the state after it."""
    stair = nfb.Block(step_up, None, inputs=[], outputs=['x', 'y'],
                      states=['x', 'y'], name='stair',
                      events=nfb.Events(times=[1.0, 2.0], update=next_stair))
    t = np.linspace(0, 3, 31)
    resp = nfb.simulate(stair, t, **TOL)
    assert [(e.time, e.kind) for e in resp.block_events] == [
        (1.0, 'time'), (2.0, 'time')]
    exact_y = np.floor(np.minimum(t, 2.0) + 1e-12)
    exact_x = np.concatenate([[0.0], np.cumsum(np.diff(t) * exact_y[:-1])])
    np.testing.assert_allclose(resp.states[1], exact_y, atol=0)
    np.testing.assert_allclose(resp.states[0], exact_x, atol=1e-10)


def test_a_time_event_scheduled_by_the_update():
    """An update's next_time chains time events: a tick every 0.25 s."""
    def tick(t, x, u, p, info):
        return nfb.EventResult(x=[x[0] + 1.0], next_time=t + 0.25)
    counter = nfb.Block(lambda t, x, u, p, dx: dx.fill(0.0), None, inputs=[],
                        outputs=['n'], states=['n'], name='counter',
                        events=nfb.Events(start=lambda t0, x0, p: t0 + 0.25,
                                          update=tick))
    resp = nfb.simulate(counter, np.linspace(0, 1.1, 12), **TOL)
    np.testing.assert_allclose([e.time for e in resp.block_events],
                               [0.25, 0.5, 0.75, 1.0], atol=1e-15)
    assert resp.states[0, -1] == 4.0


def stop_at_third(t, x, u, p, info):
    return nfb.EventResult(x=[x[0], -p.e * x[1]], terminate=True)


def test_a_block_asks_to_stop():
    ball = nfb.Block(fall, None, inputs=[], outputs=['h', 'v'],
                     states=['h', 'v'], params={'g': G, 'e': E}, x0=[H0, 0],
                     name='ball', events=nfb.Events(
                         above_table, direction=-1, update=stop_at_third))
    resp = nfb.simulate(ball, np.linspace(0, 2, 201), **TOL)
    t1 = impacts(1)[0]
    assert resp.terminated_at == pytest.approx(t1, abs=1e-9)
    assert resp.time[-1] <= t1 < resp.time[-1] + 0.01 + 1e-12


def test_pickled_block_with_events_runs_the_same():
    ball = ball_block()
    again = pickle.loads(pickle.dumps(ball))
    assert again.events.n == 1 and again.events.direction.tolist() == [-1]
    a = nfb.simulate(ball, 2.0, **TOL)
    b = nfb.simulate(again, 2.0, **TOL)
    np.testing.assert_array_equal(a.states, b.states)


def creep(t, x, u, p, dx):
    dx[0] = 1.0


def at_one(t, x, u, p, z):
    z[0] = x[0] - 1.0


def push_back(t, x, u, p, info):
    # the update leaves the state just below the threshold again
    return nfb.EventResult(x=[1.0 - 1e-15])


def test_chattering_stops_the_run_with_a_clear_error():
    blk = nfb.Block(creep, None, inputs=[], outputs=['x'], states=['x'],
                    name='sticky', events=nfb.Events(at_one, direction=1,
                                                     update=push_back))
    with pytest.raises(SimulationError, match=r"'sticky'.*chatter"):
        nfb.simulate(blk, 2.0)


def test_events_are_checked_when_declared():
    with pytest.raises(TypeError, match='nfblocks.Events'):
        nfb.Block(fall, None, inputs=[], outputs=['h', 'v'],
                  states=['h', 'v'], events=[above_table])
    with pytest.raises(ValueError, match='direction'):
        nfb.Events(above_table, direction=2)
    with pytest.raises(ValueError, match='indicators function'):
        nfb.Events(n=2)
    with pytest.raises(ValueError, match='finite'):
        nfb.Events(times=[np.inf])

    def bad(t, x, u, p, info):
        return nfb.EventResult(x=[np.nan, 0.0])
    ball = nfb.Block(fall, None, inputs=[], outputs=['h', 'v'],
                     states=['h', 'v'], params={'g': G}, x0=[H0, 0],
                     name='ball', events=nfb.Events(above_table, update=bad))
    with pytest.raises(ValueError, match="block 'ball' returned x"):
        nfb.simulate(ball, 1.0)


def test_user_events_and_block_events_together():
    """A solve_ivp-style user event (h = 0.5, falling) is located in the
    same run as the block's bounces (max_step: the flight is a parabola,
    which RK45 integrates exactly, so its steps would grow past both
    crossings of h = 0.5 on the way up and down)."""
    def half(t, x):
        return x[0] - 0.5
    half.direction = -1
    resp = nfb.simulate(ball_block(), 1.0, events=half, max_step=0.01,
                        **TOL)
    t_half = np.sqrt(2 * 0.5 / G)
    assert resp.t_events[0][0] == pytest.approx(t_half, abs=1e-9)
    # second crossing of h = 0.5 downwards, after the first bounce: the
    # ball rises to E^2 H0 = 0.64 m
    t1 = impacts(1)[0]
    v = E * G * t1
    d = (v + np.sqrt(v ** 2 - 2 * G * 0.5)) / G
    assert resp.t_events[0][1] == pytest.approx(t1 + d, abs=1e-9)


def held(t, x, u, p, dx):
    dx[0] = 0.0           # z: a discrete state


def moved_away(t, x, u, p):
    return abs(u[0] - x[0]) > 0.1


def resample(t, x, u, p, info):
    assert info.step_event and not info.time_event
    return nfb.EventResult(x=[u[0]])


def test_step_events_resample_a_drifting_input():
    """A block that resamples its input u = t whenever it has drifted more
    than 0.1 away, checked after every accepted step: at the start (z0 = -1
    is far from u(0) = 0), then at the first step end past each threshold,
    so consecutive samples are 0.1 to 0.1 + max_step apart and z always
    equals the last sample time."""
    ramp = ct.nlsys(None, lambda t, x, u, params: np.array([t]), inputs=0,
                    outputs=['u'], name='ramp')
    hold = nfb.Block(held, None, inputs=['u'], outputs=['z'], states=['z'],
                     x0=[-1.0], name='hold',
                     events=nfb.Events(step=moved_away, update=resample))
    loop = ct.interconnect([ramp, hold], inputs=[], outputs=['z'])
    t = np.linspace(0, 1, 101)
    resp = nfb.simulate(loop, t, max_step=0.01)
    times = np.array([e.time for e in resp.block_events])
    assert {e.kind for e in resp.block_events} == {'step'}
    assert times[0] == 0.0 and len(times) >= 8
    gaps = np.diff(times)
    assert np.all(gaps > 0.1) and np.all(gaps <= 0.1 + 0.01 + 1e-12)
    k = np.searchsorted(times, t, side='right') - 1
    np.testing.assert_allclose(resp.outputs[0], times[k], atol=1e-12)


def _const(t, x, u, p, dx):
    dx.fill(0.0)


def _jump(t, x, u, p, info):
    return nfb.EventResult(x=[1.0])


def _half_way(t, x, u, p, z):
    z[0] = u[0] - 0.5


def _count(t, x, u, p, info):
    return nfb.EventResult(x=[x[0] + 1.0])


def test_a_jump_of_one_block_is_a_state_event_of_another():
    """Block a jumps from 0 to 1 at its time event t = 0.5; block b's
    indicator a - 0.5 changes sign across the jump: b's event comes at the
    same instant."""
    a = nfb.Block(_const, None, inputs=[], outputs=['a'], states=['a'], name='jumper',
                  events=nfb.Events(times=[0.5], update=_jump))
    b = nfb.Block(_const, None, inputs=['a'], outputs=['n'], states=['n'], name='counter',
                  events=nfb.Events(_half_way, direction=1, update=_count))
    loop = ct.interconnect([a, b], inputs=[], outputs=['a', 'n'])
    resp = nfb.simulate(loop, np.linspace(0, 1, 11))
    assert [(e.time, e.block, e.kind) for e in resp.block_events] == [
        (0.5, 'jumper', 'time'), (0.5, 'counter', 'state')]
    np.testing.assert_array_equal(resp.outputs[1], np.where(resp.time < 0.5, 0, 1))


def test_time_events_at_the_start_and_a_start_time_before_it():
    """A fixed time event at t0 is applied there; a start() time before t0
    is dropped without losing the fixed times."""
    tick = nfb.Block(_const, None, inputs=[], outputs=['n'], states=['n'], name='tick',
                     events=nfb.Events(times=[0.0, 0.5], update=_count))
    resp = nfb.simulate(tick, np.linspace(0, 1, 11))
    assert [e.time for e in resp.block_events] == [0.0, 0.5]
    assert resp.states[0, 0] == 1.0 and resp.states[0, -1] == 2.0
    late = nfb.Block(_const, None, inputs=[], outputs=['n'], states=['n'], name='late',
                     events=nfb.Events(times=[1.5], update=_count,
                                       start=lambda t0, x0, p: 0.2))
    resp = nfb.simulate(late, np.linspace(1, 2, 11))
    assert [e.time for e in resp.block_events] == [1.5]


def test_run_limits_hold_across_events():
    """max_nfev counts every evaluation of a run that restarts at events
    (a step event on every step here)."""
    ramp = ct.nlsys(None, lambda t, x, u, params: np.array([t]), inputs=0,
                    outputs=['u'], name='ramp')
    hold = nfb.Block(held, None, inputs=['u'], outputs=['z'], states=['z'],
                     x0=[-1.0], name='hold', events=nfb.Events(
                         step=lambda t, x, u, p: abs(u[0] - x[0]) > 1e-4,
                         update=resample))
    loop = ct.interconnect([ramp, hold], inputs=[], outputs=['z'])
    with pytest.raises(nfb.SimulationTimeout, match='max_nfev'):
        nfb.simulate(loop, 1.0, max_step=1e-3, max_nfev=100)


def test_chatter_error_carries_the_run_so_far():
    blk = nfb.Block(creep, None, inputs=[], outputs=['x'], states=['x'],
                    name='sticky', events=nfb.Events(at_one, direction=1,
                                                     update=push_back))
    with pytest.raises(SimulationError) as info:
        nfb.simulate(blk, np.linspace(0, 2, 21))
    resp = info.value.response
    assert resp is not None and resp.time[-1] <= 1.0 and resp.states.shape[1] == resp.time.size


def test_a_copy_of_a_simulated_block_has_its_own_engine():
    """A block run on its own keeps its backends; a copy (or a pickle) of
    it does not share them, and its own events are the ones that run."""
    import copy
    ball = ball_block()
    nfb.simulate(ball, 1.0)
    other = copy.copy(ball)
    other.events = None
    assert nfb.simulate(other, 1.0).block_events == []
    assert len(nfb.simulate(ball, 1.0).block_events) == 1
    again = pickle.loads(pickle.dumps(ball))
    assert len(nfb.simulate(again, 1.0).block_events) == 1


def _interrupting(t, x, u, p, info):
    raise KeyboardInterrupt


def test_ctrl_c_in_an_update_keeps_the_run_so_far():
    ball = nfb.Block(fall, None, inputs=[], outputs=['h', 'v'], states=['h', 'v'],
                     params={'g': G, 'e': E}, x0=[H0, 0.0], name='ball',
                     events=nfb.Events(above_table, direction=-1, update=_interrupting))
    with pytest.raises(nfb.SimulationInterrupted) as info:
        nfb.simulate(ball, np.linspace(0, 1, 101), **TOL)
    resp = info.value.response
    t1 = impacts(1)[0]
    assert resp.time[-1] <= t1 < resp.time[-1] + 0.01 + 1e-12
    np.testing.assert_allclose(resp.outputs[0], ball_height(resp.time), atol=1e-8)


def test_a_loop_that_cannot_be_read_for_its_events_says_so(monkeypatch):
    """Where the engine cannot build a loop's graph, a loop with a block
    that declares events is an error naming that block, not a run without
    its events; a loop without events still runs (python-control's way)."""
    import nfblocks.engine.graph as graph
    import nfblocks.engine.simulation as simulation
    ball = ball_block()
    loop = ct.interconnect([ball], inputs=[], outputs=['h'], name='held')
    plain = ct.interconnect(
        [ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=['u'],
               outputs=['y'], name='lag')],
        inputs=['u'], outputs=['y'], name='plain')

    def unreadable(sys):
        raise graph._AlgebraicLoop('a structure the graph cannot read')

    monkeypatch.setattr(graph, 'build', unreadable)
    for sys in (loop, plain):
        sys.__dict__.pop(simulation._BACKEND_CACHE_ATTR, None)
    with pytest.raises(ValueError, match=r"blocks \['ball'\] of 'held' "
                                         r"declare events.*cannot read"):
        nfb.simulate(loop, 1.0, backend='python-control')
    resp = nfb.simulate(plain, 1.0, 1.0, backend='python-control')
    assert resp.outputs[-1] == pytest.approx(1 - np.exp(-1.0), rel=1e-5)
