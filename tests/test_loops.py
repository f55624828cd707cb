"""closed_loop() and simulate(): tracking, equivalence with a hand-wired
interconnect, solver hints and argument checks."""

import numpy as np
import pytest
import control as ct

import nfblocks as nfb


def sig(resp, name):
    return resp.outputs[resp.output_labels.index(name)]


def test_ctpd_exact_model_tracks_papers_reference():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop, 10.0, rtol=1e-10, atol=1e-12)
    late = resp.time >= 5.0
    for i in range(2):
        assert np.max(np.abs(sig(resp, f'e[{i}]')[late])) < 1e-6
    # and with the documented defaults
    resp = nfb.simulate(loop, 10.0)
    assert np.max(np.abs(resp.outputs[6:8, resp.time >= 5.0])) < 1e-6


def test_ctpd_error_follows_its_linear_dynamics():
    """e(t) of CT-PD with the exact model solves dde + Kv de + Kp e = 0:
    double pole at -10 for Kp = 100, Kv = 20, so with e(0) = [0, 1],
    de(0) = [1, 0]: e1 = t exp(-10 t), e2 = (1 + 10 t) exp(-10 t)."""
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop, 2.0, rtol=1e-10, atol=1e-12)
    t = resp.time
    assert np.allclose(sig(resp, 'e[0]'), t * np.exp(-10 * t), atol=1e-8)
    assert np.allclose(sig(resp, 'e[1]'), (1 + 10 * t) * np.exp(-10 * t),
                       atol=1e-8)


def hand_wired_pd_loop(arm, Kv, Lambda, dist):
    """The estimator-style loop wired by hand, with a zero 'estimator'
    (fhat = 0) built from ct.nlsys, so it relies on nothing of loops.py."""
    zero = ct.nlsys(None, lambda t, x, u, p: np.zeros(2),
                    inputs=[f'x[{k}]' for k in range(10)],
                    outputs=['fhat[0]', 'fhat[1]'], name='est')
    blocks = [nfb.arm_plant(arm), nfb.sinusoid_reference(),
              nfb.filtered_error(Lambda), zero,
              ct.summing_junction(['fhat', 'kvr'], 'tau', dimension=2,
                                  name='sum'),
              ct.ss([], [], [], Kv * np.eye(2), inputs=['r[0]', 'r[1]'],
                    outputs=['kvr[0]', 'kvr[1]'], name='kv'),
              nfb.robust_term('linear', 300.0), dist]
    # the summing junction adds -v via a third input
    blocks[4] = ct.summing_junction(['fhat', 'kvr', '-v'], 'tau',
                                    dimension=2, name='sum')
    outs = [f'{b}[{i}]' for b in ('q', 'e', 'r', 'tau') for i in range(2)]
    return ct.interconnect(blocks, outlist=outs, outputs=outs,
                           check_unused=False)


def test_hand_wired_loop_equals_closed_loop():
    arm = nfb.TwoLinkArm()
    dist = nfb.disturbance(nfb.Constant(20.0))
    zero = ct.nlsys(None, lambda t, x, u, p: np.zeros(2),
                    inputs=[f'x[{k}]' for k in range(10)],
                    outputs=['fhat[0]', 'fhat[1]'], name='est')
    ours = nfb.closed_loop(nfb.arm_plant(arm), zero,
                           disturbance=nfb.disturbance(nfb.Constant(20.0)),
                           robust=nfb.robust_term('linear', 300.0),
                           Kv=20.0, Lambda=5.0)
    hand = hand_wired_pd_loop(arm, 20.0, 5.0, dist)
    T = np.linspace(0, 5, 501)
    kw = dict(method='RK45', rtol=1e-9, atol=1e-11)
    a = ct.input_output_response(ours, T, 0, np.zeros(4),
                                 solve_ivp_kwargs=kw)
    b = ct.input_output_response(hand, T, 0, np.zeros(4),
                                 solve_ivp_kwargs=kw)
    for name in hand.output_labels:
        assert np.allclose(sig(a, name), sig(b, name), rtol=1e-9, atol=1e-9)
    # nfblocks.simulate agrees with python-control's own integration
    c = nfb.simulate(ours, T, **kw)
    for name in hand.output_labels:
        assert np.allclose(sig(c, name), sig(b, name), rtol=1e-8, atol=1e-8)


def test_loop_without_disturbance_takes_tau_d_as_input():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    assert loop.input_labels == ['tau_d[0]', 'tau_d[1]']
    # a constant tau_d through U equals a constant disturbance block
    with_block = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                                 disturbance=nfb.constant_disturbance(20.0))
    a = nfb.simulate(loop, 3.0, U=20.0)
    b = nfb.simulate(with_block, 3.0)
    assert np.allclose(sig(a, 'e[1]'), sig(b, 'e[1]'), atol=1e-9)
    # CT-PD under tau_d = 20 converges to e = M^-1 tau_d / Kp (not zero)
    assert np.max(np.abs(sig(b, 'e[1]')[b.time > 2])) > 1e-2


def test_breakpoints_and_step_bound_are_used():
    arm = nfb.TwoLinkArm()
    sigl = nfb.Window(nfb.Constant(10.0) + nfb.Sinusoid(5.0, 18 * np.pi),
                      1.0, 2.0)
    loop = nfb.closed_loop(nfb.arm_plant(arm, schedule=[
        (0.5, arm.replace(m2=0.8))]), nfb.ctpd_controller(arm),
        disturbance=nfb.disturbance(sigl))
    resp = nfb.simulate(loop, 3.0)
    assert resp.segments == [(0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 3.0)]
    assert resp.solver['max_step'] == pytest.approx(0.1 / 9)
    # restarting at the discontinuities keeps accuracy: compare with a much
    # tighter run
    tight = nfb.simulate(loop, 3.0, rtol=1e-11, atol=1e-13)
    assert np.allclose(resp.states, tight.states, atol=1e-6)


def test_closed_loop_exposes_signals_and_x0():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm, q0=[0.1, 0.2]),
                           nfb.ctpd_controller(arm),
                           disturbance=nfb.constant_disturbance(1.0))
    for name in ('q[0]', 'qd[1]', 'e[0]', 'r[1]', 'tau[0]', 'tau_d[1]'):
        assert name in loop.output_labels
    assert loop.x0.tolist() == [0.1, 0.2, 0.0, 0.0]


def test_three_link_loop():
    arm = nfb.ThreeLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    resp = nfb.simulate(loop, 5.0)
    assert np.max(np.abs(resp.outputs[[resp.output_labels.index(f'e[{i}]')
                                       for i in range(3)]][:, -50:])) < 1e-5


def test_closed_loop_errors():
    arm = nfb.TwoLinkArm()
    plant = nfb.arm_plant(arm)
    with pytest.raises(ValueError, match='fhat'):
        nfb.closed_loop(plant, nfb.sinusoid_reference())
    with pytest.raises(ValueError, match='robust'):
        nfb.closed_loop(plant, nfb.ctpd_controller(arm),
                        robust=nfb.robust_term())
    with pytest.raises(ValueError, match='distinct names'):
        nfb.closed_loop(plant, nfb.ctpd_controller(arm, name='plant'))
    with pytest.raises(TypeError, match='plant'):
        nfb.closed_loop('plant', nfb.ctpd_controller(arm))
    with pytest.raises(ValueError, match='outputs'):
        nfb.closed_loop(plant, nfb.ctpd_controller(arm), outputs=['nope'])
    with pytest.raises(ValueError, match='Lambda'):
        nfb.closed_loop(plant, nfb.ctpd_controller(arm), Lambda=-1.0)
    # an estimator whose inputs are not in the loop
    odd = ct.nlsys(None, lambda t, x, u, p: np.zeros(2), inputs=['w'],
                   outputs=['fhat[0]', 'fhat[1]'], name='odd')
    with pytest.raises(ValueError, match='odd.w'):
        nfb.closed_loop(plant, odd)


def test_simulate_errors():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    with pytest.raises(ValueError, match='timepts must be a positive'):
        nfb.simulate(loop, -1.0)
    with pytest.raises(ValueError, match='initial_state has 5 entries'):
        nfb.simulate(loop, 1.0, X0=[0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r'inputs \(U\): Wrong shape \(3, 101'):
        nfb.simulate(loop, 1.0, U=[1, 2, 3])
    with pytest.raises(ValueError, match='timepts must be .* strictly'):
        nfb.simulate(loop, [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match='backend must be one of'):
        nfb.simulate(loop, 1.0, backend='gpu')
    with pytest.raises(TypeError, match='sys'):
        nfb.simulate('loop', 1.0)


def test_no_step_sees_the_dynamics_after_a_breakpoint():
    """Up to a switch time the run must be that of the model before it:
    integrating to the switch, the post-switch dynamics must not leak in
    through RK45's last stages (which evaluate at the interval's end)."""
    arm = nfb.TwoLinkArm()
    before = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    switched = nfb.closed_loop(
        nfb.arm_plant(arm, schedule=[(5.0, arm.replace(m2=0.5))]),
        nfb.ctpd_controller(arm))
    T = np.linspace(0, 5, 501)
    a, b = nfb.simulate(before, T), nfb.simulate(switched, T)
    # the same steps; the values differ only through the reference being
    # read one ulp before t = 5 in the last stage (the left limit)
    assert a.nfev == b.nfev
    assert np.allclose(a.states, b.states, rtol=1e-12, atol=1e-14)
    # and on a longer run, the part before the switch is unchanged too
    c = nfb.simulate(switched, np.linspace(0, 8, 801))
    d = nfb.simulate(before, np.linspace(0, 8, 801), breakpoints=[5.0])
    assert np.allclose(c.states[:, :501], d.states[:, :501], rtol=1e-12,
                       atol=1e-14)
    assert not np.allclose(c.states[:, 600:], d.states[:, 600:])


def test_time_grid_never_passes_the_horizon():
    from nfblocks.engine.simulation import _time_grid
    g = _time_grid(1.006, 0.01)
    assert g[-1] == 1.006 and g[-2] == pytest.approx(1.0)
    g = _time_grid(30.0, 0.01)
    assert g.size == 3001 and g[-1] == 30.0
    assert _time_grid(0.5, 0.3).tolist() == [0.0, 0.3, 0.5]


def test_simulate_a_compiled_fastsystem_keeps_the_solver_hints():
    from nfblocks.engine.scheduled import compile_interconnect
    from nfblocks.engine.simulation import solver_hints
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           disturbance=nfb.disturbance(nfb.Window(
                               nfb.Sinusoid(5.0, 18 * np.pi), 1.0, 2.0)))
    fs = compile_interconnect(loop)
    assert solver_hints(fs) == solver_hints(loop)
    a = nfb.simulate(loop, 3.0, backend='scheduled')
    b = nfb.simulate(fs, 3.0, backend='scheduled')
    assert b.backend == 'scheduled' and np.array_equal(a.states, b.states)
    c = nfb.simulate(fs, 3.0)                  # auto: the loop compiles
    assert c.backend == 'compiled' and c.segments == b.segments
    np.testing.assert_allclose(c.states, b.states, rtol=1e-9, atol=1e-11)


def test_simulate_rejects_bad_tolerances():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    with pytest.raises(ValueError, match='rtol'):
        nfb.simulate(loop, 1.0, rtol=-1.0)
    with pytest.raises(ValueError, match='atol'):
        nfb.simulate(loop, 1.0, atol=0.0)


def test_a_response_of_a_loop_without_inputs_plots():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           disturbance=nfb.constant_disturbance(5.0))
    assert loop.ninputs == 0
    resp = nfb.simulate(loop, 0.5)
    cplt = resp.plot()
    assert len(cplt.axes.ravel()) == loop.noutputs
    plt.close('all')
