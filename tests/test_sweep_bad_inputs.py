"""Bad inputs to the sweep API and ``nfblocks sweep``: each is refused
before the first run, with a message naming the argument (or the spec's
key, or the command-line option) and the value."""

import re
import textwrap

import control as ct
import numpy as np
import pytest

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.cli import main as cli_main
from nfblocks.sweeps import SweepResult, grid, summary, tracking_metrics


@pytest.fixture(scope='module')
def scen():
    return sc.build(2, 'ctpd', T=0.1)      # never run by these tests


# ------------------------------------------------------- distributions

@pytest.mark.parametrize('dist', [nfb.uniform, nfb.normal, nfb.loguniform])
@pytest.mark.parametrize('size, error', [
    (-1, ValueError), (0, ValueError), (2.5, TypeError), ('3', TypeError),
    (True, TypeError), ((2, -1), ValueError)])
def test_distribution_size_must_be_a_positive_integer(dist, size, error):
    with pytest.raises(error, match=rf"^{dist.__name__}: size (entry )?must "
                                    rf"be an integer >= 1, got "):
        dist(1.0, 2.0, size=size)
    assert dist(1.0, 2.0, size=2).draw(np.random.default_rng(0)).shape == \
        (2,)
    assert dist(1.0, 2.0, size=(2, 3)).shape == (2, 3)


def test_distribution_bounds_are_numbers_not_strings():
    with pytest.raises(TypeError, match=r"^uniform: low must be a number or "
                                        r"an array of numbers, got '0.8'"):
        nfb.uniform('0.8', 1.2)
    with pytest.raises(TypeError, match=r"^normal: std must be a number or "
                                        r"an array of numbers, got 'x'"):
        nfb.normal(1.0, 'x')
    with pytest.raises(TypeError, match=r"^choice needs a list of values, "
                                        r"got 5"):
        nfb.choice(5)


# ------------------------------------------------- sweep's arguments

@pytest.mark.parametrize('kwargs, error, message', [
    ({'settle': 'abc'}, TypeError, "settle must be a real number, got 'abc'"),
    ({'settle': '0.1'}, TypeError, "settle must be a real number, got '0.1'"),
    ({'settle': np.nan}, ValueError, 'settle must be finite, got nan'),
    ({'T': '0.1'}, TypeError, "T must be a real number, got '0.1'"),
    ({'T': -1.0}, ValueError, 'T must be > 0, got -1.0'),
    ({'T': ['0', 0.1]}, TypeError, "T must be a number or an array of "
                                   "numbers, got ['0', 0.1]"),
    ({'window': ('0', 0.1)}, TypeError,
     "window start must be a real number, got '0'"),
    ({'window': (0.0, np.inf)}, ValueError, 'window end must be finite'),
    ({'window': 5}, ValueError, 'window must be a pair (start, end) or False'),
    ({'timeout': '1'}, TypeError, "timeout must be a real number, got '1'"),
    ({'chunksize': True}, TypeError,
     'chunksize must be an integer >= 1, got True'),
    ({'workers': 0}, ValueError, 'workers must be an integer >= 1, got 0'),
    ({'workers': 2.0}, TypeError, 'workers must be an integer >= 1, got 2.0'),
    ({'backend': 'fast'}, ValueError, "backend must be one of ('auto', "
                                      "'compiled', 'compiled-inline', "
                                      "'scheduled', 'python-control'), got "
                                      "'fast'"),
])
def test_sweep_refuses_bad_numbers_before_any_run(scen, tmp_path, kwargs,
                                                  error, message):
    out = tmp_path / 'runs.jsonl'
    with pytest.raises(error, match='^' + re.escape(message)):
        nfb.sweep(scen, nfb.grid(Kp=[100.0]), out=out, **kwargs)
    assert not out.exists()


def test_tracking_metrics_refuses_a_string_settle():
    t = np.linspace(0, 1, 5)
    resp = ct.TimeResponseData(t, np.vstack([t]), issiso=False,
                               output_labels=['e[0]'])
    with pytest.raises(TypeError, match="^settle must be a real number, got "
                                        "'0.5'"):
        tracking_metrics(resp, settle='0.5')
    with pytest.raises(TypeError, match="^window end must be a real number, "
                                        "got 'x'"):
        tracking_metrics(resp, window=(0.0, 'x'))
    assert tracking_metrics(resp, settle=0.5)['max_abs_e'] == [1.0]


# ------------------------------------------------------- metric names

@pytest.fixture
def result():
    g = grid(Kv=[10.0, 20.0])
    recs = [{'index': 0, 'status': 'ok', 'setting': g[0],
             'metrics': {'mse': [0.1, 0.2], 'max_abs_e': [0.3, 0.4],
                         'final': 1.5}, 'error': None, 'wall_time': 0.1},
            {'index': 1, 'status': 'failed', 'setting': g[1], 'metrics': {},
             'error': {'type': 'ValueError', 'message': 'no'},
             'wall_time': 0.1}]
    return SweepResult(recs, g)


HAVE = ("the records have 'mse' (or 'mse[0]' to 'mse[1]'), 'max_abs_e' (or "
        "'max_abs_e[0]' to 'max_abs_e[1]'), 'final'")


@pytest.mark.parametrize('name', ['mse[x]', 'mse[1.5]', 'mse[-1]', 'mse[',
                                  'mse]', 'mse[0][1]', 'mse[0', ''])
def test_malformed_metric_names_say_what_is_allowed(result, name):
    for call in (result.values, result.best):
        with pytest.raises(ValueError) as info:
            call(name)
        text = str(info.value)
        assert text.startswith(f'metric {name!r} is not a metric name')
        assert "'mse'" in text and "'mse[0]'" in text and HAVE in text
    with pytest.raises(ValueError, match=re.escape(
            f'metric {name!r} is not a metric name')):
        summary(result, name)


def test_unknown_metrics_name_the_metrics_there_are(result):
    for name in ('msee', 'mse[2]', 'final[0]'):
        with pytest.raises(ValueError, match=re.escape(
                f'unknown metric {name!r}; {HAVE}')):
            result.values(name)
        assert 'best' not in summary(result, name)
    with pytest.raises(TypeError, match="^metric must be a name such as "
                                        "'mse' or 'mse\\[0\\]', got 3"):
        result.values(3)
    # the forms allowed still work; a run that failed is NaN
    assert 'best mse: run 0' in summary(result, 'mse')
    np.testing.assert_array_equal(result.values('mse[1]'), [0.2, np.nan])
    np.testing.assert_allclose(result.values('mse'), [0.3, np.nan])
    assert result.best('final')['index'] == 0
    # with no metrics at all (every run failed) there is nothing to check
    failed = SweepResult(result[1:], result.settings)
    assert np.isnan(failed.values('msee')).all()


# -------------------------------------------------------- the command

SPEC = 'scenario = 2\ncontroller = "ctpd"\nT = 0.1\n'


def _cli(tmp_path, capsys, spec, *options):
    path = tmp_path / 'spec.toml'
    path.write_text(textwrap.dedent(spec))
    out = tmp_path / 'runs.jsonl'
    rc = cli_main(['sweep', str(path), '--out', str(out), '--quiet',
                   *options])
    err = capsys.readouterr().err
    assert not out.exists()                 # refused before the first run
    return rc, err


@pytest.mark.parametrize('spec, message', [
    ('scenario = 2\ncontroller = "ctpd"\nT = 0.1\nbackend = "fast"\n'
     '[grid]\nKp = [100.0]\n',
     "backend must be one of ('auto', 'compiled', 'compiled-inline', "
     "'scheduled', 'python-control'), got 'fast'"),
    ('scenario = 2\ncontroller = "ctpd"\nT = "30"\n[grid]\nKp = [100.0]\n',
     "T must be a real number, got '30'"),
    (SPEC + '[grid]\nKp = [100.0]\n[metrics]\nsettle = "abc"\n',
     "settle must be a real number, got 'abc'"),
    (SPEC + '[grid]\nKp = [100.0]\n[metrics]\nwindow = ["0", 0.1]\n',
     "window start must be a real number, got '0'"),
    (SPEC + 'chunksize = true\n[grid]\nKp = [100.0]\n',
     'chunksize must be an integer >= 1, got True'),
    (SPEC + 'grid = 5\n', 'grid must be a table ([grid]), got 5'),
    (SPEC + 'metrics = 0.5\n[grid]\nKp = [100.0]\n',
     'metrics must be a table ([metrics]), got 0.5'),
    (SPEC + '[samples]\nn = 2\nmasses = { uniform = [0.8, 1.2], size = -1 }\n',
     '[samples] masses: uniform: size must be an integer >= 1, got -1'),
    (SPEC + '[samples]\nn = 2\nKp = { normal = ["100", 10] }\n',
     "[samples] Kp: normal: mean must be a number or an array of numbers, "
     "got '100'"),
    (SPEC + '[samples]\nn = 2\nKp = { choice = 100.0 }\n',
     '[samples] Kp: choice needs a list of values, got 100.0'),
])
def test_cli_refuses_a_bad_spec_before_the_first_run(tmp_path, capsys, spec,
                                                     message):
    rc, err = _cli(tmp_path, capsys, spec)
    assert rc == 1
    assert message in err and err.count('\n') == 1


@pytest.mark.parametrize('metric', ['msee', 'mse[2]', 'mse[x]'])
def test_cli_refuses_a_metric_the_runs_do_not_have(tmp_path, capsys, metric):
    rc, err = _cli(tmp_path, capsys, SPEC + '[grid]\nKp = [100.0]\n',
                   '--metric', metric)
    assert rc == 2
    assert err.startswith('nfblocks sweep: --metric: ')
    assert repr(metric) in err
    assert ("the runs will have 'mse' (or 'mse[0]' to 'mse[1]'), "
            "'max_abs_e' (or 'max_abs_e[0]' to 'max_abs_e[1]')") in err


@pytest.mark.parametrize('spec, what', [
    (SPEC + '[samples]\nn = 2\nKp = { uniform = [100.0, 200.0] }\n',
     'has [samples]'),
    (SPEC + '[grid]\nKp = [100.0]\nKv = [10.0]\nLambda = [5.0]\n',
     'has a [grid] of 3 names'),
])
def test_cli_refuses_a_plot_it_cannot_draw(tmp_path, capsys, spec, what):
    png = tmp_path / 'mse.png'
    rc, err = _cli(tmp_path, capsys, spec, '--plot', str(png))
    assert rc == 2
    assert err.startswith('nfblocks sweep: --plot draws a [grid] of 1 or 2 '
                          'names; ') and what in err
    assert not png.exists()
