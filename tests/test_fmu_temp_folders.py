"""An FMU's extraction folder outlives a process stopped by SIGTERM or
SIGKILL (no clean-up runs): the next process that extracts an FMU removes
the folders of processes that no longer run, and only those."""

import os
import signal
import subprocess
import sys

import pytest

from nfblocks.fmu import _fmi


def _dead_pid():
    p = subprocess.Popen([sys.executable, '-c', 'pass'])
    p.wait()
    return p.pid


def test_orphans_of_dead_processes_are_removed_and_no_others(tmp_path):
    live = subprocess.Popen([sys.executable, '-c',
                             'import time; time.sleep(60)'])
    try:
        dead = tmp_path / f'nfblocks-fmu-{_dead_pid()}-abc123'
        mine = tmp_path / f'nfblocks-fmu-{os.getpid()}-def456'
        other = tmp_path / f'nfblocks-fmu-{live.pid}-0a0a0a'
        unrelated = [tmp_path / 'nfblocks-fmu-notapid-1',
                     tmp_path / 'nfblocks-fmu-123', tmp_path / 'other-1-2']
        for d in [dead, mine, other, *unrelated]:
            d.mkdir()
            (d / 'modelDescription.xml').write_text('<x/>')
        removed = _fmi.remove_orphans(str(tmp_path))
        assert removed == [str(dead)]
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            p.name for p in [mine, other, *unrelated])
    finally:
        live.kill()
        live.wait()


@pytest.mark.skipif(os.name != 'posix', reason='POSIX signals')
def test_a_folder_left_by_sigterm_goes_at_the_next_extraction(arm_fmu,
                                                              tmp_path):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    code = ("import sys, time, nfblocks as nfb\n"
            f"blk = nfb.fmu_plant({str(arm_fmu)!r})\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, '-c', code], env=env,
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == 'ready'
        left = [d for d in os.listdir(tmp_path)
                if d.startswith(f'nfblocks-fmu-{p.pid}-')]
        assert len(left) == 1
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert os.path.isdir(tmp_path / left[0])        # no clean-up ran
    removed = _fmi.remove_orphans(str(tmp_path))
    assert removed == [str(tmp_path / left[0])]
    assert not (tmp_path / left[0]).exists()
