"""``nfblocks paper --scenarios`` and ``--animate``: what is parsed and
refused, and what a run of a subset of the scenarios writes and reports."""

import inspect
import json
import math
import os

import pytest
from PIL import Image

import nfblocks.paper.scenarios as sc
from nfblocks._animation import animate_arm
from nfblocks.cli import main as cli_main
from nfblocks.paper import report


class Reached(Exception):
    """Raised by the stand-in run_all: the options got to the computing."""


@pytest.fixture
def calls(monkeypatch):
    """run_all replaced by a recorder that stops before any computing."""
    seen = []

    def run_all(**kwargs):
        seen.append(kwargs)
        raise Reached
    monkeypatch.setattr(report, 'run_all', run_all)
    return seen


def refused(capsys, *argv):
    """Exit code and stderr of ``nfblocks paper ARGV`` refused by argparse."""
    with pytest.raises(SystemExit) as exc:
        cli_main(['paper', '--quiet', *argv])
    return exc.value.code, ' '.join(capsys.readouterr().err.split())


# ------------------------------------------------------------ parsing

@pytest.mark.parametrize('value, message', [
    ('1,1', 'scenario 1 is given more than once'),
    ('2,3,2', 'scenario 2 is given more than once'),
    ('5', "there is no scenario 5; the paper's are 1, 2, 3, 4"),
    ('0,1', 'there is no scenario 0'),
    ('x', "not a comma-separated list of scenario numbers: 'x'"),
    ('', "not a comma-separated list of scenario numbers: ''"),
    ('1,,3', "not a comma-separated list of scenario numbers: '1,,3'"),
    ('1;3', "not a comma-separated list of scenario numbers: '1;3'"),
    ('-1', "not a comma-separated list of scenario numbers: '-1'"),
])
def test_bad_scenarios_are_refused_with_exit_code_2(capsys, calls, tmp_path,
                                                   value, message):
    out = tmp_path / 'out'
    code, err = refused(capsys, '--scenarios', value, '--out', str(out))
    assert code == 2
    assert f'argument --scenarios: {message}' in err
    assert calls == [] and not out.exists()        # refused before all else


def test_scenarios_are_passed_on_in_order(calls, tmp_path):
    for value, chosen in (('3,1', (1, 3)), (' 4 , 2', (2, 4)),
                          ('1,2,3,4', (1, 2, 3, 4))):
        with pytest.raises(Reached):
            cli_main(['paper', '--quiet', '--scenarios', value, '--out',
                      str(tmp_path / value.strip())])
        assert calls[-1]['scenarios'] == chosen
    with pytest.raises(Reached):
        cli_main(['paper', '--quiet', '--out', str(tmp_path / 'all')])
    assert calls[-1]['scenarios'] is None and calls[-1]['T'] is None


def test_the_horizon_bound_follows_the_chosen_scenarios(capsys, calls,
                                                        tmp_path):
    """--T must be past the start of the chosen scenarios' event windows
    (scenarios._WINDOWS): 10 s with scenario 4, 5 s with 2 or 3, one grid
    step with scenario 1 alone."""
    starts = {k: w[0] for k, w in sc._WINDOWS.items() if w is not None}
    cases = [('1', None), ('2', 2), ('3', 3), ('1,3', 3), ('2,3', 3),
             ('1,4', 4), (None, 4)]
    for value, k in cases:
        opt = ['--scenarios', value] if value else []
        bound = starts[k] if k else sc.SETTINGS['dt']
        below = bound if k else bound / 2          # > start; >= one step
        code, err = refused(capsys, *opt, '--T', str(below), '--out',
                            str(tmp_path / 'never'))
        assert code == 2 and 'argument --T: T must be' in err
        if k:
            assert f"T must be > {bound:g} s (scenario {k}'s" in err
        else:
            assert 'one step of the output grid' in err
        above = bound + 0.5
        with pytest.raises(Reached):
            cli_main(['paper', '--quiet', *opt, '--T', str(above), '--out',
                      str(tmp_path / f'run{len(calls)}')])
        assert calls[-1]['T'] == above
    assert calls and not (tmp_path / 'never').exists()
    code, err = refused(capsys, '--scenarios', '1', '--T', 'nan')
    assert code == 2 and 'argument --T' in err


def test_python_api_checks_the_same(calls):
    assert report.check_scenarios(None) == tuple(sc.CONTROLLERS)
    assert report.check_scenarios(3) == (3,)
    assert report.check_scenarios([4, 1]) == (1, 4)
    for bad, exc in (([1, 1], ValueError), ([], ValueError),
                     ([7], ValueError), ('1,3', TypeError),
                     ([1.0], TypeError), ([True], TypeError)):
        with pytest.raises(exc, match='scenario'):
            report.check_scenarios(bad)
    assert report.check_horizon(0.01, [1]) == 0.01
    assert report.check_horizon(5.5, [3]) == 5.5
    with pytest.raises(ValueError, match=r"T must be > 10 s \(scenario 4's "
                       r"disturbance starts at 10 s\), got 10"):
        report.check_horizon(10)                  # all four: as before
    with pytest.raises(ValueError, match=r"scenario 2's window MSE"):
        report.check_horizon(5, (1, 2))


def test_run_all_refuses_before_computing(monkeypatch):
    def no_run(*args, **kwargs):
        raise AssertionError('a scenario was run')
    monkeypatch.setattr(sc, 'run', no_run)
    with pytest.raises(ValueError, match='given more than once'):
        report.run_all(progress=False, scenarios=[2, 2])
    with pytest.raises(ValueError, match=r'T must be > 5 s'):
        report.run_all(progress=False, scenarios=[3], T=4.0)


def test_help_says_what_the_options_write_and_how_long(capsys):
    with pytest.raises(SystemExit):
        cli_main(['paper', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    for words in ('--scenarios LIST', '--animate', 'anim_scenario<k>.gif',
                  'e.g. 1,3', 'not run', 'fig3, weights1: 1; fig4-fig7: 2; fig8: 3; '
                  'fig9, torques4: 4', 'each block kernel once (about 30 s',
                  '"status": "not run"'):
        assert words in text
    # the numbers the --animate help quotes are those write_animations uses
    a = report.ANIMATION
    frames = math.floor(sc.SETTINGS['T'] * a['fps'] / a['speed']) + 1
    w, h = inspect.signature(animate_arm).parameters['figsize'].default
    for words in (f"{a['fps']:g} frames per second played at "
                  f"{a['speed']:g}x real time",
                  f"a frame every {a['speed'] / a['fps']:g} simulated "
                  f"seconds", f"{frames} frames for a "
                  f"{sc.SETTINGS['T']:g} s run",
                  f"{int(w * a['dpi'])} x {int(h * a['dpi'])} pixels"):
        assert words in text


# ------------------------------------------------------------ real runs

def test_scenario_1_alone_with_animation(tmp_path, capsys):
    out = tmp_path / 'paper'
    T = 2.0
    rc = cli_main(['paper', '--scenarios', '1', '--T', str(T), '--out',
                   str(out), '--animate', '--quiet'])
    assert rc == 0, capsys.readouterr().err
    figs1 = [f'{name}.png' for name, (k, *_) in report._FIGS.items()
             if k == 1]
    assert figs1 == ['fig3.png', 'weights1.png']
    assert sorted(os.listdir(out)) == sorted(
        ['results.json', 'report.md', 'anim_scenario1.gif', *figs1])
    a = report.ANIMATION
    with Image.open(out / 'anim_scenario1.gif') as im:
        assert im.n_frames == math.floor(T * a['fps'] / a['speed']) + 1
        assert im.info['duration'] == int(1000 / a['fps'])

    data = json.loads((out / 'results.json').read_text())
    assert data['scenarios_run'] == [1]
    assert data['settings']['T'] == T
    assert list(data['scenarios']) == ['1']
    assert set(data['alternatives']) == {
        key for key, alt in report.ALTERNATIVES.items() if alt[0] == 1}
    claims = data['claims']
    # every claim is listed, in the same order as when none was run
    assert [(c['scenario'], c['claim']) for c in claims] == [
        (c['scenario'], c['claim']) for c in report.evaluate_claims({})]
    judged = [c for c in claims if c['status'] == 'judged']
    assert [c['scenario'] for c in judged] == [1]
    assert isinstance(judged[0]['holds'], bool)
    others = [c for c in claims if c['scenario'] != 1]
    assert {c['scenario'] for c in others} == {2, 3, 4}
    for c in others:
        assert c['holds'] is None and c['status'] == 'not run'
        assert 'It needs scenario' in c['evidence'] or \
            'It needs the extra run' in c['evidence']
        assert 'the scenarios run were 1.' in c['evidence']
    # scenario 1's own checks ran with it
    assert [c['status'] for c in data['checks']] == ['judged'] * 3

    text = (out / 'report.md').read_text(encoding='utf-8')
    assert '**Scenarios run: 1**' in text
    assert '"status": "not run"' in text           # the representation
    for c in others:
        assert f"{c['claim']}** — *not run*" in text
    assert '- `fig3.png`' in text and '- `anim_scenario1.gif`' in text
    for name, (k, *_) in report._FIGS.items():
        if k != 1:
            assert f'`{name}.png`' not in text
    assert '## Animations' in text


def test_scenarios_2_and_3_judge_their_claims(tmp_path):
    """Scenario 3's claim needs scenario 2's undisturbed runs (its
    reference): with both, it is judged; scenario 4's and scenario 1's
    are not run."""
    T = 5.5
    results = report.run_all(progress=False, scenarios=(3, 2), T=T)
    assert sorted(k for k in results if isinstance(k, int)) == [2, 3]
    assert set(k for k in results if not isinstance(k, int)) == {
        key for key, alt in report.ALTERNATIVES.items() if alt[0] in (2, 3)}
    claims = report.evaluate_claims(results)
    full = [(c['scenario'], c['claim']) for c in claims]
    assert len(set(full)) == len(full)
    for c in claims:
        if c['scenario'] in (2, 3):
            assert c['status'] == 'judged' and isinstance(c['holds'], bool)
        else:
            assert c['status'] == 'not run' and c['holds'] is None
    checks = report.evaluate_checks(results)
    assert [c['status'] for c in checks] == ['judged', 'not run', 'not run']
    assert 'scenarios 2, 3 (the scenarios run)' in checks[0]['evidence']
    data, paths = report.write_outputs(results, str(tmp_path), 1.0)
    expected = [f'{name}.png' for name, (k, *_) in report._FIGS.items()
                if k in (2, 3)]
    assert sorted(os.path.basename(p) for p in paths) == sorted(expected)
    assert sorted(os.listdir(tmp_path)) == sorted(
        ['results.json', 'report.md', *expected])
    assert data['scenarios_run'] == [2, 3]
    text = (tmp_path / 'report.md').read_text(encoding='utf-8')
    assert '**Scenarios run: 2, 3**' in text
    assert 'Scenario 1 was not run' in text
