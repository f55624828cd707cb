"""The files the commands write: the output folder of ``nfblocks paper`` is
checked before anything is computed, every file goes to a temporary name
and is renamed into place, and Ctrl-C leaves each file either as it was or
complete (exit code 130, a one-line message)."""

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks import _files
from nfblocks._files import atomic_write, savefig
from nfblocks.cli import main as cli_main
from nfblocks.paper import _report_figures, report

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The shortest horizon `nfblocks paper --T` takes (scenario 4's
#: disturbance starts at 10 s): a whole run takes a few seconds.
T = 11.0
NAMES = sorted(['results.json', 'report.md']
               + [f'{name}.png' for name in report._FIGS])
PNG_START = b'\x89PNG\r\n\x1a\n'
PNG_END = b'\x00\x00\x00\x00IEND\xaeB`\x82'     # the IEND chunk, CRC included
OLD = {name: f'old {name} of an earlier run\n'.encode() for name in NAMES}


def _no_compute(*args, **kwargs):
    raise AssertionError('the scenarios were run')


def _seed(folder):
    os.makedirs(folder, exist_ok=True)
    for name, data in OLD.items():
        with open(os.path.join(folder, name), 'wb') as f:
            f.write(data)


def _is_new(name, data):
    """Whether ``data`` is a complete file of a new ``--T 11`` run."""
    if name == 'results.json':
        try:
            d = json.loads(data)
        except ValueError:
            return False
        return d['settings']['T'] == T and len(d['claims']) == 7
    if name == 'report.md':
        text = data.decode('utf-8')
        last = list(report._FIGS)[-1]
        return text.startswith('# nfblocks: the paper') and text.endswith(
            f"- `{last}.png`: {report._FIGS[last][3]}\n")
    return data.startswith(PNG_START) and data.endswith(PNG_END)


def _state(folder):
    """``{name: 'old' | 'new'}``; fails on anything else in ``folder``."""
    names = sorted(os.listdir(folder))
    assert names == NAMES, f'unexpected files: {set(names) ^ set(NAMES)}'
    out = {}
    for name in names:
        with open(os.path.join(folder, name), 'rb') as f:
            data = f.read()
        if data == OLD[name]:
            out[name] = 'old'
        else:
            assert _is_new(name, data), f'{name} is neither old nor complete'
            out[name] = 'new'
    return out


@pytest.fixture(scope='module')
def short_results():
    """Every run of the paper at the short horizon, computed once (this also
    fills the compiled-code cache that the subprocesses below load)."""
    return report.run_all(progress=False, T=T)


# ------------------------------------------------------------ the helpers

def test_atomic_write_keeps_the_old_file_when_the_write_raises(tmp_path):
    path = tmp_path / 'data.txt'
    path.write_text('old, complete\n')
    for exc in (RuntimeError('disk full'), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_write(path) as f:
                f.write('new, but only ha')
                f.flush()
                assert len(os.listdir(tmp_path)) == 2     # the temporary
                raise exc
        assert path.read_text() == 'old, complete\n'
        assert os.listdir(tmp_path) == ['data.txt']
    with atomic_write(path) as f:
        f.write('new — complete\n')
    assert path.read_text(encoding='utf-8') == 'new — complete\n'
    assert os.listdir(tmp_path) == ['data.txt']
    # no old file: nothing appears when the write fails
    with pytest.raises(ValueError):
        with atomic_write(tmp_path / 'never.bin', 'wb') as f:
            f.write(b'x')
            raise ValueError
    assert os.listdir(tmp_path) == ['data.txt']
    with pytest.raises(ValueError):
        atomic_write(path, 'a').__enter__()


def test_atomic_write_permissions_are_those_of_open(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    with atomic_write(tmp_path / 'new.txt') as f:
        f.write('x')
    assert stat.S_IMODE(os.stat(tmp_path / 'new.txt').st_mode) == \
        0o666 & ~umask
    old = tmp_path / 'old.txt'
    old.write_text('x')
    os.chmod(old, 0o640)
    with atomic_write(old) as f:
        f.write('y')
    assert stat.S_IMODE(os.stat(old).st_mode) == 0o640
    assert old.read_text() == 'y'


@pytest.mark.skipif(signal.getsignal(signal.SIGINT)
                    is not signal.default_int_handler,
                    reason="Python's default SIGINT handler is not installed")
def test_ctrl_c_is_held_back_while_a_temporary_file_is_made_or_removed():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with _files._interrupts_deferred():
            signal.raise_signal(signal.SIGINT)
            reached.append(True)
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.skipif(signal.getsignal(signal.SIGINT)
                    is not signal.default_int_handler,
                    reason="Python's default SIGINT handler is not installed")
def test_ctrl_c_in_a_garbage_collection_callback_is_not_lost():
    # Python only prints a KeyboardInterrupt raised in a weakref callback
    # (matplotlib has many) and goes on; the commands raise it again
    import weakref
    from nfblocks.cli import _ctrl_c_kept

    class Thing:
        pass

    def callback(ref):
        raise KeyboardInterrupt
    before = sys.unraisablehook
    went_on = []
    with pytest.raises(KeyboardInterrupt):
        with _ctrl_c_kept():
            thing = Thing()
            ref = weakref.ref(thing, callback)
            del thing                       # the callback runs here
            went_on.append(ref() is None)
            for _ in range(200):            # the interrupt arrives here
                time.sleep(0.001)
            went_on.append('not interrupted')
    assert went_on == [True]
    assert sys.unraisablehook is before


class _BrokenFigure:
    """Writes half a file, then raises."""

    def __init__(self, exc):
        self.exc, self.formats = exc, []

    def savefig(self, f, format=None, **kwargs):
        self.formats.append(format)
        f.write(PNG_START + b'half')
        raise self.exc


def test_savefig_keeps_the_old_file_and_passes_the_format(tmp_path):
    from matplotlib.figure import Figure
    png = tmp_path / 'plot.png'
    png.write_bytes(b'old plot')
    for exc in (RuntimeError('renderer failed'), KeyboardInterrupt()):
        fig = _BrokenFigure(exc)
        with pytest.raises(type(exc)):
            savefig(fig, png, dpi=50)
        assert fig.formats == ['png']
        assert png.read_bytes() == b'old plot'
        assert os.listdir(tmp_path) == ['plot.png']
    fig = Figure()
    fig.subplots().plot([0, 1], [0, 1])
    savefig(fig, png)
    assert png.read_bytes().startswith(PNG_START)
    assert png.read_bytes().endswith(PNG_END)
    savefig(fig, tmp_path / 'plot.svg')              # the format of the name
    assert b'<svg' in (tmp_path / 'plot.svg').read_bytes()[:500]
    savefig(fig, tmp_path / 'plot.pdf.tmp', format='pdf')
    assert (tmp_path / 'plot.pdf.tmp').read_bytes().startswith(b'%PDF')
    assert sorted(os.listdir(tmp_path)) == ['plot.pdf.tmp', 'plot.png',
                                            'plot.svg']


def test_save_keeps_the_old_response_when_the_write_raises(tmp_path,
                                                           monkeypatch):
    import control as ct
    t = np.linspace(0, 1, 5)
    resp = ct.TimeResponseData(t, np.vstack([t, 2 * t]), issiso=False,
                               output_labels=['e[0]', 'e[1]'])
    path = tmp_path / 'run.npz'
    nfb.save(resp, path)
    before = path.read_bytes()

    def half(f, **arrays):
        f.write(before[:100])
        raise KeyboardInterrupt
    monkeypatch.setattr(np, 'savez', half)
    with pytest.raises(KeyboardInterrupt):
        nfb.save(resp, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ['run.npz']


def test_sweep_plot_is_replaced_only_by_a_complete_one(tmp_path,
                                                       monkeypatch):
    from matplotlib.figure import Figure
    from nfblocks.sweeps import SweepResult, grid, plot_sweep
    g = grid(Kv=[10.0, 20.0, 30.0])
    res = SweepResult([{'index': i, 'status': 'ok', 'setting': s,
                        'metrics': {'mse': [0.1 * i, 0.2]}}
                       for i, s in enumerate(g)], g)
    png = tmp_path / 'mse.png'
    png.write_bytes(b'old plot')
    real = Figure.savefig

    def broken(self, f, **kwargs):
        f.write(b'half a plot')
        raise KeyboardInterrupt
    monkeypatch.setattr(Figure, 'savefig', broken)
    with pytest.raises(KeyboardInterrupt):
        plot_sweep(res, 'mse', png)
    assert png.read_bytes() == b'old plot'
    assert os.listdir(tmp_path) == ['mse.png']
    monkeypatch.setattr(Figure, 'savefig', real)
    plot_sweep(res, 'mse', png)
    assert png.read_bytes().endswith(PNG_END)
    assert os.listdir(tmp_path) == ['mse.png']


def test_fmu_build_keeps_the_old_fmu_when_the_write_raises(tmp_path,
                                                          monkeypatch):
    pytest.importorskip('fmpy')
    import zipfile
    from nfblocks.fmu import _build
    try:
        _build._compiler()
    except _build.BuildError:
        pytest.skip('no C compiler')
    out = tmp_path / 'arm.fmu'
    out.write_bytes(b'old fmu')

    def broken(self, *args, **kwargs):
        raise KeyboardInterrupt
    with monkeypatch.context() as m:
        m.setattr(zipfile.ZipFile, 'writestr', broken)
        with pytest.raises(KeyboardInterrupt):
            _build.build_arm_fmu(out)
    assert out.read_bytes() == b'old fmu'
    assert os.listdir(tmp_path) == ['arm.fmu']
    assert _build.build_arm_fmu(out) == out
    with zipfile.ZipFile(out) as zf:
        assert 'modelDescription.xml' in zf.namelist()
    assert os.listdir(tmp_path) == ['arm.fmu']


# --------------------------------------------------- the output folder

def _paper(capsys, *args):
    t0 = time.perf_counter()
    rc = cli_main(['paper', '--quiet', *args])
    err = capsys.readouterr().err
    return rc, err, time.perf_counter() - t0


def test_unwritable_folder_is_refused_before_computing(tmp_path, capsys,
                                                       monkeypatch):
    monkeypatch.setattr(report, 'run_all', _no_compute)
    blocker = tmp_path / 'a-file'
    blocker.write_text('not a folder')
    out = blocker / 'paper'
    rc, err, seconds = _paper(capsys, '--out', str(out))
    assert rc == 2 and seconds < 5
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert str(out) in err and 'cannot create' in err
    assert 'Not a directory' in err
    rc, err, _ = _paper(capsys, '--out', str(blocker))  # a file, not a folder
    assert rc == 2 and str(blocker) in err and 'not a folder' in err
    assert blocker.read_text() == 'not a folder'
    if hasattr(os, 'geteuid') and os.geteuid() != 0:   # root ignores modes
        locked = tmp_path / 'locked'
        locked.mkdir(mode=0o500)
        try:
            for folder in (locked, locked / 'paper'):
                rc, err, _ = _paper(capsys, '--out', str(folder))
                assert rc == 2 and str(folder) in err
                assert 'Permission denied' in err
        finally:
            os.chmod(locked, 0o700)


def test_non_empty_folder_is_refused_without_force(tmp_path, capsys,
                                                   monkeypatch):
    monkeypatch.setattr(report, 'run_all', _no_compute)
    out = tmp_path / 'paper'
    _seed(out)
    rc, err, seconds = _paper(capsys, '--out', str(out))
    assert rc == 2 and seconds < 5
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert str(out) in err and 'not empty' in err
    assert '--force' in err and 'another folder' in err
    assert _state(out) == dict.fromkeys(NAMES, 'old')
    # an empty folder (or a new one) needs no --force: it gets to computing
    (tmp_path / 'empty').mkdir()
    for folder in (tmp_path / 'empty', tmp_path / 'new' / 'paper'):
        with pytest.raises(AssertionError, match='scenarios were run'):
            cli_main(['paper', '--quiet', '--out', str(folder)])
        assert os.listdir(folder) == []


def test_force_replaces_the_files_one_by_one(tmp_path, capsys, monkeypatch,
                                             short_results):
    calls = []

    def run_all(**kwargs):
        calls.append(kwargs)
        return short_results
    monkeypatch.setattr(report, 'run_all', run_all)
    out = tmp_path / 'paper'
    _seed(out)
    (out / 'notes.txt').write_text('mine')
    # Ctrl-C while the third figure is written: the files written before it
    # are new, the others old, and nothing else is left behind
    real, count = _files.savefig, []

    def third_interrupted(fig, path, **kwargs):
        count.append(path)
        if len(count) == 3:
            raise KeyboardInterrupt
        return real(fig, path, **kwargs)
    monkeypatch.setattr(_report_figures, 'savefig', third_interrupted)
    rc, err, _ = _paper(capsys, '--out', str(out), '--force', '--T', str(T))
    assert [(c['T'], c['backend'], c['progress']) for c in calls] == \
        [(T, 'auto', False)]
    assert rc == 130
    assert err.strip().splitlines()[-1] == (
        f'nfblocks paper: interrupted; each file in {out} is either as it '
        f'was before or complete')
    assert 'Traceback' not in err
    assert (out / 'notes.txt').read_text() == 'mine'
    (out / 'notes.txt').unlink()
    new = {'results.json', 'report.md', 'fig3.png', 'fig4.png'}
    assert _state(out) == {n: 'new' if n in new else 'old' for n in NAMES}
    monkeypatch.setattr(_report_figures, 'savefig', real)
    (out / 'notes.txt').write_text('mine')
    rc, err, _ = _paper(capsys, '--out', str(out), '--force', '--T', str(T))
    assert rc == 0, err
    assert (out / 'notes.txt').read_text() == 'mine'
    (out / 'notes.txt').unlink()
    assert _state(out) == dict.fromkeys(NAMES, 'new')
    text = (out / 'report.md').read_text(encoding='utf-8')
    assert f'Horizon shortened to {T:g} s' in text


def test_sweep_plot_folder_is_checked_before_running(tmp_path, capsys):
    blocker = tmp_path / 'a-file'
    blocker.write_text('x')
    out = tmp_path / 'runs.jsonl'
    rc = cli_main(['sweep', str(tmp_path / 'spec.toml'), '--out', str(out),
                   '--plot', str(blocker / 'mse.png')])
    err = capsys.readouterr().err
    assert rc == 2 and str(blocker) in err and err.count('\n') == 1
    assert not out.exists()


def test_horizon_must_be_beyond_scenario_4s_disturbance(capsys):
    for value in ('10', 'nan', 'ten'):
        with pytest.raises(SystemExit) as exc:
            cli_main(['paper', '--T', value])
        assert exc.value.code == 2
        assert '--T' in capsys.readouterr().err


def test_help_says_what_each_command_writes(capsys):
    def help_of(*argv):
        with pytest.raises(SystemExit):
            cli_main([*argv, '--help'])
        return ' '.join(capsys.readouterr().out.split())
    text = help_of('paper')
    for word in ('results.json', 'report.md', 'fig3.png ... fig9.png',
                 'trajectories/<scenario>_<controller>.npz', '--force',
                 'temporary name', 'exit code 130', '--T SECONDS'):
        assert word in text
    text = help_of('sweep')
    for word in ('results file --out', 'with --plot, the plot',
                 'temporary name', 'exit code 130'):
        assert word in text
    pytest.importorskip('fmpy')
    text = help_of('fmu', 'build')
    assert 'one .fmu file' in text and 'temporary name' in text


# ---------------------------------------------------- Ctrl-C at any time

def _run_and_interrupt(out, after, delay):
    """Run ``nfblocks paper --force --T 11`` into ``out``; send SIGINT
    ``delay`` s after the first stderr line containing ``after``."""
    env = dict(os.environ, MPLBACKEND='Agg', PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'nfblocks.cli', 'paper', '--out', str(out),
         '--force', '--T', str(T)], cwd=ROOT, env=env, text=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        # SIGINT may be ignored in this process (e.g. under nohup): not there
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines, seen = [], threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if after in line:
                seen.set()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        while not seen.wait(0.05):
            assert proc.poll() is None, ''.join(lines)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:     # pragma: no cover - a hung run
            proc.kill()
            proc.wait()
    reader.join(10)
    return rc, ''.join(lines)


@pytest.mark.skipif(not hasattr(signal, 'SIGINT') or os.name != 'posix',
                    reason='POSIX signals')
@pytest.mark.parametrize('after, delay', [
    ('scenario 1:', 0.5),          # while the scenarios run
    ('scenario 3:', 0.0),          # later (running, or already writing)
    ('writing results.json', 0.0),  # writing the first files
    ('writing results.json', 0.6),  # writing the figures
])
def test_ctrl_c_leaves_each_file_old_or_complete(tmp_path, short_results,
                                                 after, delay):
    out = tmp_path / 'paper'
    _seed(out)
    rc, err = _run_and_interrupt(out, after, delay)
    assert rc in (0, 130), err
    assert 'Traceback' not in err
    if after.startswith('writing') and delay == 0.0:
        assert rc == 130            # the writing takes longer than that
    if rc == 130:
        assert err.splitlines()[-1] == (
            f'nfblocks paper: interrupted; each file in {out} is either as '
            f'it was before or complete')
    state = _state(out)              # only our files, each old or complete
    if rc == 0:
        assert set(state.values()) == {'new'}
    if 'writing results.json' not in err:   # stopped before writing
        assert set(state.values()) == {'old'}


def test_force_removes_what_a_killed_writer_left_and_nothing_else(tmp_path):
    # a SIGKILL between creating a temporary file and renaming it leaves
    # it behind; --force (check_output_folder(force=True)) removes those,
    # the folder's other files (hidden ones too) stay
    from nfblocks._files import _create_temp, check_output_folder
    out = tmp_path / 'paper'
    out.mkdir()
    fd, left = _create_temp(str(out), 'weights1.png', '.png')
    os.close(fd)
    fd, left2 = _create_temp(str(out), 'report.md')
    os.close(fd)
    keep = ['keep.png', '.hidden', '.notes.tmp', '.x.0a1b2c3.tmp']
    for name in keep:
        (out / name).write_text('mine')
    check_output_folder(out, force=True)
    assert sorted(os.listdir(out)) == sorted(keep)
    assert not os.path.exists(left) and not os.path.exists(left2)
