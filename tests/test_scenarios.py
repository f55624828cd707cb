"""End-to-end: the paper's scenarios, the claims of SPEC §8, and the
outputs of `nfblocks paper`."""

import json
import math
import os

import numpy as np
import pytest

import nfblocks as nfb
import nfblocks.scenarios as sc
from nfblocks import paper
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


def test_build_errors():
    with pytest.raises(ValueError, match='scenario'):
        sc.build(5, 'nfn')
    with pytest.raises(ValueError, match='controller'):
        sc.build(1, 'ctpd')
    with pytest.raises(ValueError, match='tau_d'):
        sc.build(2, 'nfn', tau_d=3.0)


def test_scenario_settings_are_the_papers():
    s = sc.build(2, 'nfn')
    blocks = {b.name: b for b in s.system.syslist}
    nfn = blocks['nfn'].model
    assert np.allclose(nfn.centres, [[-35, -15, 30, 75, 100],
                                     [10, 20, 75, 110, 170]])
    assert blocks['robust'].kind == 'linear'
    assert np.allclose(blocks['robust'].gain, 300 * np.eye(2))
    assert np.allclose(blocks['torque'].Kv, 20 * np.eye(2))
    assert np.allclose(blocks['error'].Lambda, 5 * np.eye(2))
    assert np.allclose(blocks['disturbance'].output(3.0, [], []), 20.0)
    s3 = sc.build(3, 'ctpd')
    plant = [b for b in s3.system.syslist if b.name == 'plant'][0]
    assert plant.model_at(4.9).m2 == 1.0 and plant.model_at(5.0).m2 == 0.8
    ctpd = [b for b in s3.system.syslist if b.name == 'ctpd'][0]
    assert ctpd.model.m2 == 1.0          # the nominal model does not see it
    s4 = sc.build(4, 'nfn')
    d = [b for b in s4.system.syslist if b.name == 'disturbance'][0]
    assert np.allclose(d.output(10 + 1 / 36, [], []), 15.0)
    assert np.allclose(d.output(25.0, [], []), 0.0)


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
    assert sorted(os.path.basename(p) for p in paths) == [
        f'fig{k}.png' for k in range(3, 10)]
    for p in paths:
        assert os.path.getsize(p) > 10_000
    # the claims SPEC §8 lists hold under our readings (report any that
    # does not: this assertion documents the current state)
    verdicts = {(c['scenario'], c.get('reading')): c['holds'] for c in claims}
    assert verdicts[(1, None)] and verdicts[(2, None)]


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
