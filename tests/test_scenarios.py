"""End-to-end: the paper's scenarios, the claims of SPEC §8, and the
outputs of `nfblocks paper`."""

import json
import os

import numpy as np
import pytest

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.blocks.ctpd import ctpd_model
from nfblocks.blocks.nfn import nfn_model
from nfblocks.blocks.nn import nn_model
from nfblocks.blocks.plant import plant_model
from nfblocks.paper import report as paper
from nfblocks.cli import main as cli_main


@pytest.fixture(scope='module')
def results():
    return paper.run_all(progress=False)


def test_build_every_documented_key():
    expected = {1: {'nfn', 'nn'},
                2: {'nfn', 'ctpd', 'ctpd_kp400', 'nfn_no_disturbance',
                    'ctpd_no_disturbance'},
                3: {'nfn', 'ctpd'}, 4: {'nfn', 'ctpd'}}
    assert {k: set(v) for k, v in sc.CONTROLLERS.items()} == expected
    for k, ctrls in expected.items():
        for c in ctrls:
            s = sc.build(k, c)
            assert s.T == 30.0
            assert s.X0.shape == (s.system.nstates,)
            assert np.allclose(np.diff(s.timepts), 0.01)
            assert s.timepts[-1] == pytest.approx(30.0)
            n_expected = 104 if c.startswith('nfn') else (
                24 if c == 'nn' else 4)
            assert s.system.nstates == n_expected


@pytest.mark.parametrize('T, dt, points', [
    (1.0, 0.3, 5), (1.0, 5.0, 2), (1.0, 0.25, 5), (2.0, 0.1, 21)])
def test_the_grid_ends_at_T_with_points_at_most_dt_apart(T, dt, points):
    # dt that does not divide T shrinks to T / ceil(T / dt); the horizon is
    # never cut short (T=1, dt=0.3 ended at 0.9 s) nor one point (dt > T)
    t = sc.build(1, 'nfn', T=T, dt=dt).timepts
    assert t[0] == 0.0 and t[-1] == T and t.size == points
    assert np.allclose(np.diff(t), T / (points - 1))
    assert np.diff(t).max() <= dt + 1e-12


def test_build_errors():
    with pytest.raises(ValueError, match='scenario'):
        sc.build(5, 'nfn')
    with pytest.raises(ValueError, match='scenario'):
        sc.run(9)
    with pytest.raises(TypeError, match='T'):
        sc.build(1, 'nfn', T='long')
    with pytest.raises(TypeError, match='tau_d'):
        sc.build(3, 'nfn', tau_d='a')
    with pytest.raises(TypeError, match='arm'):
        sc.build(1, 'nfn', arm=nfb.ThreeLinkArm())
    with pytest.raises(ValueError, match='bound'):
        sc.build(1, 'nn', bound=10.0)
    with pytest.raises(ValueError, match='window'):
        sc.metrics(sc.build(1, 'nn', T=0.1).simulate(), (5.0,))
    with pytest.raises(ValueError, match='controller'):
        sc.build(1, 'ctpd')
    with pytest.raises(ValueError, match='tau_d'):
        sc.build(2, 'nfn', tau_d=3.0)


def blocks_of(scenario, controller):
    return {b.name: b for b in sc.build(scenario, controller).system.syslist}


def test_scenario_settings_are_the_papers():
    """Section 6's settings, read back from the built blocks."""
    arm_values = dict(m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8)
    for k, ctrls in sc.CONTROLLERS.items():
        for c in ctrls:
            b = blocks_of(k, c)
            plant = b['plant']
            model_at = plant_model(plant)
            assert {p: getattr(model_at(0.0), p) for p in arm_values} == \
                arm_values and model_at(0.0).friction_model is None
            assert np.allclose(plant.params['masses'], [1.0, 1.0])
            assert np.allclose(b['error'].params['Lambda'], 5 * np.eye(2))
            assert np.allclose(b['reference'].output(0.7, [], [])[:2],
                               [np.sin(0.7), np.cos(0.7)])
            if c.startswith('nfn'):
                nfn = nfn_model(b['nfn'])
                assert np.allclose(nfn.centres, [[-35, -15, 30, 75, 100],
                                                 [10, 20, 75, 110, 170]])
                assert np.allclose(nfn.Df, [1.8, 1.5])
                assert nfn.terms.is_first_order and nfn.terms.nterms == 10
                assert np.allclose(nfn.terms.sigmoid, (0.5, 0.4, 0.3))
                assert np.allclose(b['torque'].params['Kv'], 20 * np.eye(2))
                # v = 300 e in scenarios 2-4 (restoring sign), none in 1
                if k == 1:
                    assert 'robust' not in b
                else:
                    assert b['robust'].input_labels == ['e[0]', 'e[1]']
                    assert np.allclose(b['robust'].params['robust_gain'],
                                       300 * np.eye(2))
            elif c == 'nn':
                nn = nn_model(b['nn'])
                assert np.allclose(nn.F, 50.0)
                assert np.allclose(nn.terms.sigmoid, (0.6, 0.5, 0.4))
                assert nn.terms.nterms == 10 and 'robust' not in b
            else:
                ctpd = b['ctpd']
                Kp = 400.0 if c == 'ctpd_kp400' else 100.0
                assert np.allclose(ctpd.params['Kp'], Kp * np.eye(2))
                assert np.allclose(ctpd.params['Kv'], 20 * np.eye(2))
                assert ctpd_model(ctpd) == nfb.TwoLinkArm()  # nominal model
            dist = b.get('disturbance')
            if k == 2 and not c.endswith('no_disturbance'):
                assert np.allclose(dist.output(3.0, [], []), [20.0, 20.0])
            elif k == 4:
                # 10 + 5 sin(18 pi t) on both joints for 10 <= t < 20
                for t in (10.0, 10 + 1 / 36, 13.3, 19.99):
                    assert np.allclose(dist.output(t, [], []),
                                       10 + 5 * np.sin(18 * np.pi * t))
                for t in (9.99, 20.0, 25.0):
                    assert np.allclose(dist.output(t, [], []), 0.0)
            else:
                assert dist is None
            if k == 3:
                assert model_at(4.9).m2 == 1.0
                assert model_at(5.0).m2 == 0.8
                assert plant.breakpoints == (5.0,)
            else:
                assert plant.breakpoints == ()


def test_scenario1_nfn_beats_nn(results):
    nfn = results[1]['nfn']['metrics']['mse']
    nn = results[1]['nn']['metrics']['mse']
    assert nfn[0] < nn[0] and nfn[1] < nn[1]


def window_mse(run, window):
    return np.array(sc.metrics(run['response'], window)['mse_window'])


def test_scenario2_disturbance_hurts_ctpd_far_more(results):
    s2 = results[2]
    w = sc._WINDOWS[2]
    d_ct = window_mse(s2['ctpd'], w) - window_mse(s2['ctpd_no_disturbance'],
                                                   w)
    d_nfn = window_mse(s2['nfn'], w) - window_mse(s2['nfn_no_disturbance'],
                                                   w)
    assert np.all(d_ct >= 5 * np.maximum(d_nfn, 0)) and np.all(d_ct > 0)
    # Kp = 400 helps CT-PD, the NFN stays better
    c100, c400 = window_mse(s2['ctpd'], w), window_mse(s2['ctpd_kp400'], w)
    nf = window_mse(s2['nfn'], w)
    assert np.all(c400 < c100) and np.all(nf < c400)


def test_ctpd_exact_model_error_vanishes_without_disturbance(results):
    resp = results[2]['ctpd_no_disturbance']['response']
    late = resp.time >= 5.0
    for i in range(2):
        e = resp.outputs[resp.output_labels.index(f'e[{i}]')]
        assert np.abs(e[late]).max() < 1e-6


def test_steady_ctpd_error_under_constant_disturbance(results):
    """CT-PD with tau_d = 20: the error obeys dde + Kv de + Kp e =
    M(q)^-1 tau_d, so with slowly varying M it hovers around
    M(q)^-1 tau_d / Kp; check the average against that at each time."""
    resp = results[2]['ctpd']['response']
    arm = nfb.TwoLinkArm()
    late = resp.time >= 5.0
    q = np.vstack([resp.outputs[resp.output_labels.index(f'q[{i}]')]
                   for i in range(2)])
    e = np.vstack([resp.outputs[resp.output_labels.index(f'e[{i}]')]
                   for i in range(2)])
    pred = np.array([np.linalg.solve(arm.inertia(qq), [20.0, 20.0]) / 100
                     for qq in q.T]).T
    # the error lags the prediction (second-order filter at 10 rad/s vs a
    # 1 rad/s trajectory): compare means over the window
    assert np.allclose(e[:, late].mean(axis=1), pred[:, late].mean(axis=1),
                       rtol=0.1, atol=2e-3)


def test_every_claim_is_evaluated_and_reported(results, tmp_path):
    data, paths = paper.write_outputs(results, str(tmp_path), 1.0)
    with open(tmp_path / 'results.json') as f:
        saved = json.load(f)
    assert saved == json.loads(json.dumps(data))
    assert set(saved['scenarios']) == {'1', '2', '3', '4'}
    for k, ctrls in sc.CONTROLLERS.items():
        assert set(saved['scenarios'][str(k)]) == set(ctrls)
        for c in ctrls:
            m = saved['scenarios'][str(k)][c]
            assert len(m['mse']) == 2 and len(m['max_abs_e']) == 2
            assert len(m['rms_tau']) == 2
            assert (m['mse_window'] is None) == (k == 1)
    assert saved['scenarios']['1']['nfn']['paper_mse'] == [0.0843, 0.0274]
    claims = saved['claims']
    assert {c['scenario'] for c in claims} >= {1, 2, 3, 4}
    for c in claims:
        assert isinstance(c['holds'], bool) and c['evidence']
    report = (tmp_path / 'report.md').read_text()
    for c in claims:
        assert c['claim'] in report
    assert '0.0843' in report and 'Readings used' in report
    assert sorted(os.path.basename(p) for p in paths) == sorted(
        [f'fig{k}.png' for k in range(3, 10)]
        + ['torques4.png', 'weights1.png'])
    for p in paths:
        assert os.path.getsize(p) > 10_000
    assert set(saved['alternatives']) == set(paper.ALTERNATIVES)
    for key, alt in saved['alternatives'].items():
        assert alt['description'] == paper.ALTERNATIVES[key][3]
        assert alt['runs']
    for c in saved['checks']:
        assert c['check'] in report and c['holds'] in (True, False, None)
    # every claim of SPEC §8 holds under our readings (report.md states it
    # with numbers; if a reading changes and a claim fails, this says which)
    failing = [c['claim'] for c in claims if not c['holds']]
    assert not failing
    assert len([c for c in claims if not c.get('reading')]) == 6
    assert all(c['holds'] for c in saved['checks'])


def test_event_degrades_ctpd_in_absolute_terms(results):
    """Independent of the 5x criterion: after each event, CT-PD's window
    MSE on joint 2 is above the NFN's, and above its own undisturbed
    value by more than the NFN's rise."""
    for k in (2, 3, 4):
        w = sc._WINDOWS[k]
        ct = window_mse(results[k]['ctpd'], w)
        nf = window_mse(results[k]['nfn'], w)
        ct0 = window_mse(results[2]['ctpd_no_disturbance'], w)
        nf0 = window_mse(results[2]['nfn_no_disturbance'], w)
        assert ct[1] > nf[1]
        assert ct[1] - ct0[1] > abs(nf[1] - nf0[1])


def test_default_tolerances_reproduce_tight_run():
    """The documented solver defaults give the MSE to 1e-4 relative."""
    s = sc.build(1, 'nfn', T=10.0)
    loose = sc.metrics(s.simulate())['mse']
    tight = sc.metrics(s.simulate(rtol=1e-10, atol=1e-12))['mse']
    assert np.allclose(loose, tight, rtol=1e-4)


def test_cli_paper_help_and_version(capsys):
    assert cli_main(['--version']) == 0
    assert nfb.__version__ in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli_main(['paper', '--help'])
    assert '--out' in capsys.readouterr().out
    assert cli_main([]) == 2


def test_paper_trajectories_are_saved_and_load_back(results, tmp_path):
    paths = paper.write_trajectories(results, str(tmp_path / 'traj'))
    assert len(paths) == sum(len(r) for r in results.values())
    resp = results[4]['ctpd']['response']
    back = nfb.load(str(tmp_path / 'traj' / '4_ctpd.npz'))
    np.testing.assert_array_equal(back.time, resp.time)
    np.testing.assert_array_equal(back.states, resp.states)
    np.testing.assert_array_equal(back.outputs, resp.outputs)
    assert back.output_labels == resp.output_labels
    assert back.state_labels == resp.state_labels
    assert sc.metrics(back, (10.0, 20.0)) == sc.metrics(resp, (10.0, 20.0))
