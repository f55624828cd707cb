"""FMU parameters as the Model Exchange block's run-time params: tunable
ones set in event mode without re-initializing, fixed ones by
re-initialization, a schedule of tunable values as time events (scenario
3's payload drop on the bundled arm FMU), and a params sweep."""

import numpy as np
import pytest

pytest.importorskip('fmpy')

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402
from nfblocks.paper.scenarios import build                # noqa: E402

TOL = dict(rtol=1e-10, atol=1e-12)


def _recording(plant):
    """Record the FMI calls made through the block's instance."""
    inst, seen = plant.fmu, []
    call = inst.call

    def recorded(fname, *args, **kw):
        seen.append(fname)
        return call(fname, *args, **kw)
    inst.call = recorded
    return seen


def _pair(plant, arm):
    ctrl = nfb.ctpd_controller(nfb.TwoLinkArm())
    q0 = dict(q0=[0.3, -0.2])
    return (nfb.closed_loop(plant, ctrl),
            nfb.closed_loop(nfb.arm_plant(arm, **q0), ctrl))


def test_fmu_parameters_are_block_params(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, parameters={'m2': 0.9})
    assert set(plant.params) == {'m1', 'm2', 'a1', 'a2', 'g', 'h_max'}
    assert plant.params['m2'] == 0.9 and plant.params['m1'] == 1.0


def test_tunable_parameter_set_in_event_mode_without_reset(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3, 'q2': -0.2})
    seen = _recording(plant)
    loop_f, loop_p = _pair(plant, nfb.TwoLinkArm(m2=0.6))
    rf = nfb.simulate(loop_f, 2.0, params={'m2': 0.6}, backend='scheduled', **TOL)
    rp = nfb.simulate(loop_p, 2.0, backend='scheduled', **TOL)
    np.testing.assert_allclose(rf.states, rp.states, rtol=0, atol=1e-8)
    assert 'fmi2Reset' not in seen and 'fmi2EnterEventMode' in seen
    # back to the default: set back in event mode, the same as a fresh block
    seen.clear()
    r1 = nfb.simulate(loop_f, 2.0, backend='scheduled', **TOL)
    assert 'fmi2Reset' not in seen
    fresh, _ = _pair(nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3, 'q2': -0.2}),
                     nfb.TwoLinkArm())
    np.testing.assert_array_equal(
        r1.states, nfb.simulate(fresh, 2.0, backend='scheduled', **TOL).states)


def test_fixed_parameter_reinitializes(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3, 'q2': -0.2})
    seen = _recording(plant)
    loop_f, loop_p = _pair(plant, nfb.TwoLinkArm(m1=1.4, a2=0.8))
    rf = nfb.simulate(loop_f, 1.0, params={'m1': 1.4, 'a2': 0.8}, backend='scheduled',
                      **TOL)
    rp = nfb.simulate(loop_p, 1.0, backend='scheduled', **TOL)
    assert 'fmi2Reset' in seen
    np.testing.assert_allclose(rf.states, rp.states, rtol=0, atol=1e-8)


def test_scenario_3_payload_drop_on_the_fmu(arm_fmu):
    """Scenario 3 (m2: 1 -> 0.8 kg at t = 5 s) with the FMU plant, the drop
    a scheduled tunable m2, matches the Python plant's model schedule."""
    sc = build(3, 'ctpd', T=6.0)
    plant = nfmu.fmu_plant(arm_fmu, schedule=[(5.0, {'m2': 0.8})])
    assert plant.events.times.tolist() == [5.0]
    loop = nfmu.replace_subsystem(sc.system, plant)
    rf = nfb.simulate(loop, sc.timepts, X0=sc.X0, **TOL)
    rp = nfb.simulate(sc.system, sc.timepts, X0=sc.X0, backend='scheduled', **TOL)
    assert [(e.time, e.kind) for e in rf.block_events] == [(5.0, 'time')]
    scale = np.abs(rp.states).max()
    np.testing.assert_allclose(rf.states, rp.states, rtol=0, atol=1e-7 * scale)
    # the drop matters: without it the runs part
    rn = nfb.simulate(nfmu.replace_subsystem(sc.system, nfmu.fmu_plant(arm_fmu)),
                      sc.timepts, X0=sc.X0, **TOL)
    assert np.abs(rn.states - rp.states).max() > 1e-4 * scale


def test_schedule_is_checked(arm_fmu):
    with pytest.raises(nfmu.FMUValueError, match=r"'m1'.*fixed.*tunable"):
        nfmu.fmu_plant(arm_fmu, schedule=[(1.0, {'m1': 2.0})])
    with pytest.raises(nfmu.FMUValueError, match="not a Real parameter"):
        nfmu.fmu_plant(arm_fmu, schedule=[(1.0, {'mass': 2.0})])
    with pytest.raises(nfmu.FMUValueError, match="must increase"):
        nfmu.fmu_plant(arm_fmu, schedule=[(2.0, {'m2': 0.5}), (1.0, {'m2': 0.7})])


def test_sweep_over_an_fmu_parameter(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3, 'q2': -0.2})
    loop_f, _ = _pair(plant, nfb.TwoLinkArm())
    res = nfb.sweep(loop_f, nfb.grid(m2=[0.6, 1.2]), 1.0, backend='scheduled',
                    metrics={'final': lambda r: r.states[:, -1].tolist()}, **TOL)
    assert [r['status'] for r in res.records] == ['ok', 'ok']
    for rec, m2 in zip(res.records, (0.6, 1.2)):
        _, loop_p = _pair(nfmu.fmu_plant(arm_fmu), nfb.TwoLinkArm(m2=m2))
        rp = nfb.simulate(loop_p, 1.0, backend='scheduled', **TOL)
        np.testing.assert_allclose(rec['metrics']['final'], rp.states[:, -1], atol=1e-8)


def test_tunable_parameter_run_matches_fmpy(arm_fmu):
    """The arm swinging freely (zero torques) with m2 = 0.6 given at run
    time (set in event mode after initialization) is fmpy's Model
    Exchange run of the same file with m2 = 0.6 set before
    initialization."""
    import fmpy
    start = {'q1': 0.4, 'q2': -0.3}
    plant = nfmu.fmu_plant(arm_fmu, start_values=start)
    t = np.linspace(0, 2, 201)
    ours = nfb.simulate(plant, t, inputs=np.zeros(4), params={'m2': 0.6}, **TOL)
    ref = fmpy.simulate_fmu(str(arm_fmu), fmi_type='ModelExchange', solver='CVode',
                            relative_tolerance=1e-10, output_interval=0.01, stop_time=2.0,
                            start_values={**start, 'm2': 0.6}, output=['q1', 'q2'])
    keep = np.isin(np.round(ref['time'], 9), np.round(t, 9))
    np.testing.assert_allclose(ours.states[0], ref['q1'][keep], atol=1e-7)
    np.testing.assert_allclose(ours.states[1], ref['q2'][keep], atol=1e-7)
    # and differs from the default m2 by much more than that
    default = nfb.simulate(plant, t, inputs=np.zeros(4), **TOL)
    assert np.abs(default.states[1] - ours.states[1]).max() > 1e-2


def test_params_reach_the_fmu_outside_simulate(arm_fmu):
    """A linearization (or any kernel call) with params gives the FMU those
    values first: the Jacobian with m2 = 2 is the m2 = 2 arm's, and with
    the defaults again the m2 = 1 arm's."""
    plant = nfmu.fmu_plant(arm_fmu)
    x, u = np.array([0.3, -0.5, 0.2, 0.1]), np.array([1.0, -2.0, 0.0, 0.0])
    for m2 in (2.0, 1.0):
        got = plant.jacobian(0.0, x, u, params={'m2': m2})
        want = nfb.arm_plant(nfb.TwoLinkArm(m2=m2)).jacobian(0.0, x, u)
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
    nfb.simulate(plant, 0.1, inputs=np.zeros(4), params={'m2': 2.0})
    lin = nfb.linearize_at(plant, x, u, params={'m1': 1.0, 'm2': 1.0})
    np.testing.assert_allclose(lin.A, nfb.arm_plant(nfb.TwoLinkArm()).jacobian(0.0, x, u)[0],
                               rtol=0, atol=1e-12)


@pytest.mark.filterwarnings("ignore:Unused")
def test_two_instances_of_one_fmu_take_their_own_params(arm_fmu):
    # one params dict serves every block: a plain 'm2' reaches both arms;
    # 'arm1.m2' and 'arm2.m2' (block-qualified) give each its own
    import control as ct
    loops = []
    for k in (1, 2):
        plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3, 'q2': -0.2},
                               name=f'arm{k}')
        loops.append(nfb.closed_loop(
            plant, nfb.ctpd_controller(nfb.TwoLinkArm(), name=f'ctrl{k}'),
            name=f'loop{k}'))
    both = ct.interconnect(loops, inplist=[], outlist=[
        f'loop{k}.q[{j}]' for k in (1, 2) for j in (0, 1)],
        outputs=['q1[0]', 'q1[1]', 'q2[0]', 'q2[1]'], name='both')
    r = nfb.simulate(both, 1.0, params={'m2': 5.0, 'arm1.m2': 0.6,
                                        'arm2.m2': 1.2},
                     backend='scheduled', **TOL)
    for k, m2 in ((1, 0.6), (2, 1.2)):
        _, native = _pair(nfmu.fmu_plant(arm_fmu), nfb.TwoLinkArm(m2=m2))
        rn = nfb.simulate(native, 1.0, backend='scheduled', **TOL)
        got = r.outputs[2 * (k - 1):2 * k]
        np.testing.assert_allclose(got, rn.outputs[:2], atol=1e-8)
