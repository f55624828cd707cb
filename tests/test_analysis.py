"""Linearization along trajectories and the Lyapunov monitor (issue 4).

Tolerances
----------
* Analytic Jacobians against central differences: 1e-7 relative to the
  largest entry of each matrix (``max(1, max|J|)``).  The central
  difference with step ``eps**(1/3)`` is accurate to about ``eps**(2/3)``
  (4e-11) relative for these smooth functions, so 1e-7 leaves a wide margin
  and still catches any wrong term.
* Against :func:`control.linearize`: its one-sided difference with the
  absolute step ``eps = 1e-6`` has a truncation error ``eps/2 |f''|`` and a
  round-off ``2 eps_mach |f| / eps``; with second derivatives of these
  loops of the order of their first (gravity, 1/M, sigmoid terms) that is
  about 1e-6 of the largest entry, measured 1e-6 on the paper's loop.  We
  compare at ``2e-5 * max(1, max|J|)`` per matrix.
"""

import warnings

import numpy as np
import pytest

import control as ct

import nfblocks as nfb
import nfblocks.analysis as an
from nfblocks.engine.jacobian import _numerical_jacobian
from nfblocks.blocks.nfn import nfn_model
from nfblocks.blocks.disturbances import Sinusoid
from nfblocks.blocks.nfn import nfn_estimator
from nfblocks.blocks.nn import nn_estimator
import nfblocks.paper.scenarios as sc

XF = [[-35.0, -15.0, 30.0, 75.0, 100.0], [10.0, 20.0, 75.0, 110.0, 170.0]]


def close(a, b, rtol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
    err = float(np.abs(a - b).max()) if b.size else 0.0
    assert err <= rtol * scale, f"max error {err:.3g} > {rtol:g} * {scale:.3g}"


def check_block(sys, t, x, u, rtol=1e-7):
    """sys.jacobian equals central differences of its _rhs/_out."""
    x, u = np.asarray(x, float), np.asarray(u, float)
    sys._update_params({})
    got = sys.jacobian(t, x, u)
    want = _numerical_jacobian(sys, t, x, u, an.FD_STEP)
    for g, w in zip(got, want):
        close(g, w, rtol)


# -- every block's analytic Jacobian ------------------------------------------

def test_plant_jacobian(rng):
    for arm in (nfb.TwoLinkArm(), nfb.TwoLinkArm(m2=0.8, a1=1.3),
                nfb.ThreeLinkArm()):
        n = arm.n
        plant = nfb.arm_plant(arm)
        for _ in range(3):
            check_block(plant, 0.0, rng.uniform(-3, 3, 2 * n),
                        rng.normal(0, 20, 2 * n),
                        rtol=1e-7 if n == 2 else 1e-6)


def test_static_block_jacobians(rng):
    arm = nfb.TwoLinkArm()
    blocks = [
        (nfb.filtered_error(5.0), 10),
        (nfb.filtered_error([[4.0, 1.0], [1.0, 3.0]]), 10),
        (nfb.robust_term('linear', 300.0), 2),
        (nfb.robust_term('tanh', [3.0, 5.0], width=0.4), 2),
        (nfb.torque_sum(20.0), 6),
        (nfb.torque_sum([20.0, 10.0], robust=False), 4),
        (nfb.ctpd_controller(arm, 100.0, 20.0), 10),
        (nfb.ctpd_controller(arm.replace(m2=0.8), 400.0, [20.0, 15.0]), 10),
    ]
    for blk, ni in blocks:
        for _ in range(3):
            check_block(blk, 0.3, [], rng.normal(0, 2, ni))
    for src in (nfb.sinusoid_reference(),
                nfb.quintic_reference([0, 0], [1, 2], 0, 2),
                nfb.disturbance(Sinusoid(5.0, 3.0) + nfb.Constant(2.0))):
        check_block(src, 0.7, [], [])


@pytest.mark.parametrize('mod, kw', [
    (None, {}),
    ('hopping', {'bound': 1.0, 'kappa': 10.0}),      # hop active somewhere
    ('sigma', {'sigma': 0.3}),
    ('switching-sigma', {'threshold': 0.5}),
    ('e', {'nu': 0.2}),
    ('deadzone', {'r0': 0.1}),
])
def test_nfn_jacobian(rng, mod, kw):
    est = nfn_estimator(XF, [1.8, 1.5], modification=mod, **kw)
    W = rng.normal(0, 0.05, est.nstates)
    u = np.concatenate([rng.normal(0, 2, 10), rng.normal(0, 1, 2)])
    if mod == 'hopping':
        assert nfn_model(est).hopping_active(W, u[:10], u[10:]).any()
    check_block(est, 0.0, W, u)


def test_nn_jacobian(rng):
    est = nn_estimator(2, [50.0, 30.0])
    check_block(est, 0.0, rng.normal(0, 1, est.nstates), rng.normal(0, 2, 12))


# -- loops: one with every block kind -----------------------------------------

def actuator(n=2):
    """A smooth torque limiter with no jacobian attribute (and params)."""
    def out(t, x, u, params):
        lim = params.get('limit', 80.0)
        return lim * np.tanh(u / lim)
    return ct.nlsys(None, out, inputs=[f'u[{i}]' for i in range(n)],
                    outputs=[f'tau[{i}]' for i in range(n)], name='act',
                    params={'limit': 80.0})


def kitchen_sink(bound=50.0):
    """Plant, reference, error, NFN (hopping), tanh robust term, torque sum,
    a disturbance source through a StateSpace low-pass filter, a block
    without Jacobian, and a nested interconnect for the controller."""
    arm = nfb.TwoLinkArm()
    err = nfb.filtered_error(5.0)
    est = nfn_estimator(XF, [1.8, 1.5], bound=bound, kappa=10.0)
    rob = nfb.robust_term('tanh', 5.0, width=0.5)
    tq = nfb.torque_sum(20.0, outputs=['u[0]', 'u[1]'])
    sig = [f'{b}[{i}]' for b in ('q', 'dq', 'qd', 'dqd', 'ddqd')
           for i in range(2)]
    ctrl = ct.interconnect([err, est, rob, tq], inplist=sig, inputs=sig,
                           outlist=['u[0]', 'u[1]', 'r[0]', 'r[1]'],
                           outputs=['u[0]', 'u[1]', 'r[0]', 'r[1]'],
                           name='controller', check_unused=False)
    src = nfb.disturbance(Sinusoid(3.0, 2.0), outputs=['w[0]', 'w[1]'],
                          name='dsrc')
    lp = ct.ss(-4.0 * np.eye(2), 4.0 * np.eye(2), np.eye(2), np.zeros((2, 2)),
               inputs=['w[0]', 'w[1]'], outputs=['tau_d[0]', 'tau_d[1]'],
               name='lowpass')
    outs = ['q[0]', 'q[1]', 'r[0]', 'r[1]', 'tau[0]', 'tau[1]']
    loop = ct.interconnect(
        [nfb.arm_plant(arm), nfb.sinusoid_reference(), ctrl, actuator(), src,
         lp], outlist=outs, outputs=outs, name='sink')
    return loop


def random_state(loop, rng):
    x = rng.normal(0, 0.5, loop.nstates)
    x[4:104] = rng.normal(0, 0.05, 100)           # NFN weights
    return x


def test_loop_jacobian_equals_central_differences(rng):
    loop = kitchen_sink(bound=1.0)                # hopping active
    for _ in range(2):
        x = random_state(loop, rng)
        t = rng.uniform(0, 5)
        got = an.linearize_at(loop, x, [], t)
        assert got.method == 'mixed'
        assert got.block_methods['act'] == 'central-difference'
        assert got.block_methods['lowpass'] == 'state-space'
        assert got.block_methods['controller.nfn'] == 'jacobian'
        want = an.linearize_at(loop, x, [], t, method='numerical')
        for g, w in zip((got.A, got.B, got.C, got.D),
                        (want.A, want.B, want.C, want.D)):
            close(g, w, 1e-7)


@pytest.mark.parametrize('controller', ['nfn', 'nn', 'ctpd'])
def test_paper_loops_jacobian(rng, controller):
    arm = nfb.TwoLinkArm()
    blk = {'nfn': lambda: nfn_estimator(XF, [1.8, 1.5], bound=2000.0,
                                        kappa=10.0),
           'nn': lambda: nn_estimator(),
           'ctpd': lambda: nfb.ctpd_controller(arm.replace(m2=0.8))}
    robust = nfb.robust_term('linear', 300.0) if controller == 'nfn' else None
    loop = nfb.closed_loop(nfb.arm_plant(arm), blk[controller](),
                           robust=robust)
    x = rng.normal(0, 0.5, loop.nstates)
    x[4:] *= 0.2
    u = rng.normal(0, 3, loop.ninputs)
    got = an.linearize_at(loop, x, u, 1.3)
    assert got.method == 'analytic'
    want = an.linearize_at(loop, x, u, 1.3, method='numerical')
    for g, w in zip((got.A, got.B, got.C, got.D),
                    (want.A, want.B, want.C, want.D)):
        close(g, w, 1e-7)


@pytest.fixture(scope='module')
def sink_run():
    loop = kitchen_sink()
    x0 = np.zeros(loop.nstates)
    x0[:2] = [0.2, 0.5]
    resp = ct.input_output_response(loop, np.linspace(0, 0.5, 51), 0, x0,
                                    params={'limit': 60.0})
    return loop, resp


def test_linearize_along_equals_control_linearize(sink_run):
    loop, resp = sink_run
    lin = an.linearize_along(loop, resp, times=resp.time[[0, 20, 50]],
                             params={'limit': 60.0})
    assert len(lin) == 3 and lin.method == 'mixed'
    for k in range(3):
        ref = ct.linearize(loop, lin.states[k], lin.inputs[k],
                           t=lin.times[k], params={'limit': 60.0},
                           copy_names=True)
        got = lin[k]
        assert isinstance(got, ct.StateSpace)
        assert got.state_labels == ref.state_labels == loop.state_labels
        assert got.input_labels == ref.input_labels
        assert got.output_labels == ref.output_labels
        for g, w in zip((got.A, got.B, got.C, got.D),
                        (ref.A, ref.B, ref.C, ref.D)):
            close(g, w, 2e-5)


def test_params_reach_blocks_without_jacobian(sink_run):
    loop, resp = sink_run
    a = an.linearize_along(loop, resp, times=[0.3], params={'limit': 60.0})
    b = an.linearize_along(loop, resp, times=[0.3], params={'limit': 5.0})
    assert not np.allclose(a.A, b.A)


def test_paper_scenario_loop_matches_control_linearize():
    s = sc.build(1, 'nfn', T=1.0)
    resp = s.simulate()
    lin = an.linearize_along(s.system, resp, times=[0.0, 0.37, 1.0])
    assert lin.method == 'analytic' and lin.A.shape == (3, 104, 104)
    for k in range(3):
        ref = ct.linearize(s.system, lin.states[k], lin.inputs[k],
                           t=lin.times[k])
        for g, w in zip((lin.A[k], lin.B[k], lin.C[k], lin.D[k]),
                        (ref.A, ref.B, ref.C, ref.D)):
            close(g, w, 2e-5)
    # NFN loop: only 6 poles move; the other 98 weight directions are zero
    p = lin.poles()
    assert p.shape == (3, 104)
    assert np.sum(np.abs(p[1]) > 1e-8) == 6


# -- CT-PD places the poles ---------------------------------------------------

@pytest.mark.parametrize('Kp, Kv', [(100.0, 20.0), (400.0, 20.0)])
def test_ctpd_poles_at_equilibrium(Kp, Kv):
    arm = nfb.TwoLinkArm()
    hang = np.array([-np.pi / 2, 0.3])
    ref = nfb.sinusoid_reference(amplitude=0.0, offset=hang)
    loop = nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.ctpd_controller(arm, Kp, Kv), ref)
    op = ct.find_operating_point(loop, np.zeros(4), np.zeros(2))
    assert np.allclose(op.states, np.r_[hang, 0, 0], atol=1e-8)
    lin = an.linearize_at(loop, op)
    want = np.polymul([1, Kv, Kp], [1, Kv, Kp])
    assert np.allclose(np.poly(lin.A), want, rtol=1e-9, atol=1e-6)
    poles = list(np.linalg.eigvals(lin.A))
    tol = 1e-6 if Kp == 400 else 1e-4       # Kp = 100: a double root
    for root in np.repeat(np.roots([1, Kv, Kp]), 2):   # twice: two joints
        j = int(np.argmin(np.abs(np.array(poles) - root)))
        assert abs(poles.pop(j) - root) < tol * Kp


def test_ctpd_frozen_poles_constant_along_run():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop, 2.0)
    lin = an.linearize_along(loop, resp, times=np.linspace(0, 2, 5))
    for A in lin.A:
        assert np.allclose(np.poly(A), np.polymul([1, 20, 100], [1, 20, 100]),
                           atol=1e-6)


# -- API ----------------------------------------------------------------------

@pytest.fixture(scope='module')
def ctpd_run():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.ctpd_controller(arm.replace(m2=0.8)))
    return loop, nfb.simulate(loop, 1.0)


def test_result_api(ctpd_run):
    loop, resp = ctpd_run
    lin = an.linearize_along(loop, resp)
    assert len(lin) == resp.time.size == 101
    assert lin.A.shape == (101, 4, 4) and lin.B.shape == (101, 4, 2)
    assert lin.C.shape == (101, 12, 4) and lin.D.shape == (101, 12, 2)
    assert np.array_equal(lin.times, resp.time)
    assert 'analytic' in repr(lin)
    s = lin[-1]
    assert s.name.startswith(loop.name) and s.nstates == 4
    sub = lin[10:20]
    assert isinstance(sub, an.TrajectoryLinearization) and len(sub) == 10
    assert np.array_equal(sub.A, lin.A[10:20])
    assert len(lin[np.array([1, 5])]) == 2
    assert len(list(lin[:3])) == 3
    assert lin.poles().shape == (101, 4)
    assert lin.spectral_abscissa().shape == (101,)
    with pytest.raises(IndexError):
        lin[101]


def test_times_interpolate(ctpd_run):
    loop, resp = ctpd_run
    lin = an.linearize_along(loop, resp, times=[0.105])
    a = an.linearize_along(loop, resp, times=[0.1, 0.11])
    assert np.allclose(lin.states[0], a.states.mean(axis=0))
    with pytest.raises(ValueError, match='range'):
        an.linearize_along(loop, resp, times=[2.0])


def test_block_along_loop_response(ctpd_run):
    loop, resp = ctpd_run
    plant = loop.syslist[0]
    lin = an.linearize_along(plant, resp, times=[0.5])
    bt = an.block_trajectory(loop, resp, 'plant', times=[0.5])
    direct = an.linearize_at(plant, bt.states[0], bt.inputs[0], 0.5)
    assert np.allclose(lin.A[0], direct.A) and np.allclose(lin.B[0], direct.B)
    assert np.allclose(lin.inputs[0][:2], bt.signal('tau[0]')[0:1].tolist()
                       + bt.signal('tau[1]')[0:1].tolist())


def test_tuple_response_and_errors(ctpd_run):
    loop, resp = ctpd_run
    lin = an.linearize_along(loop, (resp.time, resp.states, None),
                             times=[0.2])
    ref = an.linearize_along(loop, resp, times=[0.2])
    assert np.allclose(lin.A, ref.A)
    with pytest.raises(ValueError, match='method'):
        an.linearize_along(loop, resp, method='exact')
    with pytest.raises(ValueError, match='analytic Jacobian'):
        an.linearize_at(kitchen_sink(), np.zeros(106), [], 0.0,
                        method='analytic')
    with pytest.raises(TypeError):
        an.linearize_along(loop, 'not a response')
    with pytest.raises(ValueError, match='states'):
        an.linearize_along(nfb.arm_plant(nfb.ThreeLinkArm()), resp)


def test_numerical_method_labels(ctpd_run):
    loop, resp = ctpd_run
    num = an.linearize_along(loop, resp, times=[0.5], method='numerical')
    ana = an.linearize_along(loop, resp, times=[0.5])
    assert num.method == 'numerical' and ana.method == 'analytic'
    close(num.A[0], ana.A[0], 1e-7)


def test_plot_frozen_poles(ctpd_run):
    import matplotlib.pyplot as plt
    loop, resp = ctpd_run
    lin = an.linearize_along(loop, resp, times=np.linspace(0, 1, 11))
    for kind in ('both', 'real', 'cloud'):
        fig = an.plot_frozen_poles(lin, kind=kind)
        assert fig.axes
        plt.close(fig)
    with pytest.raises(ValueError):
        an.plot_frozen_poles(lin, kind='bode')


# -- Lyapunov monitor ---------------------------------------------------------

def test_robot_function_is_inverse_dynamics(rng):
    arm = nfb.TwoLinkArm(m2=0.7)
    q, dq, ddq = rng.normal(size=(3, 2))
    x = np.concatenate([ddq, dq, np.sin(q), np.cos(q), dq])
    assert np.allclose(an.robot_function(arm, x),
                       arm.inverse_dynamics(q, dq, ddq))
    assert an.robot_function(arm, np.vstack([x, x])).shape == (2, 2)


@pytest.fixture(scope='module')
def nfn_run():
    s = sc.build(1, 'nfn', T=2.0)
    return s.system, nfb.simulate(s.system, np.linspace(0, 2, 2001))


def test_reference_fit(nfn_run):
    loop, resp = nfn_run
    fit = an.fit_reference_weights(loop, resp)
    est = loop.syslist[3]
    assert fit.W_star.shape == (2, 10, 5)
    bt = an.block_trajectory(loop, resp, 'nfn')
    S = nfn_model(est).terms(bt.inputs[:, :10])
    # least squares: the residual is orthogonal to the regressor
    assert np.abs(S.T @ fit.residual).max() < 1e-8 * np.abs(S.T @ fit.f).max()
    assert np.isclose(fit.mu_N, np.linalg.norm(fit.residual, axis=1).max())
    # W* lies in the span of Xf_i (least norm for its projections)
    Xf = np.asarray(XF)
    perp = fit.W_star - np.einsum('ilk,ik->il', fit.W_star, Xf)[..., None] \
        * Xf[:, None, :] / (Xf ** 2).sum(axis=1)[:, None, None]
    assert np.abs(perp).max() < 1e-12


def test_lyapunov_monitor(nfn_run):
    loop, resp = nfn_run
    mon = an.lyapunov_monitor(loop, resp)
    arm = nfb.TwoLinkArm()
    k = 700
    r = resp.outputs[[loop.output_labels.index(f'r[{i}]') for i in (0, 1)], k]
    q = resp.states[:2, k]
    assert np.allclose(mon.r[k], r)
    assert np.isclose(mon.V_r[k], 0.5 * r @ arm.inertia(q) @ r)
    est = loop.syslist[3]
    assert np.isclose(mon.V_w[k], nfn_model(est).weight_lyapunov(
        resp.states[4:, k], mon.W_star))
    assert np.allclose(mon.V, mon.V_r + mon.V_w)
    assert mon.tau_B == 0.0 and mon.lambda_min_Kv == 20.0
    assert np.isclose(mon.bound, mon.mu_N / 20.0)
    # predicted dV/dt = -r^T Kv r + r^T eps (ideal law, v = tau_d = 0)
    # equals the derivative of V along the run (grid 1 ms)
    g = np.gradient(mon.V, mon.time)
    sel = mon.time > 0.2
    assert np.abs(g - mon.dV)[sel].max() < 2e-2 * np.abs(mon.dV[sel]).max()
    fig = an.plot_lyapunov(mon)
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_lyapunov_monitor_nn_and_given_weights():
    s = sc.build(1, 'nn', T=0.5)
    resp = s.simulate()
    mon = an.lyapunov_monitor(s.system, resp, W_star=np.zeros(20), mu_N=1.0,
                              tau_B=2.0)
    W = resp.states[4:].T.reshape(-1, 10, 2)
    want = 0.5 * (W ** 2).sum(axis=1) @ (1 / np.array([50.0, 50.0]))
    assert np.allclose(mon.V_w, want)
    assert np.isclose(mon.bound, 3.0 / 20.0)


# -- other system kinds -------------------------------------------------------

def test_statespace_and_plain_nlsys(rng):
    G = ct.rss(3, 2, 1, name='G')
    t = np.linspace(0, 1, 11)
    resp = ct.forced_response(G, t, np.ones((1, t.size)), return_x=True)
    lin = an.linearize_along(G, resp)
    assert lin.method == 'analytic' and np.allclose(lin.A, G.A)
    assert np.allclose(lin.D, G.D)

    def upd(t, x, u, params):
        return np.array([x[1], -params['k'] * np.sin(x[0]) + u[0]])
    pend = ct.nlsys(upd, None, states=2, inputs=1, outputs=2, name='pend',
                    params={'k': 9.8})
    lin = an.linearize_at(pend, [0.3, 0.0], [0.0], params={'k': 2.0})
    assert lin.method == 'numerical'
    assert np.isclose(lin.A[1, 0], -2.0 * np.cos(0.3), rtol=1e-9)


def _gain_out(t, x, u, p, y):
    y[0] = p.g * u[0]


def _gain_jac(t, x, u, p):
    return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
            np.array([[p.g]]))


def _bad_jac(t, x, u, p):
    return (np.zeros((0, 0)),) * 4


def test_jacobian_with_params_and_bad_shape():
    blk = nfb.Block(None, _gain_out, inputs=1, outputs=1, name='gain',
                    params={'g': 3.0}, jacobian=_gain_jac)
    lin = an.linearize_at(blk, [], [1.0], params={'g': 5.0})
    assert lin.D[0, 0] == 5.0 and lin.method == 'analytic'
    # a plain python-control system with a 'jacobian' attribute is not read:
    # the contract is the Block's declaration
    plain = ct.nlsys(None, lambda t, x, u, p: p['g'] * u, inputs=1,
                     outputs=1, name='plain', params={'g': 3.0})
    plain.jacobian = _gain_jac
    lin = an.linearize_at(plain, [], [1.0], params={'g': 5.0})
    assert lin.method == 'numerical' and np.isclose(lin.D[0, 0], 5.0)
    bad = nfb.Block(None, _gain_out, inputs=1, outputs=1, name='bad',
                    params={'g': 3.0}, jacobian=_bad_jac)
    with pytest.raises(ValueError, match='shapes'):
        an.linearize_at(bad, [], [1.0])


# -- the examples run (short horizons) ----------------------------------------

@pytest.mark.parametrize('script, args', [
    ('linearize_scenario1.py', ['--horizon', '1', '--points', '20']),
    ('operating_point_bode.py', []),
    ('tvlqr.py', ['--horizon', '2']),
])
def test_examples_run(tmp_path, script, args):
    import importlib.util
    import os
    path = os.path.join(os.path.dirname(__file__), '..', 'examples', script)
    spec = importlib.util.spec_from_file_location(script[:-3], path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(['--out', str(tmp_path)] + args)
    assert list(tmp_path.glob('*.png'))


def test_linearizing_a_loop_along_another_loops_run_warns():
    # the states are matched by name, so a CT-PD loop takes its plant
    # states from an NFN run silently; now it says so
    arm = nfb.TwoLinkArm()
    mine = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           name='mine')
    other = nfb.closed_loop(nfb.arm_plant(arm), nfb.nn_estimator(2, 10.0),
                            Kv=20.0, name='other')
    run = nfb.simulate(other, 0.2, backend='scheduled')
    with pytest.warns(UserWarning, match=r"linearizing the loop 'mine' along "
                      r"a run of 'other'"):
        nfb.linearize_along(mine, run, times=[0.1])
    own = nfb.simulate(mine, 0.2, backend='scheduled')
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        nfb.linearize_along(mine, own, times=[0.1])
