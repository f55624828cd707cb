"""The calibration study (nfblocks calibrate) and the readings it searches:
scoring, every-window MSEs from running sums, a planted setting found, the
paper rerun under a setting."""

import json
import math
import os

import control as ct
import numpy as np
import pytest

import nfblocks.paper.scenarios as sc
from nfblocks.cli import main as cli_main
from nfblocks.paper.calibrate import (PAPER, Space, WINDOW_GRID, _Sums,
                                      calibrate, load_reading, score,
                                      window_scores)


# ------------------------------------------------------------- scoring

def test_score_is_the_largest_relative_error_and_the_rms_log_ratio():
    mse = {'nfn': [0.0843 * 2, 0.0274], 'nn': [0.1526 / 2, 0.0443 * 1.5]}
    s = score(mse)
    assert s['max_rel_error'] == pytest.approx(1.0)            # 2x
    want = math.sqrt((2 * math.log(2) ** 2 + math.log(1.5) ** 2) / 4)
    assert s['rms_log_ratio'] == pytest.approx(want, rel=1e-12)
    assert score(PAPER) == {'max_rel_error': 0.0, 'rms_log_ratio': 0.0}
    assert score({'nfn': [0.0, 1.0], 'nn': [1.0, 1.0]})['rms_log_ratio'] \
        == math.inf


def _fake_response(T, dt, signals):
    """A response with outputs e[i], r[i] (signals: name -> (2, n))."""
    t = np.linspace(0.0, T, round(T / dt) + 1)
    ys, labels = [], []
    for name in ('e', 'r'):
        for j in (0, 1):
            ys.append(signals[name](t)[j])
            labels.append(f'{name}[{j}]')
    return ct.TimeResponseData(t, np.array(ys), output_labels=labels,
                               issiso=False)


def _records(resps, strides=(1,)):
    m = _Sums(strides)
    return {c: {'metrics': m(r), 'status': 'ok'} for c, r in resps.items()}


def test_every_window_mse_equals_the_mean_over_its_points():
    """The running sums give, for every window on the 0.1-s grid and either
    sampling, what np.mean over the window's points gives."""
    rng = np.random.default_rng(0)
    T, dt = 6.0, 0.01
    amp = rng.uniform(0.5, 2.0, size=(2, 2))
    resps = {}
    for k, c in enumerate(('nfn', 'nn')):
        resps[c] = _fake_response(T, dt, {
            'e': lambda t, k=k: [amp[k, 0] * np.sin(3 * t + k),
                                 amp[k, 1] * np.exp(-t) * np.cos(t)],
            'r': lambda t, k=k: [t * 0 + k + 1.0, np.sqrt(t + 1)]})
    recs = _records(resps, strides=(1, 5))
    t = resps['nfn'].time
    for measure in ('e', 'r'):
        for stride in (1, 5):
            _, _, mse = window_scores(recs, measure, stride)
            for a, b in ((0, 60), (3, 17), (10, 20), (25, 60), (0, 10)):
                sel = (np.arange(t.size) % stride == 0) & \
                    (t >= a * WINDOW_GRID - 1e-12) & \
                    (t <= b * WINDOW_GRID + 1e-12)
                for c in ('nfn', 'nn'):
                    y = resps[c].outputs[
                        [resps[c].output_labels.index(f'{measure}[{j}]')
                         for j in (0, 1)]]
                    np.testing.assert_allclose(
                        mse[c][:, a, b], np.mean(y[:, sel] ** 2, axis=1),
                        rtol=1e-12)
            # windows shorter than MIN_WINDOW are not scored
            assert np.isnan(mse['nfn'][0, 3, 12])


def test_a_planted_window_is_found_in_generated_data():
    """Four 'printed' numbers made from generated error signals over the
    window [1.2, 4.5] s: the exhaustive window search finds that window
    with a zero error."""
    T, dt = 6.0, 0.01
    resps = {
        'nfn': _fake_response(T, dt, {'e': lambda t: [np.exp(-t), t / 6],
                                      'r': lambda t: [t, t]}),
        'nn': _fake_response(T, dt, {'e': lambda t: [1 + 0 * t, np.sqrt(t)],
                                     'r': lambda t: [t, t]})}
    t = resps['nfn'].time
    sel = (t >= 1.2 - 1e-12) & (t <= 4.5 + 1e-12)
    target = {}
    for c, r in resps.items():
        e = r.outputs[[r.output_labels.index(f'e[{j}]') for j in (0, 1)]]
        target[c] = np.mean(e[:, sel] ** 2, axis=1).tolist()
    max_rel, rms_log, _ = window_scores(_records(resps), 'e', 1, target)
    a, b = np.unravel_index(np.nanargmin(max_rel), max_rel.shape)
    assert (a, b) == (12, 45)
    assert max_rel[a, b] < 1e-12 and rms_log[a, b] < 1e-12
    # the next best window is clearly worse: the fit identifies it
    second = np.sort(max_rel[np.isfinite(max_rel)])[1]
    assert second > 1e-3


# ------------------------------------------------------------- readings

def test_reading_checks_and_round_trip():
    r = sc.Reading(initial_state=[0.1, 0.2, 0.3, 0.4], solver='ode45',
                   mse_window=[0, 10], measure='r')
    assert sc.Reading.from_dict(json.loads(json.dumps(r.to_dict()))) == r
    assert r.simulate_kwargs(T=30.0) == {'method': 'RK45', 'rtol': 1e-3,
                                         'atol': 1e-6, 'max_step': 0.6}
    with pytest.raises(ValueError, match='fixed-step method: give its step'):
        sc.Reading(solver='RK4')
    with pytest.raises(ValueError, match='adaptive: step must be None'):
        sc.Reading(step=0.01)
    with pytest.raises(ValueError, match=r'\[q1, q2, dq1, dq2\]'):
        sc.Reading(initial_state=[0.0, 0.0])
    with pytest.raises(ValueError, match='needs a fixed-step solver'):
        sc.Reading(sampling='steps')
    with pytest.raises(ValueError, match='mse_window must have end > start'):
        sc.Reading(mse_window=[5, 5])
    with pytest.raises(ValueError, match='mse_window must start at t >= 0'):
        sc.Reading(mse_window=[-1, 5])
    with pytest.raises(TypeError, match='mse_window start must be a real number'):
        sc.Reading(mse_window=['0', 5])
    with pytest.raises(ValueError, match="has no settings \\['horizon'\\]"):
        sc.Reading.from_dict({'horizon': 3})
    with pytest.raises(ValueError, match='multiple of the output grid'):
        sc.build(1, 'nfn', T=1.0, reading=sc.Reading(
            solver='RK4', step=0.015, sampling='steps'))
    with pytest.raises(ValueError, match='start_on_reference or a reading'):
        sc.build(1, 'nfn', start_on_reference=True, reading=r)


def test_a_reading_starts_integrates_and_measures_the_run():
    r = sc.Reading(initial_state=[0.3, 0.8, 0.5, -0.2], solver='ode45',
                   mse_window=[0.5, 2.0], measure='r')
    s = sc.build(1, 'nn', T=2.0, reading=r)
    np.testing.assert_array_equal(s.X0[:4], [0.3, 0.8, 0.5, -0.2])
    assert not s.X0[4:].any()
    resp = s.simulate(backend='scheduled')
    assert resp.solver['rtol'] == 1e-3 and resp.solver['max_step'] == \
        pytest.approx(2.0 / 50)
    m = sc.metrics(resp, reading=r)
    t = resp.time
    sel = (t >= 0.5 - 1e-12) & (t <= 2.0 + 1e-12)
    rr = resp.outputs[[resp.output_labels.index(f'r[{j}]') for j in (0, 1)]]
    np.testing.assert_allclose(m['mse'], np.mean(rr[:, sel] ** 2, axis=1),
                               rtol=1e-12)
    # e(0) = qd(0) - q(0) = [0 - 0.3, 1 - 0.8]
    assert m['max_abs_e'][0] >= 0.3 - 1e-12


# ------------------------------------------------------------- the study

def _target(reading, T):
    return {c: sc.metrics(sc.build(1, c, T=T, reading=reading).simulate(),
                          reading=reading)['mse'] for c in ('nfn', 'nn')}


def test_a_planted_setting_is_found(tmp_path):
    """The four numbers of a run of ours under a planted setting (a
    posture, a window, the filtered error) as the target: the grid finds
    the setting with a zero error; a second call resumes from the runs
    already made."""
    T = 3.0
    planted = sc.Reading(initial_state=[0.5, 0.0, 0.0, 0.0],
                         mse_window=[0.3, 2.4], measure='r')
    target = _target(planted, T)
    space = Space(postures=[(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)],
                  solvers=[('RK45', None)], T=T, rounds=0, target=target)
    res = calibrate(tmp_path, space=space, progress=False, claims=False,
                    figures=False)
    best = res['best']
    assert best['setting'] == planted.to_dict()
    assert best['max_rel_error'] < 1e-9
    for c in ('nfn', 'nn'):
        np.testing.assert_allclose(best['mse'][c], target[c], rtol=1e-9)
    assert res['fits']['10%']['run_settings'] >= 1
    on_disk = json.loads((tmp_path / 'calibration.json').read_text())
    assert on_disk['best'] == best
    assert 'Best setting' in (tmp_path / 'calibration.md').read_text()
    # resumed: the same answer, and no results file grew
    sizes = {p: os.path.getsize(p) for p in (tmp_path / 'runs').iterdir()}
    again = calibrate(tmp_path, space=space, progress=False, claims=False,
                      figures=False)
    assert again['best'] == best
    assert {p: os.path.getsize(p) for p in (tmp_path / 'runs').iterdir()} \
        == sizes


def test_a_planted_fixed_step_solver_is_told_from_rk45(tmp_path):
    """Numbers made by Heun's method at 5 ms: the study picks Heun at that
    step, not RK45 nor RK4, though all three agree to about 1 %."""
    T = 2.0
    planted = sc.Reading(initial_state=[0.0, 0.5, 0.0, 0.0], solver='Heun',
                         step=0.005)
    target = _target(planted, T)
    space = Space(postures=[(0.0, 0.5)], T=T, rounds=0, whole_run_starts=0,
                  solvers=[('RK45', None), ('RK4', 0.005), ('Heun', 0.005)],
                  measures=('e',), target=target)
    res = calibrate(tmp_path, space=space, progress=False, claims=False,
                    figures=False)
    assert (res['best']['setting']['solver'],
            res['best']['setting']['step']) == ('Heun', 0.005)
    assert res['best']['max_rel_error'] < 1e-9
    others = [e for e in res['sensitivity']['solver']
              if e['value'] != 'Heun 0.005']
    assert len(others) == 2 and all(e['max_rel_error'] > 1e-6
                                    for e in others)


def test_the_refinement_reaches_a_posture_off_the_grid(tmp_path):
    """Planted at q(0) = [0.5, 0.25], dq(0) = [0, 0.5]: not on the grid;
    the compass search from the best grid point gets there."""
    T = 2.0
    planted = sc.Reading(initial_state=[0.5, 0.25, 0.0, 0.5],
                         mse_window=[0.0, 2.0])
    target = _target(planted, T)
    space = Space(postures=[(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)],
                  solvers=[('RK45', None)], T=T, rounds=6, starts=1,
                  whole_run_starts=0, target=target)
    res = calibrate(tmp_path, space=space, progress=False, claims=False,
                    figures=False)
    assert res['best']['setting']['initial_state'] == [0.5, 0.25, 0.0, 0.5]
    assert res['best']['max_rel_error'] < 1e-9
    # the sensitivity is centred on the best: its value there is the best's
    q2 = {e['value']: e['max_rel_error']
          for e in res['sensitivity']['q2(0)']}
    assert q2[0.25] < 1e-9 and min(v for k, v in q2.items()
                                   if k != 0.25) > 1e-4


def test_figures_report_and_claims(tmp_path):
    T = 12.0
    space = Space(postures=[(0.0, 0.0), (0.5, 0.5)],
                  solvers=[('RK45', None), ('ode45', None)], T=T, rounds=1)
    res = calibrate(tmp_path, space=space, progress=False)
    assert sorted(res['figures']) == ['errors.png', 'landscape.png']
    for f in res['figures']:
        assert (tmp_path / f).stat().st_size > 10_000
    # every claim judged under the best setting, at the paper's 30 s
    assert {c['scenario'] for c in res['claims']} == {1, 2, 3, 4}
    assert all(isinstance(c['holds'], bool) for c in res['claims'])
    md = (tmp_path / 'calibration.md').read_text()
    assert "claims under the best setting" in md
    assert res['default']['setting']['mse_window'] == [0.0, T]


# ------------------------------------------------------------- the paper

def test_paper_under_a_setting(tmp_path, capsys):
    setting = {'initial_state': [0.2, 0.9, 0.0, 0.0], 'solver': 'ode45',
               'step': None, 'mse_window': [0.0, 1.0], 'measure': 'e',
               'sampling': 'grid'}
    f = tmp_path / 'calibration.json'
    f.write_text(json.dumps({'best': {'setting': setting}}))
    assert load_reading(f) == sc.Reading.from_dict(setting)
    out = tmp_path / 'paper'
    code = cli_main(['paper', '--out', str(out), '--scenarios', '1',
                     '--T', '2', '--setting', str(f), '--quiet'])
    assert code == 0
    data = json.loads((out / 'results.json').read_text())
    assert data['settings']['reading'] == setting
    assert 'not ours' in (out / 'report.md').read_text()
    # its MSE is the setting's: e over [0, 1] s of the run from q(0)
    s = sc.build(1, 'nfn', T=2.0, reading=sc.Reading.from_dict(setting))
    want = sc.metrics(s.simulate(), reading=s.reading)['mse']
    np.testing.assert_allclose(data['scenarios']['1']['nfn']['mse'], want,
                               rtol=1e-6)
    bad = tmp_path / 'bad.json'
    bad.write_text('{"solver": "RK9"}')
    assert cli_main(['paper', '--out', str(tmp_path / 'p2'),
                     '--setting', str(bad)]) == 2
    assert 'solver must be one of' in capsys.readouterr().err


def test_a_bad_space_is_refused_before_any_run():
    with pytest.raises(ValueError, match='multiple of 0.1 s'):
        Space(T=2.05)
    with pytest.raises(ValueError, match='fixed-step method'):
        Space(solvers=[('RK4', None)])
    with pytest.raises(ValueError, match=r'each posture must be \(q1, q2\)'):
        Space(postures=[(0.0, 0.0, 0.0)])
    with pytest.raises(ValueError, match='two MSEs > 0'):
        Space(target={'nfn': [0.1, 0.0], 'nn': [0.1, 0.1]})
    with pytest.raises(ValueError, match="measure must be one of"):
        Space(measures=('tau',))


def test_calibrate_command_refuses_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli_main(['calibrate', '--out', str(tmp_path), '--budget-s', '0'])
    assert exc.value.code == 2
    blocker = tmp_path / 'file'
    blocker.write_text('')
    assert cli_main(['calibrate', '--out', str(blocker / 'x')]) == 2
    assert 'Not a directory' in capsys.readouterr().err
