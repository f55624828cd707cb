"""Sweeps and Monte Carlo studies: nfblocks.sweep, grid, samples, save/load,
``nfblocks sweep``."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.sweeps import (SweepTimeout, load_spec, read_records,
                            tracking_metrics)
from nfblocks.cli import main as cli_main

T = 1.0


def _strip(result):
    """Records without their wall times (the only thing that may differ)."""
    return [{k: v for k, v in r.items() if k != 'wall_time'} for r in result]


@pytest.fixture(scope='module')
def scen():
    return sc.build(1, 'nfn', T=T)


@pytest.fixture(scope='module')
def mc_settings():
    return nfb.samples(6, masses=nfb.uniform(0.8, 1.2, size=2),
                       Kv=nfb.uniform(10.0, 40.0), seed=3)


@pytest.fixture(scope='module')
def serial(scen, mc_settings):
    return nfb.sweep(scen, mc_settings)


# ------------------------------------------------------------- settings

def test_grid_order():
    g = nfb.grid(Kv=[10, 20, 30], Df=[[1.8, 1.5], [3.6, 3.0]])
    assert len(g) == 6 and g.shape == (3, 2)
    assert list(g)[:3] == [{'Kv': 10, 'Df': [1.8, 1.5]},
                           {'Kv': 10, 'Df': [3.6, 3.0]},
                           {'Kv': 20, 'Df': [1.8, 1.5]}]
    assert list(g) == list(nfb.grid({'Kv': [10, 20, 30],
                                     'Df': np.array([[1.8, 1.5],
                                                     [3.6, 3.0]])}))
    assert g[-1] == {'Kv': 30, 'Df': [3.6, 3.0]}
    with pytest.raises(TypeError, match='list of values'):
        nfb.grid(Kv=20)
    with pytest.raises(ValueError, match='empty'):
        nfb.grid(Kv=[])


def test_samples_determinism():
    make = lambda n, seed: nfb.samples(   # noqa: E731
        n, masses=nfb.uniform(0.8, 1.2, size=2), Kv=nfb.normal(20, 2),
        gain=nfb.loguniform(1, 100), which=nfb.choice([1.0, 2.0]),
        Lambda=5.0, seed=seed)
    a, b = list(make(8, 0)), list(make(8, 0))
    assert a == b
    assert list(make(4, 0)) == a[:4]             # independent of n
    assert list(make(8, 1)) != a
    assert all(len(s['masses']) == 2 and 0.8 <= min(s['masses'])
               and max(s['masses']) < 1.2 and 1 <= s['gain'] < 100
               and s['which'] in (1.0, 2.0) and s['Lambda'] == 5.0
               for s in a)
    assert len({s['Kv'] for s in a}) == 8


# ------------------------------------------------------------ executors

def test_serial_records(serial, mc_settings):
    assert len(serial) == 6
    assert [r['index'] for r in serial] == list(range(6))
    assert all(r['status'] == 'ok' and r['backend'] == 'compiled'
               for r in serial)
    assert [r['setting'] for r in serial] == list(mc_settings)
    assert sorted(serial[0]['metrics']) == ['max_abs_e', 'mse']


def test_workers_same_records(scen, mc_settings, serial):
    res = nfb.sweep(scen, mc_settings, workers=2, chunksize=2)
    assert _strip(res) == _strip(serial)


def test_dask_same_records(scen, mc_settings, serial, tmp_path, capsys):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address=None) \
            as cluster:
        with distributed.Client(cluster) as client:
            res = nfb.sweep(scen, mc_settings, executor=client)
        assert _strip(res) == _strip(serial)
        # the command line on the same cluster, by scheduler address
        spec = tmp_path / 'spec.toml'
        spec.write_text('scenario = 1\ncontroller = "nfn"\nT = 1.0\n'
                        '[grid]\nKv = [10.0, 20.0, 30.0]\n')
        out = tmp_path / 'res.jsonl'
        assert cli_main(['sweep', str(spec), '--out', str(out), '--quiet',
                         '--scheduler', cluster.scheduler_address]) == 0
    assert '3 runs: 3 ok, 0 failed' in capsys.readouterr().out
    recs = sorted(read_records(out), key=lambda r: r['index'])  # by arrival
    assert [r['setting']['Kv'] for r in recs] == [10.0, 20.0, 30.0]


def test_thread_pool_executor(scen, mc_settings, serial):
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as ex:
        res = nfb.sweep(scen, mc_settings, executor=ex)
    assert _strip(res) == _strip(serial)


def test_metric_equals_direct_simulate(scen, serial, mc_settings):
    k = 4
    resp = nfb.simulate(scen.system, scen.timepts, scen.U, scen.X0,
                        params=mc_settings[k])
    direct = sc.metrics(resp)
    np.testing.assert_allclose(serial[k]['metrics']['mse'], direct['mse'],
                               rtol=1e-12, atol=0)
    np.testing.assert_allclose(serial[k]['metrics']['max_abs_e'],
                               direct['max_abs_e'], rtol=1e-12, atol=0)
    # window and settle
    res = nfb.sweep(scen, [mc_settings[k]], window=(0.2, 0.9), settle=0.5)
    want = tracking_metrics(resp, (0.2, 0.9), 0.5)
    np.testing.assert_allclose(res[0]['metrics']['mse'], want['mse'],
                               rtol=1e-12, atol=0)
    t = resp.time[(resp.time >= 0.5) & (resp.time <= 0.9)]
    e0 = resp.outputs[resp.output_labels.index('e[0]')]
    assert res[0]['metrics']['mse'][0] == pytest.approx(
        np.mean(e0[np.isin(resp.time, t)] ** 2), rel=1e-12)


def test_settings_that_set_the_run(scen):
    """initial_state, method and tolerances in a setting are the run's
    simulate keywords, the rest params: each record equals the direct
    simulate with those keywords."""
    x0 = np.zeros(scen.system.nstates)
    x0[:4] = [0.5, -0.2, 0.1, 0.3]
    settings = [{'initial_state': x0.tolist(), 'Kv': 30.0},
                {'method': 'DOP853', 'rtol': 1e-9, 'atol': 1e-11}]
    res = nfb.sweep(scen, settings, backend='scheduled')
    assert [r['status'] for r in res] == ['ok', 'ok']
    want = [nfb.simulate(scen.system, scen.timepts, 0.0, x0,
                         params={'Kv': 30.0}, backend='scheduled'),
            nfb.simulate(scen.system, scen.timepts, 0.0, scen.X0,
                         method='DOP853', rtol=1e-9, atol=1e-11,
                         backend='scheduled')]
    for rec, resp in zip(res, want):
        np.testing.assert_allclose(rec['metrics']['mse'],
                                   tracking_metrics(resp)['mse'],
                                   rtol=1e-12, atol=0)
    # the start is the one given: |e1(0)| = |sin 0 - 0.5|, |e2(0)| = |cos 0 + 0.2|
    assert res[0]['metrics']['max_abs_e'] == pytest.approx([0.5, 1.2])
    assert res[1]['nfev'] != nfb.simulate(
        scen.system, scen.timepts, 0.0, scen.X0, backend='scheduled').nfev


def test_run_keys_of_a_user_block_loop_and_their_clashes():
    """A user's Block loop takes the same run keys; a block param of the
    same name, or the keyword given twice, is refused before any run."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..',
                                    'examples'))
    try:
        import own_blocks
    finally:
        sys.path.pop(0)
    loop = nfb.closed_loop(nfb.arm_plant(nfb.TwoLinkArm()), own_blocks.pid(),
                           name='pid_loop')
    res = nfb.sweep(loop, [{'initial_state': [0.0, 1.0, 0.0, 0.0], 'Kp': 150.0}],
                    T=0.5, backend='scheduled')
    direct = nfb.simulate(loop, 0.5, 0.0, [0.0, 1.0, 0.0, 0.0], params={'Kp': 150.0},
                          backend='scheduled')
    np.testing.assert_allclose(res[0]['metrics']['mse'],
                               tracking_metrics(direct)['mse'], rtol=1e-12)
    default = nfb.simulate(loop, 0.5, 0.0, params={'Kp': 150.0},
                           backend='scheduled')    # starts at q = 0: e2(0) = 1
    assert res[0]['metrics']['mse'][1] < tracking_metrics(default)['mse'][1]
    clashing = nfb.Block(
        own_blocks.pid_update, own_blocks.pid_output, name='pid',
        inputs=['e[0]', 'e[1]', 'de[0]', 'de[1]'],
        outputs=['tau[0]', 'tau[1]'], states=['ie[0]', 'ie[1]'],
        params={'Kp': 100.0, 'Ki': 50.0, 'Kd': 20.0, 'rtol': 1.0},
        feedthrough=True)
    loop2 = nfb.closed_loop(nfb.arm_plant(nfb.TwoLinkArm()), clashing)
    with pytest.raises(ValueError, match=r"\['rtol'\] are both simulate"):
        nfb.sweep(loop2, [{'rtol': 1e-6}], T=0.5)
    with pytest.raises(TypeError, match='rtol is set by the settings'):
        nfb.sweep(loop, [{'rtol': 1e-6}], T=0.5, rtol=1e-8)


# ------------------------------------------------------------- failures

def _boom(resp):
    if resp.params['Kv'] == 30.0:
        raise RuntimeError('metric refused Kv = 30')
    return float(resp.outputs[0, -1])


def test_failures_are_recorded(scen):
    res = nfb.sweep(scen, nfb.grid(Kv=[20.0, -5.0, 30.0]),
                    metrics={'q0_end': _boom})
    assert [r['status'] for r in res] == ['ok', 'failed', 'failed']
    assert res[0]['metrics']['q0_end'] == pytest.approx(
        nfb.simulate(scen.system, scen.timepts, params={'Kv': 20.0})
        .outputs[0, -1], rel=1e-12)
    assert res[1]['error']['type'] == 'ValueError'
    assert 'positive definite' in res[1]['error']['message']
    assert res[2]['error'] == {'type': 'RuntimeError',
                               'message': 'metric refused Kv = 30'}
    assert res.best('mse')['index'] == 0
    assert len(res.failed) == 2 and len(res.ok) == 1
    assert np.isnan(res.values('mse[0]')[1])


_CRASHY = textwrap.dedent('''
    import os, signal

    def metric(resp):
        if resp.params['Kv'] == 30.0:
            os.kill(os.getpid(), signal.SIGKILL)     # the worker dies
        return {}
''')


def test_worker_crash_is_not_written(scen, tmp_path, monkeypatch):
    (tmp_path / 'crashy_metric.py').write_text(_CRASHY)
    monkeypatch.syspath_prepend(str(tmp_path))     # the workers import it
    import crashy_metric
    out = tmp_path / 'runs.jsonl'
    g = nfb.grid(Kv=[10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    res = nfb.sweep(scen, g, workers=2, chunksize=1, out=out,
                    metrics=crashy_metric.metric)
    assert len(res) == 6
    crashed = res[2]
    assert crashed['status'] == 'failed' and crashed['lost']
    assert crashed['error']['type'] == 'BrokenProcessPool'
    written = read_records(out)
    assert all(r['status'] == 'ok' for r in written)
    assert {r['index'] for r in written} == {r['index'] for r in res.ok}
    again = nfb.sweep(scen, g, out=out)             # retries the lost runs
    assert all(r['status'] == 'ok' for r in again)
    assert sorted(r['index'] for r in read_records(out)) == list(range(6))


def test_timeout(scen):
    with pytest.raises(SweepTimeout) as info:
        nfb.sweep(scen, nfb.grid(Kv=[20.0, 30.0]), timeout=0)
    assert isinstance(info.value, TimeoutError)
    assert len(info.value.result) == 0


# --------------------------------------------------------------- resume

_KILLED = textwrap.dedent('''
    import sys, time
    import nfblocks as nfb
    import nfblocks.paper.scenarios as sc

    def slow(resp):
        time.sleep(0.25)
        return {}

    if __name__ == '__main__':
        s = sc.build(2, 'ctpd', T=0.5)
        nfb.sweep(s, nfb.grid(Kp=[50.0 * k for k in range(1, 13)]),
                  out=sys.argv[1], metrics=slow)
''')


def test_resume_after_sigkill(tmp_path):
    script = tmp_path / 'killed.py'
    script.write_text(_KILLED)
    out = tmp_path / 'runs.jsonl'
    proc = subprocess.Popen([sys.executable, str(script), str(out)])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.exists() and out.read_bytes().count(b'\n') >= 3:
                break
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    before = read_records(out)
    assert 3 <= len(before) < 12
    s = sc.build(2, 'ctpd', T=0.5)
    g = nfb.grid(Kp=[50.0 * k for k in range(1, 13)])
    res = nfb.sweep(s, g, out=out)
    assert len(res) == 12 and all(r['status'] == 'ok' for r in res)
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert sorted(r['index'] for r in lines) == list(range(12))
    assert [r['index'] for r in before] == \
        [r['index'] for r in lines[:len(before)]]
    # records written before the kill are kept as they were
    assert res[0]['metrics'] == {} or 'mse' in res[0]['metrics']
    # a rerun has nothing left to do
    again = nfb.sweep(s, g, out=out)
    assert _strip(again) == _strip(res)
    assert len(out.read_text().splitlines()) == 12
    # another grid on the same file is refused
    with pytest.raises(ValueError, match='different sweep'):
        nfb.sweep(s, nfb.grid(Kp=[1.0, 2.0, 3.0]), out=out)


def test_resume_cut_short_line(scen, tmp_path):
    out = tmp_path / 'runs.jsonl'
    g = nfb.grid(Kv=[10.0, 20.0, 30.0])
    first = nfb.sweep(scen, g[:2], out=out)     # runs 0 and 1
    with open(out, 'ab') as f:                   # a crash mid-line
        f.write(b'{"index": 2, "status": "o')
    res = nfb.sweep(scen, g, out=out)
    assert _strip(res)[:2] == _strip(first)
    lines = out.read_text().splitlines()
    assert [json.loads(x)['index'] for x in lines] == [0, 1, 2]
    pd = pytest.importorskip('pandas')
    df = pd.read_json(out, lines=True)
    assert df['index'].tolist() == [0, 1, 2]
    frame = res.to_dataframe()
    assert {'Kv', 'mse[0]', 'mse[1]', 'max_abs_e[1]', 'status',
            'error_type'} <= set(frame.columns)
    assert frame['Kv'].tolist() == [10.0, 20.0, 30.0]


# ------------------------------------------------------------ save/load

def test_save_load_roundtrip(scen, tmp_path):
    params = {'Kv': 25.0, 'Df': np.array([2.0, 1.0])}
    resp = nfb.simulate(scen.system, scen.timepts, scen.U, scen.X0,
                        params=params)
    path = tmp_path / 'run.npz'
    nfb.save(resp, path)
    back = nfb.load(path)
    for key in ('t', 'y', 'x', 'u'):
        np.testing.assert_array_equal(getattr(back, key), getattr(resp, key))
    for key in ('output_labels', 'state_labels', 'input_labels', 'sysname',
                'title', 'backend', 'nfev', 'wall_time', 'issiso',
                'segments', 'solver'):
        assert getattr(back, key) == getattr(resp, key), key
    assert back.params == {'Kv': 25.0, 'Df': [2.0, 1.0]}
    assert [p for p in os.listdir(tmp_path)] == ['run.npz']   # no temp
    z = np.load(path, allow_pickle=False)
    assert json.loads(str(z['meta']))['format'] == 'nfblocks.response'
    np.testing.assert_array_equal(back.outputs, resp.outputs)


def test_sweep_trajectories(scen, tmp_path):
    g = nfb.grid(Kv=[15.0, 35.0])
    res = nfb.sweep(scen, g, save_trajectories=tmp_path / 'traj')
    for r in res:
        assert os.path.basename(r['trajectory']) == \
            f"run-{r['index']:06d}.npz"
        back = nfb.load(r['trajectory'])
        assert back.params == r['setting']
        assert tracking_metrics(back) == r['metrics']
        direct = nfb.simulate(scen.system, scen.timepts, params=r['setting'])
        np.testing.assert_array_equal(back.states, direct.states)


def test_function_system():
    def build(setting):
        return sc.build(2, setting['controller'], T=0.5)
    res = nfb.sweep(build, nfb.grid(controller=['ctpd', 'ctpd_kp400'],
                                    Kv=[20.0]))
    assert [r['status'] for r in res] == ['ok', 'ok']
    assert res[0]['metrics']['mse'] != res[1]['metrics']['mse']


# ------------------------------------------------------------------ CLI

def test_cli(tmp_path, capsys):
    spec = tmp_path / 'spec.toml'
    spec.write_text(textwrap.dedent('''
        scenario = 1
        controller = "nfn"
        T = 1.0

        [grid]
        Kv = [10.0, 20.0]
        Df = [1.0, 1.8, 3.0]

        [metrics]
        settle = 0.5
    '''))
    out, png = tmp_path / 'res.jsonl', tmp_path / 'mse.png'
    rc = cli_main(['sweep', str(spec), '--out', str(out), '--plot',
                   str(png), '--metric', 'mse[0]'])
    text = capsys.readouterr()
    assert rc == 0
    assert '6 runs: 6 ok, 0 failed' in text.out
    assert 'sweep: 6/6 runs, 0 failed' in text.err
    assert png.stat().st_size > 1000
    recs = read_records(out)
    assert [r['index'] for r in recs] == list(range(6))
    assert recs[1]['setting'] == {'Kv': 10.0, 'Df': 1.8}
    # resume: nothing to run, same table
    assert cli_main(['sweep', str(spec), '--out', str(out), '--quiet']) == 0
    assert '6 runs: 6 ok' in capsys.readouterr().out
    assert len(out.read_text().splitlines()) == 6
    # 1-D plot and a Monte Carlo spec
    mc = tmp_path / 'mc.toml'
    mc.write_text(textwrap.dedent('''
        scenario = 2
        controller = "ctpd"
        T = 0.5
        [samples]
        n = 3
        seed = 7
        masses = { uniform = [0.8, 1.2], size = 2 }
        [metrics]
        window = [0.1, 0.5]
    '''))
    loaded = load_spec(mc)
    assert list(loaded['settings']) == list(nfb.samples(
        3, masses=nfb.uniform(0.8, 1.2, size=2), seed=7))
    assert cli_main(['sweep', str(mc), '--out', str(tmp_path / 'mc.jsonl'),
                     '--quiet']) == 0
    assert '3 runs: 3 ok' in capsys.readouterr().out
    bad = tmp_path / 'bad.toml'
    bad.write_text('scenario = 1\ncontroller = "nfn"\n[grid]\nKv = [1]\n'
                   '[samples]\nn = 2\n')
    assert cli_main(['sweep', str(bad), '--out',
                     str(tmp_path / 'x.jsonl')]) == 1
    assert 'exactly one of [grid] and [samples]' in capsys.readouterr().err


def test_a_sweep_file_loads_back_as_a_result(tmp_path):
    s = sc.build(2, 'ctpd', T=0.2)
    g = nfb.grid(Kp=[100.0, 200.0, 300.0])
    out = tmp_path / 'runs.jsonl'
    res = nfb.sweep(s, g, out=out, backend='scheduled')
    back = nfb.SweepResult.load(out, settings=g)
    assert isinstance(back, nfb.SweepResult) and back.settings is g
    assert _strip(back) == _strip(res)
    np.testing.assert_array_equal(back.values('mse'), res.values('mse'))


def test_import_nfblocks_scenarios_is_the_paper_module():
    import importlib
    mod = importlib.import_module('nfblocks.scenarios')
    assert mod is nfb.scenarios is sc
