"""Model Exchange FMUs with events as blocks: a bouncing ball (state
events) and a stair (time events, a discrete output), run by
nfblocks.simulate and compared with fmpy's own Model Exchange simulation
of the same files and with the closed-form solutions."""

import copy
import pickle
import warnings

import numpy as np
import pytest
import control as ct

fmpy = pytest.importorskip('fmpy')

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402

import hybrid_fmus as hf                                  # noqa: E402

TOL = dict(rtol=1e-10, atol=1e-12)


@pytest.fixture(scope='module')
def ball_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('ball'), 'ball', hf.BALL_C,
                       hf.BALL_XML)


@pytest.fixture(scope='module')
def stair_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('stair'), 'stair', hf.STAIR_C,
                       hf.STAIR_XML)


@pytest.fixture(scope='module')
def counter_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('counter'), 'counter',
                       hf.COUNTER_C, hf.COUNTER_XML)


@pytest.fixture(scope='module')
def ball_reference(ball_fmu):
    return hf.fmpy_reference(ball_fmu, 2.5)


def test_ball_fmu_block_declares_its_events(ball_fmu):
    ball = nfmu.fmu_plant(ball_fmu)
    assert ball.events is not None and ball.events.n == 1
    assert ball.state_labels == ['h', 'v'] and ball.x0.tolist() == [1.0, 0.0]


def test_ball_fmu_matches_fmpy_and_the_exact_impacts(ball_fmu, ball_reference):
    ball = nfmu.fmu_plant(ball_fmu)
    t = np.linspace(0, 2.5, 251)
    resp = nfb.simulate(ball, t, **TOL)
    assert resp.backend == 'scheduled'
    ours = np.array([e.time for e in resp.block_events])
    theirs = hf.fmpy_event_times(ball_reference)
    exact = hf.ball_impact_times()
    exact = exact[exact <= 2.5]
    assert len(ours) == len(theirs) == len(exact) == 11
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-8)
    # RK45 is exact on the parabolic flights: the impacts to round-off
    np.testing.assert_allclose(ours, exact, rtol=0, atol=1e-12)
    # between events: the states agree with fmpy's rows at the same times
    # (its event rows, two per impact, left out) and with the exact ones
    rt = np.asarray(ball_reference['time'])
    keep = np.isin(np.round(rt, 9), np.round(t, 9))
    keep[1:] &= np.diff(rt) > 0
    keep[:-1] &= np.diff(rt) > 0
    idx = np.searchsorted(np.round(t, 9), np.round(rt[keep], 9))
    np.testing.assert_allclose(resp.states[0, idx], ball_reference['h_out'][keep],
                               atol=1e-7)
    h, v, _ = hf.ball_analytic(t)
    np.testing.assert_allclose(resp.states[0], h, atol=1e-7)
    np.testing.assert_allclose(resp.outputs[1], v, atol=1e-6)


def test_ball_fmu_reruns_from_its_initial_discrete_state(ball_fmu):
    """Each run resets the FMU (fmi2Reset): a second run repeats the first."""
    ball = nfmu.fmu_plant(ball_fmu)
    a = nfb.simulate(ball, 1.2, **TOL)
    b = nfb.simulate(ball, 1.2, **TOL)
    assert len(a.block_events) == 2
    np.testing.assert_array_equal(a.states, b.states)
    assert a.block_events == b.block_events


def test_ball_fmu_in_a_python_control_loop(ball_fmu):
    """The FMU's state events in a loop with a Python block reading its
    output (an energy meter): the meter's output drops by e^2 at each
    impact."""
    ball = nfmu.fmu_plant(ball_fmu)
    meter = ct.nlsys(None, lambda t, x, u, params: np.array(
        [9.81 * u[0] + 0.5 * u[1] ** 2]), inputs=['h_out', 'v_out'],
        outputs=['energy'], name='meter')
    loop = ct.interconnect([ball, meter], inputs=[],
                           outputs=['h_out', 'energy'], name='loop')
    t = np.linspace(0, 1.6, 161)
    resp = nfb.simulate(loop, t, **TOL)
    assert [e.block for e in resp.block_events] == ['plant'] * 3
    k = np.searchsorted([e.time for e in resp.block_events], t, side='right')
    np.testing.assert_allclose(resp.outputs[1], 9.81 * 0.49 ** k, rtol=1e-6)


def test_stair_fmu_time_events_and_its_discrete_output(stair_fmu):
    stair = nfmu.fmu_plant(stair_fmu)
    assert stair.events is not None and stair.events.n == 0
    assert 'y' in stair.output_labels
    assert stair.input_labels == ['gain'] and stair.discrete_inputs == ['gain']
    t = np.linspace(0, 3.5, 36)
    resp = nfb.simulate(stair, t, inputs=1.0, **TOL)
    assert [(e.time, e.kind) for e in resp.block_events] == [
        (1.0, 'time'), (2.0, 'time'), (3.0, 'time')]
    x, y, _, _ = hf.stair_analytic(t)
    np.testing.assert_allclose(resp.states[0], x, atol=1e-12)
    # the discrete output of each point is that of its mode (a point at an
    # event time: after the event)
    np.testing.assert_array_equal(resp.outputs[stair.output_labels.index('y')], y)
    ref = hf.fmpy_reference(stair_fmu, 3.5)
    assert hf.fmpy_event_times(ref, 'count').tolist() == [1.0, 2.0, 3.0]
    assert ref['x_out'][-1] == pytest.approx(resp.states[0, -1], abs=1e-9)


@pytest.mark.parametrize('backend', ['auto', 'scheduled', 'python-control'])
def test_a_model_exchange_fmu_without_states_runs_its_time_events(
        counter_fmu, backend):
    """No continuous state at all, only time events (as the Modelica
    Reference FMU Stair): the outputs at each time point are those after
    the events up to it, count = floor(t) and y = gain count, as fmpy's own
    Model Exchange run has them; a param reaches the FMU."""
    counter = nfmu.fmu_plant(counter_fmu)
    assert counter.nstates == 0 and counter.ninputs == 0
    t = np.linspace(0, 3.5, 15)
    with warnings.catch_warnings():
        # an FMU block declares that it does not compile: no notice
        warnings.simplefilter('error', nfb.BackendNotice)
        resp = nfb.simulate(counter, t, params={'gain': 2.5},
                            backend=backend)
    assert resp.backend == ('scheduled' if backend == 'auto' else backend)
    assert [(e.time, e.kind) for e in resp.block_events] == [
        (1.0, 'time'), (2.0, 'time'), (3.0, 'time')]
    assert resp.states.shape == (0, t.size)
    count = resp.outputs[counter.output_labels.index('count')]
    np.testing.assert_array_equal(count, np.floor(t))
    np.testing.assert_array_equal(
        resp.outputs[counter.output_labels.index('y')], 2.5 * np.floor(t))
    ref = fmpy.simulate_fmu(str(counter_fmu), fmi_type='ModelExchange',
                            stop_time=3.5, output_interval=0.25)
    # fmpy's rows at the time points (its two rows at an event: the last)
    rt = np.asarray(ref['time'])
    last = np.searchsorted(rt, t, side='right') - 1
    np.testing.assert_array_equal(count, ref['count'][last])


def test_stair_fmu_discrete_input_changes_at_a_step_event(stair_fmu):
    """The discrete input gain (start 1) set to 0 from the start: the FMU
    takes it at the start of the run (a step event), so x stays 0."""
    stair = nfmu.fmu_plant(stair_fmu)
    resp = nfb.simulate(stair, 2.5, inputs=0.0, **TOL)
    assert [(e.time, e.kind) for e in resp.block_events] == [
        (0.0, 'step'), (1.0, 'time'), (2.0, 'time')]
    assert np.all(resp.states[0] == 0.0)


def test_event_fmu_copies_and_pickles(ball_fmu):
    ball = nfmu.fmu_plant(ball_fmu)
    for other in (copy.deepcopy(ball), pickle.loads(pickle.dumps(ball))):
        assert other.events.n == 1
        a = nfb.simulate(other, 1.2, **TOL)
        assert len(a.block_events) == 2


def test_a_parameter_outside_its_declared_range_is_refused(ball_fmu):
    # the ball declares 0 <= e <= 1: e = 2 bounced higher each time
    with pytest.raises(nfmu.FMUValueError, match=r"parameters: 'e' of the FMU "
                       r".* must be within \[0, 1\] \(its declared min and "
                       r"max\), got 2.0"):
        nfmu.fmu_plant(ball_fmu, parameters={'e': 2.0})
    ball = nfmu.fmu_plant(ball_fmu)
    with pytest.raises(ValueError, match=r"block 'plant': param 'e' must be "
                       r"within \[0, 1\] \(the FMU's declared min and max\), "
                       r"got 2.0"):
        nfb.simulate(ball, 1.0, params={'e': 2.0})
    with pytest.raises(TypeError, match=r"param 'e' must be a real number, "
                       r"got '0.5'"):
        nfb.simulate(ball, 1.0, params={'e': '0.5'})
    # the bounds themselves are allowed
    r = nfb.simulate(ball, np.linspace(0, 1, 11), params={'e': 1.0}, **TOL)
    assert r.success
