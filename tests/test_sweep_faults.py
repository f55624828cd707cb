"""Faults of a sweep on its own process pool: a worker that dies costs only
the run that killed it, a script without the ``__main__`` guard is told
what to do, and a sweeping process killed by SIGKILL leaves no worker."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.sweeps import SweepWorkersDied, read_records

psutil = pytest.importorskip('psutil')
pytestmark = pytest.mark.skipif(os.name != 'posix', reason='POSIX signals')

_KILLER = textwrap.dedent('''
    import os, signal

    def metric(resp):
        kp = resp.params['Kp']
        if kp == 250.0:                      # this run kills its worker
            os.kill(os.getpid(), signal.SIGKILL)
        return {'kp': kp}
''')


def test_a_dead_worker_costs_only_the_run_that_killed_it(tmp_path,
                                                         monkeypatch):
    (tmp_path / 'killer_metric.py').write_text(_KILLER)
    monkeypatch.syspath_prepend(str(tmp_path))      # the workers import it
    import killer_metric
    s = sc.build(2, 'ctpd', T=0.2)
    kps = [50.0 * k for k in range(1, 17)]          # 16 runs, 250 is #4
    out = tmp_path / 'runs.jsonl'
    res = nfb.sweep(s, nfb.grid(Kp=kps), workers=2, chunksize=2, out=out,
                    metrics=killer_metric.metric, backend='scheduled')
    assert len(res) == 16
    lost = [r for r in res if r.get('lost')]
    assert [r['index'] for r in lost] == [4]
    assert lost[0]['error']['type'] == 'BrokenProcessPool'
    ok = [r for r in res if r['status'] == 'ok']
    assert len(ok) == 15
    assert all(r['metrics']['kp'] == kps[r['index']] for r in ok)
    # what was written: every run but the lost one, once each
    written = sorted(r['index'] for r in read_records(out))
    assert written == [i for i in range(16) if i != 4]


_UNGUARDED = textwrap.dedent('''
    import nfblocks as nfb
    import nfblocks.paper.scenarios as sc
    s = sc.build(2, 'ctpd', T=0.1)
    try:
        nfb.sweep(s, nfb.grid(Kp=[100.0, 200.0]), workers=2,
                  backend='scheduled')
    except nfb.sweeps.SweepWorkersDied as exc:
        print('SAID:', exc)
''')


def test_a_script_without_the_main_guard_is_told_what_to_do(tmp_path):
    script = tmp_path / 'unguarded.py'
    script.write_text(_UNGUARDED)
    p = subprocess.run([sys.executable, str(script)], capture_output=True,
                       text=True, timeout=300)
    said = [ln for ln in p.stdout.splitlines() if ln.startswith('SAID:')]
    assert said, p.stdout + p.stderr
    assert "if __name__ == '__main__':" in said[-1]
    assert 'died before running anything' in said[-1]


_SLOW = textwrap.dedent('''
    import os, sys, time
    import nfblocks as nfb
    import nfblocks.paper.scenarios as sc

    def slow(resp):
        time.sleep(5)
        return {}

    if __name__ == '__main__':
        s = sc.build(2, 'ctpd', T=0.1)
        print('pid', os.getpid(), flush=True)
        nfb.sweep(s, nfb.grid(Kp=[50.0 * k for k in range(1, 9)]),
                  workers=2, metrics=slow, backend='scheduled')
''')


def test_workers_exit_when_the_sweeping_process_is_killed(tmp_path):
    script = tmp_path / 'slow.py'
    script.write_text(_SLOW)
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith('pid')
        parent = psutil.Process(proc.pid)
        deadline = time.monotonic() + 120
        workers = []
        while time.monotonic() < deadline and len(workers) < 2:
            # the pool's workers: children of the forkserver, itself a child
            servers = [c for c in parent.children()
                       if 'forkserver' in ' '.join(c.cmdline())]
            workers = [w for f in servers for w in f.children()]
            time.sleep(0.2)
        assert len(workers) >= 2
        family = parent.children(recursive=True)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        gone, alive = psutil.wait_procs(family, timeout=20)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --------------------------------------- property: an out file cut anywhere
hypothesis = pytest.importorskip('hypothesis')
from hypothesis import given, settings, strategies as st  # noqa: E402

_GRID = [50.0 * k for k in range(1, 7)]


@pytest.fixture(scope='module')
def complete(tmp_path_factory):
    """A finished 6-run sweep: its scenario, grid, out file bytes, result."""
    s = sc.build(2, 'ctpd', T=0.2)
    g = nfb.grid(Kp=_GRID)
    out = tmp_path_factory.mktemp('complete') / 'runs.jsonl'
    res = nfb.sweep(s, g, out=out, backend='scheduled')
    return s, g, out.read_bytes(), res


def _records(result):
    return [(r['index'], r['setting'], r['metrics']) for r in result]


@settings(deadline=None, database=None, max_examples=25)
@given(cut=st.floats(0.0, 1.0))
def test_a_resume_after_a_cut_anywhere_equals_the_whole_run(
        complete, tmp_path_factory, cut):
    # a process killed while writing leaves any prefix of the file: the
    # resume keeps every whole record, runs the rest once, and ends with
    # each run exactly once and the results of the uninterrupted sweep
    s, g, data, whole = complete
    k = int(cut * len(data))
    out = tmp_path_factory.mktemp('cut') / 'runs.jsonl'
    out.write_bytes(data[:k])
    kept = data[:k].count(b'\n')
    res = nfb.sweep(s, g, out=out, backend='scheduled')
    assert _records(res) == _records(whole)
    lines = read_records(out)
    assert sorted(r['index'] for r in lines) == list(range(len(_GRID)))
    # the whole records before the cut are kept as they were, first
    assert [r['index'] for r in lines[:kept]] == list(range(kept))
