"""The FMU plant in the paper's closed loop: Model Exchange block and
co-simulation master (issue 5)."""

import os
import shutil

import numpy as np
import pytest

pytest.importorskip('fmpy')
if shutil.which(os.environ.get('CC', 'cc')) is None and shutil.which('gcc') is None:
    pytest.skip('no C compiler', allow_module_level=True)

import control as ct                                     # noqa: E402
import nfblocks as nfb                                   # noqa: E402
from nfblocks import fmu as nfmu                         # noqa: E402
from nfblocks.paper.scenarios import build                     # noqa: E402


def _q(resp, labels=('q[0]', 'q[1]')):
    return resp.outputs[[resp.output_labels.index(s) for s in labels]]


@pytest.fixture(scope='module')
def scenario1():
    return build(1, 'nfn', T=10.0)


@pytest.fixture(scope='module')
def python_run(scenario1):
    return scenario1.simulate()


def test_scenario1_me_fmu_equals_python_plant(arm_fmu, scenario1, python_run):
    loop = nfmu.replace_subsystem(scenario1.system, nfmu.fmu_plant(arm_fmu))
    assert loop.state_labels == scenario1.system.state_labels
    assert loop.output_labels == scenario1.system.output_labels
    resp = nfb.simulate(loop, scenario1.timepts, scenario1.U, scenario1.X0)
    assert resp.backend == 'scheduled'       # an FMU block runs in Python
    np.testing.assert_allclose(resp.states, python_run.states, rtol=0, atol=1e-8)
    np.testing.assert_allclose(resp.outputs, python_run.outputs, rtol=0, atol=1e-8)


def test_closed_loop_accepts_fmu_plant(arm_fmu):
    arm = nfb.TwoLinkArm()
    loop_f = nfb.closed_loop(nfmu.fmu_plant(arm_fmu), nfb.ctpd_controller(arm))
    loop_p = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    rf, rp = nfb.simulate(loop_f, 2.0), nfb.simulate(loop_p, 2.0)
    np.testing.assert_allclose(rf.outputs, rp.outputs, atol=1e-8)


def test_cosimulation_1ms_within_1e3_rad_over_10s(arm_fmu, scenario1, python_run):
    resp = nfmu.cosimulate(arm_fmu, scenario1.system, 10.0, 1e-3, X0=scenario1.X0,
                           timepts=scenario1.timepts)
    assert resp.output_labels == python_run.output_labels
    assert resp.state_labels == python_run.state_labels
    assert resp.input_labels == python_run.input_labels
    np.testing.assert_array_equal(resp.time, python_run.time)
    err = np.abs(_q(resp) - _q(python_run)).max()
    assert err < 1e-3
    info = resp.run_info            # one RunInfo, as simulate's responses
    assert info.backend == 'cosimulation' and info.wall_time > 0
    assert info.nfev == resp.ndosteps > 0
    # the FMU's states are reported under the plant's state names
    ip = [resp.state_labels.index(f'plant{ct.config.defaults["iosys.state_name_delim"]}q[{i}]')
          for i in range(2)]
    np.testing.assert_array_equal(resp.states[ip], _q(resp))


def test_cosimulation_error_shrinks_with_step(arm_fmu):
    sc = build(1, 'nfn', T=1.0)
    ref = sc.simulate(rtol=1e-10, atol=1e-12)
    errs = []
    for step in (2e-3, 1e-3, 5e-4):
        resp = nfmu.cosimulate(arm_fmu, sc.system, sc.T, step, timepts=sc.timepts)
        errs.append(np.abs(_q(resp) - _q(ref)).max())
    assert errs[0] > errs[1] > errs[2]
    assert errs[0] / errs[2] > 4          # second order with the default hold
    # plain sample-and-hold is first order, and still converges
    sh = [np.abs(_q(nfmu.cosimulate(arm_fmu, sc.system, sc.T, step, timepts=sc.timepts,
                                    hold='sample')) - _q(ref)).max()
          for step in (1e-3, 5e-4)]
    assert sh[0] > sh[1] and sh[0] > errs[1]


def test_cosimulation_rerun_reproduces_exactly(arm_fmu):
    sc = build(1, 'nfn', T=1.0)
    with nfmu.Cosimulation(arm_fmu, sc.system, step=1e-3) as master:
        r1 = master.run(sc.T, timepts=sc.timepts)
        r2 = master.run(sc.T, timepts=sc.timepts)       # fmi2Reset, initialize again
    np.testing.assert_array_equal(r1.outputs, r2.outputs)
    np.testing.assert_array_equal(r1.states, r2.states)
    r3 = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, timepts=sc.timepts)
    np.testing.assert_array_equal(r1.states, r3.states)


def test_cosimulation_start_values_and_parameters(arm_fmu):
    sc = build(1, 'nfn', T=1.0, arm=nfb.TwoLinkArm(m2=0.8))
    x0 = sc.X0.copy()
    d = ct.config.defaults['iosys.state_name_delim']
    x0[sc.system.state_labels.index(f'plant{d}q[1]')] = 0.3
    ref = nfb.simulate(sc.system, sc.timepts, sc.U, x0)
    resp = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, X0=x0, timepts=sc.timepts,
                           parameters={'m2': 0.8})
    assert resp.states[sc.system.state_labels.index(f'plant{d}q[1]'), 0] == 0.3
    assert np.abs(_q(resp) - _q(ref)).max() < 1e-3
    wrong = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, X0=x0, timepts=sc.timepts)
    assert np.abs(_q(wrong) - _q(ref)).max() > 10 * np.abs(_q(resp) - _q(ref)).max()


def _pd(prefix, q0, name):
    """Static PD law tau = 50 (q0 - q) - 10 dq on signals prefix q/dq."""
    def out(t, x, u, params=None):
        q, dq = u[:2], u[2:]
        return 50.0 * (np.asarray(q0) - q) - 10.0 * dq + np.array([20.0, 5.0])
    return ct.NonlinearIOSystem(
        None, out, inputs=[f'{prefix}q[0]', f'{prefix}q[1]', f'{prefix}dq[0]', f'{prefix}dq[1]'],
        outputs=[f'{prefix}tau[0]', f'{prefix}tau[1]'], name=name)


def _mapping(prefix):
    # the parameters too: they are the blocks' run-time params, which
    # python-control gives one name space per loop, so two instances with
    # different masses need different names
    names = {k: prefix + v for k, v in nfmu.BUNDLED_MAPPING.items()}
    names.update({p: prefix + p for p in ('m1', 'm2', 'a1', 'a2', 'g', 'h_max')})
    return names


def test_two_me_instances_in_one_loop_stay_independent(arm_fmu):
    pa = nfmu.fmu_plant(arm_fmu, name='pa', mapping=_mapping('a_'))
    pb = nfmu.fmu_plant(arm_fmu, name='pb', mapping=_mapping('b_'), parameters={'m2': 0.5})
    both = ct.interconnect([pa, pb, _pd('a_', [1.0, 0.5], 'ca'), _pd('b_', [-0.5, 1.0], 'cb')],
                           inputs=['a_tau_d[0]', 'a_tau_d[1]', 'b_tau_d[0]', 'b_tau_d[1]'],
                           outputs=['a_q[0]', 'a_q[1]', 'b_q[0]', 'b_q[1]'])
    r = nfb.simulate(both, 2.0, backend='python-control')
    for prefix, arm, q0, rows in (('a_', nfb.TwoLinkArm(), [1.0, 0.5], slice(0, 2)),
                                  ('b_', nfb.TwoLinkArm(m2=0.5), [-0.5, 1.0], slice(2, 4))):
        single = ct.interconnect(
            [nfb.arm_plant(arm, inputs=[prefix + s for s in ('tau[0]', 'tau[1]', 'tau_d[0]',
                                                             'tau_d[1]')],
                           outputs=[prefix + s for s in ('q[0]', 'q[1]', 'dq[0]', 'dq[1]')]),
             _pd(prefix, q0, 'c')],
            inputs=[prefix + 'tau_d[0]', prefix + 'tau_d[1]'],
            outputs=[prefix + 'q[0]', prefix + 'q[1]'])
        rs = nfb.simulate(single, 2.0, backend='python-control')
        np.testing.assert_allclose(r.outputs[rows], rs.outputs, atol=1e-8)


def test_two_cs_instances_in_one_loop_stay_independent(arm_fmu):
    rest = [_pd('a_', [1.0, 0.5], 'ca'), _pd('b_', [-0.5, 1.0], 'cb')]
    both = nfmu.cosimulate(
        {'pa': {'path': arm_fmu, 'mapping': _mapping('a_')},
         'pb': {'path': arm_fmu, 'mapping': _mapping('b_'), 'parameters': {'m2': 0.5}}},
        rest, 1.0, 1e-3)
    a = nfmu.cosimulate(arm_fmu, rest[0], 1.0, 1e-3, mapping=_mapping('a_'), name='pa')
    b = nfmu.cosimulate(arm_fmu, rest[1], 1.0, 1e-3, mapping=_mapping('b_'), name='pb',
                        parameters={'m2': 0.5})
    for single in (a, b):
        for lab in single.output_labels:
            np.testing.assert_array_equal(both.outputs[both.output_labels.index(lab)],
                                          single.outputs[single.output_labels.index(lab)])
    assert not np.allclose(_q(both, ('a_q[0]',)), _q(both, ('b_q[0]',)))


def _bad_torque(value, t_bad):
    def out(t, x, u, params=None):
        return np.full(2, value if t >= t_bad else 1.0)
    return ct.NonlinearIOSystem(None, out, inputs=['q[0]'], outputs=['tau[0]', 'tau[1]'],
                                name='bad')


@pytest.mark.parametrize('value, status', [(np.nan, 'Error'), (1e305, 'Discard')])
def test_fmu_error_stops_the_run_with_time_and_status(arm_fmu, value, status):
    with pytest.raises(nfmu.FMUError) as info:
        nfmu.cosimulate(arm_fmu, _bad_torque(value, 0.25), 1.0, 0.01)
    err = info.value
    assert err.status == status and err.function == 'fmi2DoStep'
    assert err.time == pytest.approx(0.25)
    assert f'fmi2{status}' in str(err) and 't = 0.25' in str(err)
    assert err.result.time[-1] == pytest.approx(0.25)
    assert np.all(np.isfinite(_q(err.result)))     # the FMU's last good state


def test_cosimulate_argument_checks(arm_fmu, scenario1):
    with pytest.raises(ValueError, match='step'):
        nfmu.cosimulate(arm_fmu, scenario1.system, 1.0, -1e-3)
    with pytest.raises(ValueError, match='X0'):
        nfmu.cosimulate(arm_fmu, scenario1.system, 1.0, 1e-3, X0=[0.0, 1.0])
    lonely = ct.NonlinearIOSystem(None, lambda t, x, u, p: u, inputs=['zz'],
                                  outputs=['tau[0]'], name='lonely')
    with pytest.raises(ValueError, match=r"\['zz'\].*mapping"):
        nfmu.cosimulate(arm_fmu, lonely, 1.0, 1e-3)
    with pytest.raises(ValueError, match='timepts'):
        nfmu.cosimulate(arm_fmu, scenario1.system, 1.0, 1e-3, timepts=[0.5, 0.2])


def test_output_grid_off_the_communication_grid(arm_fmu):
    sc = build(1, 'nfn', T=0.5)
    grid = np.array([0.0, 0.1234, 0.25, 0.5])
    resp = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, timepts=grid)
    np.testing.assert_array_equal(resp.time, grid)
    ref = nfb.simulate(sc.system, grid, sc.U, sc.X0)
    assert np.abs(_q(resp) - _q(ref)).max() < 1e-3


def test_rest_solver_solve_ivp(arm_fmu):
    sc = build(1, 'nfn', T=0.5)
    a = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, timepts=sc.timepts)
    b = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, timepts=sc.timepts, method='RK45',
                        solve_ivp_kwargs={'rtol': 1e-10, 'atol': 1e-12})
    assert np.abs(_q(a) - _q(b)).max() < 1e-6


def test_cosimulation_x0_defaults_to_the_loop_x0(arm_fmu):
    sc = build(1, 'nfn', T=0.2)
    a = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3)
    b = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-3, X0=sc.system.x0)
    np.testing.assert_array_equal(a.states, b.states)


def test_loop_not_wired_by_name_is_refused(arm_fmu):
    """cosimulate/replace_subsystem rewire by signal name; a loop with an
    explicit -1 gain would silently become positive feedback: refused."""
    import numpy as np
    plant = nfb.arm_plant(nfb.TwoLinkArm())
    K = np.hstack([np.eye(2) * 100, np.eye(2) * 20])
    ctrl = ct.ss([], np.zeros((0, 4)), np.zeros((2, 0)), K,
                 inputs=['q[0]', 'q[1]', 'dq[0]', 'dq[1]'],
                 outputs=['tau[0]', 'tau[1]'], name='ctrl')
    loop = ct.interconnect(
        [plant, ctrl],
        connections=[['plant.tau[0]', '-ctrl.tau[0]'],
                     ['plant.tau[1]', '-ctrl.tau[1]'],
                     ['ctrl.q[0]', 'plant.q[0]'], ['ctrl.q[1]', 'plant.q[1]'],
                     ['ctrl.dq[0]', 'plant.dq[0]'],
                     ['ctrl.dq[1]', 'plant.dq[1]']],
        outlist=['plant.q[0]', 'plant.q[1]'], outputs=['q[0]', 'q[1]'],
        check_unused=False, name='L')
    with pytest.raises(ValueError, match=r'plant.tau\[0\] <- -1'):
        nfmu.cosimulate(arm_fmu, loop, 0.1, 1e-3)
    with pytest.raises(ValueError, match='not wired by signal name'):
        nfmu.replace_subsystem(loop, nfb.fmu_plant(arm_fmu))


def test_extrapolated_hold_is_safe_at_jumps_and_off_grid_times(arm_fmu):
    """A step in tau_d at 0.5 s and an output time 1 us before it: the
    extrapolated hold must neither amplify the jump nor lose accuracy
    (it used to hold about 5000 N m for one step)."""
    import numpy as np
    arm = nfb.TwoLinkArm()
    dist = nfb.disturbance(nfb.Window(nfb.Constant(10.0), 0.5))
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           disturbance=dist)
    ref = nfb.simulate(loop, 0.6, rtol=1e-10, atol=1e-12)
    tp = np.sort(np.r_[np.linspace(0, 0.6, 61), 0.5 - 1e-6])
    errs = {}
    for hold in ('extrapolate', 'sample'):
        r = nfmu.cosimulate(arm_fmu, loop, 0.6, 1e-3, timepts=tp, hold=hold)
        errs[hold] = np.abs(r.states[:2, -1] - ref.states[:2, -1]).max()
    assert errs['extrapolate'] < errs['sample'] < 1e-3


def test_do_step_refuses_unbounded_internal_steps(arm_fmu):
    """h_max so small that H / h_max overflows the step count: an Error,
    not a silent single step."""
    from nfblocks.fmu import _fmi
    lib = _fmi.load(arm_fmu)
    inst = _fmi.Instance(lib, _fmi.CS, 'h')
    try:
        inst.set_real([17], [1e-300])
        inst.setup_and_initialize(0.0, [])
        assert inst.f['fmi2DoStep'](inst.c, 0.0, 1.0, 1) == 3   # fmi2Error
    finally:
        inst.free()


def test_non_finite_parameter_is_refused(arm_fmu):
    with pytest.raises(nfmu.FMUError, match='m1'):
        nfb.fmu_plant(arm_fmu, parameters={'m1': float('inf')})
