"""Torque saturation (a Block between the controller's torque and the plant)
and the joint-limit check of references."""

import math
import pickle
import re

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks.blocks._block import jit_kernels
from nfblocks.blocks.reference import check_reference_limits
from nfblocks.blocks.saturation import torque_saturation
from nfblocks.engine.jacobian import FD_STEP, _numerical_jacobian


def _close(a, b, rtol):
    scale = max(np.abs(a).max(), np.abs(b).max(), 1.0)
    err = np.abs(a - b).max() / scale
    assert err <= rtol, err


# ---------------------------------------------------------------------------
# the block
# ---------------------------------------------------------------------------

def test_hard_clip_equals_numpy_on_every_path():
    L = np.array([10.0, 2.5, math.inf])
    sat = torque_saturation(L)
    assert sat.input_labels == ['tau_c[0]', 'tau_c[1]', 'tau_c[2]']
    assert sat.output_labels == ['tau[0]', 'tau[1]', 'tau[2]']
    assert sat.nstates == 0
    np.testing.assert_array_equal(sat.feedthrough, np.eye(3, dtype=bool))
    jit = jit_kernels(sat)
    assert jit.compiled, jit.reason
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = rng.normal(0, 15, 3) * rng.choice([0.01, 1, 100])
        want = np.clip(u, -L, L)
        np.testing.assert_array_equal(sat.output(0.0, [], u), want)
        y = np.empty(3)
        jit.output(0.0, np.zeros(0), u, sat.p, y)
        np.testing.assert_array_equal(y, want)
    # exactly at the limits and beyond
    np.testing.assert_array_equal(
        sat.output(0.0, [], [10.0, -2.5, 1e300]), [10.0, -2.5, 1e300])
    np.testing.assert_array_equal(
        sat.output(0.0, [], [-1e9, 1e9, -1e300]), [-10.0, 2.5, -1e300])
    assert np.isnan(sat.output(0.0, [], [np.nan, 0, 0])[0])


def test_limits_from_scalars_vectors_and_models():
    assert torque_saturation(7.0).p.limits.tolist() == [7.0, 7.0]
    assert torque_saturation(7.0, n=3).p.limits.tolist() == [7.0] * 3
    assert torque_saturation([1, 2, 3, 4]).ninputs == 4

    class Model:
        effort_limits = np.array([150.0, 28.0])
    assert torque_saturation(Model()).p.limits.tolist() == [150.0, 28.0]
    with pytest.raises(ValueError, match='limits has 2 entries but n=3'):
        torque_saturation([1.0, 2.0], n=3)
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match='limits must be > 0'):
            torque_saturation(bad)
    with pytest.raises(ValueError, match='limits must not be NaN'):
        torque_saturation([1.0, np.nan])
    with pytest.raises(TypeError, match='limits'):
        torque_saturation('big')
    with pytest.raises(ValueError, match='smooth must be >= 0'):
        torque_saturation(1.0, smooth=-0.1)
    sat = torque_saturation([1.0, 2.0])
    with pytest.raises(ValueError, match="block 'saturation'.*limits"):
        sat.output(0, [], [0, 0], params={'limits': [1.0, -2.0]})


def test_smooth_clip_is_c1_bounded_and_the_hard_clip_outside_the_band():
    L, h = 10.0, 2.0
    sat = torque_saturation([L], smooth=h)
    f = np.vectorize(lambda v: sat.output(0.0, [], [v])[0])
    x = np.linspace(-20, 20, 40001)
    y = f(x)
    outside = np.abs(np.abs(x) - L) >= h
    np.testing.assert_array_equal(y[outside], np.clip(x, -L, L)[outside])
    assert np.all(np.abs(y) <= L) and np.all(np.diff(y) >= 0)
    assert f(L) == pytest.approx(L - h / 4, abs=1e-14)
    assert f(-L) == pytest.approx(-(L - h / 4), abs=1e-14)
    # value and slope continuous at both ends of the band (C1)
    for edge, slope in ((L - h, 1.0), (L + h, 0.0)):
        for s in (1.0, -1.0):
            e = s * edge
            assert abs(f(e + 1e-9) - f(e - 1e-9)) < 3e-9
            for side in (-1e-7, 1e-7):
                d = (f(e + side + 1e-9) - f(e + side - 1e-9)) / 2e-9
                assert d == pytest.approx(slope, abs=1e-5)
    # smooth wider than the limit: h = min(smooth, L), still C1 at 0
    wide = torque_saturation([1.0], smooth=5.0)
    g = np.vectorize(lambda v: wide.output(0.0, [], [v])[0])
    assert g(0.0) == 0.0 and g(2.0) == 1.0 and g(1.0) == pytest.approx(0.75)
    assert (g(1e-6) - g(-1e-6)) / 2e-6 == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize('smooth', [None, 0.4])
def test_jacobian_equals_central_differences_away_from_the_corners(smooth):
    sat = torque_saturation([1.0, 2.0, 3.0], smooth=smooth)
    params = {'limits': [0.8, 1.5, 2.5]}
    if smooth is not None:
        params['smooth'] = 0.3
    rng = np.random.default_rng(5)
    checked = {0.0: 0, 1.0: 0, 'band': 0}
    for p in (None, params):
        L = sat.param_tuple(p).limits
        h = np.minimum(sat.param_tuple(p).smooth, L)
        sat._update_params(p)
        try:
            for _ in range(60):
                u = rng.uniform(-4, 4, 3)
                a = np.abs(u)
                corners = np.stack([L - h, L + h, L], axis=1)
                if np.min(np.abs(a[:, None] - corners)) < 1e-4:
                    continue
                A, B, C, D = sat.jacobian(0.0, [], u, p)
                assert A.shape == (0, 0) and B.shape == (0, 3) and \
                    C.shape == (3, 0)
                want = _numerical_jacobian(sat, 0.0, np.zeros(0), u,
                                           FD_STEP)[3]
                np.testing.assert_allclose(D, want, rtol=1e-7, atol=1e-7)
                assert np.count_nonzero(D - np.diag(np.diag(D))) == 0
                for d in np.diag(D):
                    key = d if d in (0.0, 1.0) else 'band'
                    checked[key] += 1
        finally:
            sat._update_params(None)
    assert checked[0.0] and checked[1.0]
    assert bool(checked['band']) == (smooth is not None)


def test_hard_clip_jacobian_at_the_corner_is_one_sided():
    sat = torque_saturation([2.0, 2.0])
    D = sat.jacobian(0.0, [], [2.0, -1.999])[3]
    np.testing.assert_array_equal(D, np.diag([0.0, 1.0]))


def test_block_pickles_with_its_params():
    sat = torque_saturation([3.0, 4.0], smooth=0.5, name='sat')
    copy = pickle.loads(pickle.dumps(sat))
    u = np.array([3.2, -10.0])
    for p in (None, {'limits': [1.0, 9.0], 'smooth': 0.1}):
        np.testing.assert_array_equal(copy.output(0, [], u, p),
                                      sat.output(0, [], u, p))
    assert copy.name == 'sat' and copy.params.keys() == sat.params.keys()
    np.testing.assert_array_equal(copy.jacobian(0, [], u)[3],
                                  sat.jacobian(0, [], u)[3])


# ---------------------------------------------------------------------------
# in a loop
# ---------------------------------------------------------------------------

ARM = nfb.TwoLinkArm()


def _ctpd_loop(saturation=60.0):
    """A high-gain CT-PD on the paper's arm: it starts 1 rad off the
    reference on joint 1 and commands about 1000 N m at first."""
    return nfb.closed_loop(nfb.arm_plant(ARM),
                           nfb.ctpd_controller(ARM, Kp=400.0, Kv=40.0),
                           saturation=saturation)


def _signal(resp, loop, base):
    return resp.outputs[[loop.output_labels.index(f'{base}[{i}]')
                         for i in range(2)]]


def test_plant_torque_stays_within_the_limits_while_the_command_does_not():
    loop = _ctpd_loop(60.0)
    assert {'tau[0]', 'tau_c[0]'} <= set(loop.output_labels)
    t = np.linspace(0, 2.0, 4001)
    r = nfb.simulate(loop, t, backend='compiled')
    assert r.backend == 'compiled'
    tau, tau_c = _signal(r, loop, 'tau'), _signal(r, loop, 'tau_c')
    assert np.abs(tau).max() <= 60.0
    assert np.abs(tau_c).max() > 500.0            # saturation was active
    np.testing.assert_array_equal(tau, np.clip(tau_c, -60.0, 60.0))
    assert np.any(np.abs(tau) == 60.0)
    # and the loop still tracks once the command is back inside the limits
    assert np.abs(_signal(r, loop, 'e')[:, -1]).max() < 1e-3
    # the plant really received the clipped torque: without the saturation
    # the run is another one
    free = nfb.simulate(_ctpd_loop(None), t, backend='compiled')
    assert np.abs(free.states - r.states).max() > 1e-2


def test_the_estimator_loop_saturates_the_torque_sum():
    xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    nfn = nfb.nfn_estimator(xf, [1.8, 1.5], modification=None)
    sat = torque_saturation([30.0, 15.0], smooth=2.0)
    loop = nfb.closed_loop(nfb.arm_plant(ARM), nfn, saturation=sat,
                           robust='linear')
    names = [s.name for s in loop.syslist]
    assert 'saturation' in names and 'torque' in names
    torque = loop.syslist[names.index('torque')]
    assert torque.output_labels == ['tau_c[0]', 'tau_c[1]']
    r = nfb.simulate(loop, 1.0, backend='scheduled', dt=1e-3)
    tau, tau_c = _signal(r, loop, 'tau'), _signal(r, loop, 'tau_c')
    assert np.all(np.abs(tau) <= np.array([[30.0], [15.0]]))
    assert np.any(np.abs(tau_c) > np.array([[30.0], [15.0]]))
    np.testing.assert_allclose(
        tau, np.vstack([sat.output(0, [], c) for c in tau_c.T]).T,
        rtol=0, atol=1e-12)


def test_limits_change_through_params_between_runs():
    loop = _ctpd_loop(60.0)
    t = np.linspace(0, 1.0, 1001)
    a = nfb.simulate(loop, t, backend='compiled')
    b = nfb.simulate(loop, t, backend='compiled', params={'limits': 30.0})
    c = nfb.simulate(loop, t, backend='compiled',
                     params={'limits': [math.inf, math.inf]})
    assert np.abs(_signal(a, loop, 'tau')).max() == 60.0
    assert np.abs(_signal(b, loop, 'tau')).max() == 30.0
    assert np.abs(a.states - b.states).max() > 1e-2
    # unlimited: the loop without a saturation, to round-off
    free = nfb.simulate(_ctpd_loop(None), t, backend='compiled')
    _close(c.states, free.states, 1e-12)
    # the same run as a loop rebuilt with those limits
    rebuilt = nfb.simulate(_ctpd_loop(30.0), t, backend='compiled')
    _close(b.states, rebuilt.states, 1e-12)


@pytest.mark.parametrize('saturation', [
    60.0, torque_saturation(60.0, smooth=10.0)], ids=['hard', 'smooth'])
def test_scheduled_and_compiled_backends_give_the_same_states(saturation):
    loop = _ctpd_loop(saturation)
    # with steps bounded, so that the error control (not the kinks of the
    # clip) sets them, both backends take the same steps: round-off
    runs = {be: nfb.simulate(loop, 2.0, backend=be, max_step=1e-3)
            for be in ('scheduled', 'compiled')}
    assert runs['compiled'].backend == 'compiled'
    assert runs['compiled'].nfev == runs['scheduled'].nfev
    _close(runs['compiled'].states, runs['scheduled'].states, 1e-9)
    _close(runs['compiled'].outputs, runs['scheduled'].outputs, 1e-9)
    # with free steps, a step across a kink is rejected and retried, and
    # the two RK45 implementations (scipy's and CyRK's) can then settle on
    # different steps: they agree to the solver's accuracy there
    free = {be: nfb.simulate(loop, 2.0, backend=be)
            for be in ('scheduled', 'compiled')}
    _close(free['compiled'].states, free['scheduled'].states, 1e-3)


def test_the_loop_pickles_and_runs_the_same():
    loop = _ctpd_loop(torque_saturation(60.0, smooth=5.0))
    copy = pickle.loads(pickle.dumps(loop))
    a = nfb.simulate(loop, 0.5, backend='scheduled', params={'limits': 40.})
    b = nfb.simulate(copy, 0.5, backend='scheduled', params={'limits': 40.})
    np.testing.assert_array_equal(a.states, b.states)


def test_closed_loop_leaves_the_controller_as_it_was():
    ctrl = nfb.ctpd_controller(ARM)
    loop = nfb.closed_loop(nfb.arm_plant(ARM), ctrl, saturation=50.0)
    assert ctrl.output_labels == ['tau[0]', 'tau[1]']
    inner = [s for s in loop.syslist if s.name == 'ctpd'][0]
    assert inner is not ctrl and inner.output_labels == ['tau_c[0]',
                                                         'tau_c[1]']
    assert inner.params.keys() == ctrl.params.keys()
    # a controller built with tau_c outputs is used as it is
    own = nfb.ctpd_controller(ARM, outputs=['tau_c[0]', 'tau_c[1]'])
    loop2 = nfb.closed_loop(nfb.arm_plant(ARM), own, saturation=50.0)
    assert own in loop2.syslist
    _close(nfb.simulate(loop, 0.5, backend='scheduled').states,
           nfb.simulate(loop2, 0.5, backend='scheduled').states, 1e-14)
    # without a saturation nothing changes
    plain = nfb.closed_loop(nfb.arm_plant(ARM), ctrl)
    assert ctrl in plain.syslist and 'tau_c[0]' not in plain.output_labels


def test_closed_loop_refuses_a_wrong_saturation():
    plant = nfb.arm_plant(ARM)
    with pytest.raises(ValueError, match='saturation has 3 joints'):
        nfb.closed_loop(plant, nfb.ctpd_controller(ARM),
                        saturation=torque_saturation([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match='saturation: limits has 3'):
        nfb.closed_loop(plant, nfb.ctpd_controller(ARM),
                        saturation=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match='saturation must have inputs'):
        nfb.closed_loop(plant, nfb.ctpd_controller(ARM),
                        saturation=nfb.robust_term('tanh', 1.0))


# ---------------------------------------------------------------------------
# joint limits of the reference
# ---------------------------------------------------------------------------

def _brute(ref, T, m=400001):
    """Dense samples of a sinusoid reference's qd, from its params."""
    v = ref.param_values()
    t = np.linspace(0.0, T, m)
    Q = v['qd_amplitude'] * np.sin(np.outer(t, v['qd_omega'])
                                   + v['qd_phase']) + v['qd_offset']
    np.testing.assert_allclose(Q[::20000], [ref.output(s, [], [])[:Q.shape[1]]
                                            for s in t[::20000]], atol=1e-12)
    return t, Q


def _parse(message, joint):
    m = re.search(rf"joint {joint}\b.*? limit (\S+) from t = (\S+) s, "
                  rf"reaching (\S+) at t = (\S+) s", message)
    assert m, message
    return tuple(float(v) for v in m.groups())


def test_a_sinusoid_that_leaves_the_limits_is_refused_naming_the_joint():
    ref = nfb.sinusoid_reference([1.0, 1.5], [1.0, 2.0], [0.0, 0.3],
                                 [0.0, 0.2])
    with pytest.raises(ValueError) as info:
        check_reference_limits(ref, [-1.2, -1.0], [1.2, 1.4], T=5.0)
    msg = str(info.value)
    assert 'joint 1' in msg and 'joint 0' not in msg
    assert 'upper limit 1.4' in msg and 'lower limit -1' in msg
    limit, t_out, peak, t_peak = _parse(msg, 1)
    t, Q = _brute(ref, 5.0)
    q1 = Q[:, 1]
    # the reported times are times at which qd[1] is outside
    y_peak = ref.output(t_peak, [], [])[1]
    assert y_peak == pytest.approx(peak, abs=1e-5) and y_peak > 1.4
    assert ref.output(t_out + 1e-9, [], [])[1] > 1.4
    assert ref.output(t_out - 1e-6, [], [])[1] <= 1.4
    # the first exit and the peak as dense sampling finds them
    assert t_out == pytest.approx(t[np.flatnonzero(q1 > 1.4)[0]], abs=2e-5)
    assert peak == pytest.approx(q1.max(), abs=1e-8)


def test_a_sinusoid_inside_the_limits_is_accepted_with_its_extremes():
    ref = nfb.sinusoid_reference([1.0, -0.5], [1.0, -3.0], [0.4, 2.0],
                                 [0.1, -0.3])
    ext = check_reference_limits(ref, [-1.0, -0.85], [1.2, 0.25], T=1.5)
    t, Q = _brute(ref, 1.5)
    np.testing.assert_allclose(ext, np.column_stack([Q.min(0), Q.max(0)]),
                               atol=1e-9)
    # one joint unlimited
    check_reference_limits(ref, [-math.inf, -1.0], [math.inf, 1.0], T=100.0)


@pytest.mark.parametrize('seed', range(6))
def test_the_sinusoid_check_is_exact(seed):
    """Random amplitudes, frequencies (either sign), phases, offsets and
    horizons: the closed form against dense sampling."""
    rng = np.random.default_rng(seed)
    A = rng.uniform(-2, 2, 3)
    w = rng.uniform(-3, 3, 3)
    ph, c = rng.uniform(-7, 7, 3), rng.uniform(-0.5, 0.5, 3)
    ref = nfb.sinusoid_reference(A, w, ph, c)
    T = rng.uniform(0.5, 6.0)
    lo, hi = rng.uniform(-2, 0, 3), rng.uniform(0, 2, 3)
    t, Q = _brute(ref, T)
    try:
        ext = check_reference_limits(ref, lo, hi, T=T)
    except ValueError as err:
        ext = None
        msg = str(err)
    outside = (Q > hi) | (Q < lo)
    for j in range(3):
        if not outside[:, j].any():
            assert ext is not None or f'joint {j}:' not in msg
            continue
        assert ext is None and f'joint {j}:' in msg
        first = t[np.flatnonzero(outside[:, j])[0]]
        times = [float(v) for v in re.findall(
            rf"joint {j}: .*? from t = (\S+) s", msg)]
        assert min(times) == pytest.approx(first, abs=5e-5)
    if ext is not None:
        np.testing.assert_allclose(ext, np.column_stack([Q.min(0),
                                                         Q.max(0)]),
                                   atol=1e-8)


def test_run_time_params_of_the_reference_are_checked():
    ref = nfb.sinusoid_reference()
    check_reference_limits(ref, -1.0, 1.0, T=10.0)
    with pytest.raises(ValueError, match=r'joint 1: qd\[1\] is above'):
        check_reference_limits(ref, -1.0, 1.0, T=10.0,
                               params={'qd_amplitude': [1.0, 1.2]})


def test_sampled_references_quintic_and_function():
    quintic = nfb.quintic_reference([0.0, 0.0], [1.0, -2.0], 1.0, 3.0)
    ext = check_reference_limits(quintic, -2.0, 1.0, T=4.0)
    np.testing.assert_allclose(ext, [[0.0, 1.0], [-2.0, 0.0]], atol=1e-12)
    with pytest.raises(ValueError) as info:
        check_reference_limits(quintic, -1.5, 1.5, T=4.0, joint_names=[
            'shoulder', 'elbow'])
    msg = str(info.value)
    assert "joint 1 ('elbow')" in msg and 'shoulder' not in msg
    limit, t_out, peak, t_peak = _parse(msg, 1)
    # qd[1] = -2 s^3 (10 - 15 s + 6 s^2) crosses -1.5 where s solves it
    s = np.linspace(0, 1, 2000001)
    pos = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    assert t_out == pytest.approx(1.0 + 2.0 * s[np.flatnonzero(
        -2 * pos < -1.5)[0]], abs=1e-5)
    assert peak == -2.0 and t_peak >= 3.0
    # not reached within a shorter horizon
    check_reference_limits(quintic, -1.5, 1.5, T=1.5)

    bump = nfb.function_reference(
        lambda t: (np.array([0.0, math.exp(-50 * (t - 2.0) ** 2)]),
                   np.zeros(2), np.zeros(2)), 2)
    with pytest.raises(ValueError) as info:
        check_reference_limits(bump, -1.0, 0.9, T=4.0)
    limit, t_out, peak, t_peak = _parse(str(info.value), 1)
    assert t_out == pytest.approx(2.0 - math.sqrt(-math.log(0.9) / 50),
                                  abs=1e-5)          # the message's digits
    assert t_peak == pytest.approx(2.0, abs=1e-3) and peak > 0.9999


def test_the_check_refuses_bad_arguments():
    ref = nfb.sinusoid_reference()
    with pytest.raises(ValueError, match=r'2 numbers \(the reference has 2 '
                       r'joints\), got shape \(3,\)'):
        check_reference_limits(ref, -1.0, [1.0, 1.0, 1.0], T=1.0)
    with pytest.raises(ValueError, match='lower <= upper'):
        check_reference_limits(ref, 1.0, -1.0, T=1.0)
    with pytest.raises(TypeError, match='upper limits are required'):
        check_reference_limits(ref, -1.0, T=1.0)
    with pytest.raises(ValueError, match='T must be'):
        check_reference_limits(ref, -1.0, 1.0, T=0.0)
    with pytest.raises(ValueError, match='must be a source'):
        check_reference_limits(nfb.filtered_error(), -1.0, 1.0, T=1.0)


# ---------------------------------------------------------------------------
# a URDF arm's limits
# ---------------------------------------------------------------------------

def _ur5():
    pytest.importorskip('pinocchio')
    erd = pytest.importorskip('example_robot_data')
    return nfb.SerialArm.from_pinocchio(erd.load('ur5').model)


def test_limits_from_a_serial_arm():
    arm = _ur5()
    sat = torque_saturation(arm)
    np.testing.assert_array_equal(sat.p.limits, arm.effort_limits)
    assert sat.ninputs == arm.n == 6
    lo, hi = arm.position_limits[:, 0], arm.position_limits[:, 1]
    inside = nfb.sinusoid_reference(0.9 * np.minimum(-lo, hi), 1.0, n=6)
    check_reference_limits(inside, arm, T=10.0)
    amp = 0.5 * np.minimum(-lo, hi)
    amp[2] = 1.1 * min(-lo[2], hi[2])
    with pytest.raises(ValueError) as info:
        check_reference_limits(nfb.sinusoid_reference(amp, 1.0, n=6), arm,
                               T=10.0)
    msg = str(info.value)
    assert f"joint 2 ({arm.joint_names[2]!r})" in msg
    assert not any(f'joint {j} ' in msg for j in (0, 1, 3, 4, 5))
    with pytest.raises(ValueError, match='position_limits have shape'):
        check_reference_limits(nfb.sinusoid_reference(), arm, T=1.0)


def _tanh_sat_output(t, x, u, p, y):
    for i in range(u.size):
        y[i] = p.L * math.tanh(u[i] / p.L)


def _tanh_sat_jacobian(t, x, u, p):
    d = 1.0 / np.cosh(u / p.L) ** 2
    return (np.zeros((0, 0)), np.zeros((0, u.size)), np.zeros((u.size, 0)),
            np.diag(d))


def _tanh_saturation(L=60.0):
    """A user's own saturation Block (``L tanh(tau_c / L)``): the same
    contract as torque_saturation, written outside the package."""
    return nfb.Block(None, _tanh_sat_output, inputs=['tau_c[0]', 'tau_c[1]'],
                     outputs=['tau[0]', 'tau[1]'], params={'L': L},
                     feedthrough=np.eye(2, dtype=bool),
                     jacobian=_tanh_sat_jacobian, name='tanh_saturation')


def test_a_users_saturation_block_gets_what_the_bundled_one_gets():
    """closed_loop(saturation=<user Block>): compiled and scheduled give the
    same states, params change between compiled runs as rebuilding would,
    the analytic Jacobian equals central differences, and the loop
    pickles."""
    loop = _ctpd_loop(_tanh_saturation(60.0))
    t = np.linspace(0.0, 1.0, 101)
    runs = {be: nfb.simulate(loop, t, backend=be)
            for be in ('scheduled', 'compiled')}
    assert runs['compiled'].backend == 'compiled'
    _close(runs['compiled'].states, runs['scheduled'].states, 1e-9)
    tau = _signal(runs['compiled'], loop, 'tau')
    tau_c = _signal(runs['compiled'], loop, 'tau_c')
    np.testing.assert_allclose(tau, 60.0 * np.tanh(tau_c / 60.0),
                               rtol=1e-12, atol=1e-12)
    assert np.abs(tau).max() < 60.0 < np.abs(tau_c).max()
    b = nfb.simulate(loop, t, backend='compiled', params={'L': 30.0})
    rebuilt = nfb.simulate(_ctpd_loop(_tanh_saturation(30.0)), t,
                           backend='compiled')
    _close(b.states, rebuilt.states, 1e-12)
    sat = _tanh_saturation(60.0)
    u = np.array([20.0, -90.0])
    D = sat.jacobian(0.0, np.zeros(0), u, params={'L': 30.0})[3]
    h, E = 1e-6, np.eye(2)        # central differences of the output
    num = np.column_stack([
        (sat.output(0.0, [], u + h * E[k], params={'L': 30.0})
         - sat.output(0.0, [], u - h * E[k], params={'L': 30.0})) / (2 * h)
        for k in range(2)])
    # round-off of the differences: about 1e-16 * 30 / h = 3e-9
    np.testing.assert_allclose(D, num, rtol=1e-7, atol=1e-8)
    again = pickle.loads(pickle.dumps(loop))
    _close(nfb.simulate(again, t, backend='compiled').states,
           runs['compiled'].states, 1e-12)
