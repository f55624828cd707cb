"""Fault trials: what interrupting or killing ``nfblocks paper`` and a
parallel ``nfblocks.sweep`` at a random moment leaves behind.

    python benchmarks/fault_trials.py                      # 10 trials per kind
    python benchmarks/fault_trials.py --trials 2           # quicker
    python benchmarks/fault_trials.py --only paper-sigkill,worker-kill
    python benchmarks/fault_trials.py --trials 3 --seed 7 --keep

Not a speed measurement: every trial kind is run ``--trials`` times, each
time at a random moment (``random.Random(--seed)``), and the table counts
the trials that passed each check (``-``: the check does not apply):

  paper-sigint   Ctrl-C (SIGINT to the process group, as a terminal sends
                 it; ``--sigint-to process``: the process only) at a random
                 moment of ``nfblocks paper --out DIR --scenarios 1 --T 0.01
                 --backend scheduled`` (the shortest run the command
                 allows), then the same command with ``--force``;
  paper-sigkill  the same with SIGKILL to the ``nfblocks`` process;
  sweep-sigint   Ctrl-C at a random moment of a 64-run sweep
                 (``nfb.sweep(scenarios.build(2, 'ctpd', T=0.2),
                 nfb.grid(Kp=64 values), workers=2, out='runs.jsonl',
                 backend='scheduled')``, a script the trial writes into its
                 folder and runs with this Python), then the same script
                 again (the resume);
  sweep-sigkill  the same with SIGKILL to the sweeping process;
  worker-kill    SIGKILL to one worker of the sweep's pool (a child of the
                 forkserver process) at a random moment; the sweep is left
                 to finish by itself, then resumed.

The random moment is uniform between 10 % and 100 % (paper) or 95 %
(sweep) of the wall time of one uninterrupted reference run made first
(most of such a short run is Python importing numpy, scipy,
python-control and nfblocks, and the forkserver preloading nfblocks);
with ``--phase work`` it starts at the reference run's first sign of work
instead (paper: its first line of progress on stderr; sweep: its first
record in the results file).  The worker kill waits for the pool's
workers to appear, then up to 80 % of the time they were alive in the
reference sweep (about 1-2 s on 2 cores).  Columns:

  delivered      the signal reached a process still running (otherwise
                 the run had finished first, and the checks are trivial);
  exit codes     the interrupted run exits with 130 (SIGINT) or was killed
                 (SIGKILL), or 0 if it had finished; the rerun / resume
                 and a sweep whose worker was killed exit with 0.  A run
                 that died of SIGINT (returncode -2; a shell shows 130 for
                 it too) fails, unless it had done all its work and printed
                 no traceback: then the signal came in the interpreter's
                 exit, after Python had reset its SIGINT handler (a note
                 says so);
  files complete paper: every file in DIR after the interrupted run and
                 after the rerun is whole (PNG: matplotlib reads it, it
                 starts with the PNG signature and ends with IEND; JSON
                 parses; markdown / text decode as UTF-8) and no hidden
                 temporary file (``.NAME.XXXXXXXX.tmp*``) is left after
                 the rerun; sweep: every line of the results file is a
                 whole record (after a SIGKILL a cut-short last line is
                 allowed before the resume);
  records lost   sweep: after the resume the results file holds every
                 index 0..63 (worker-kill: also at most one run lost by
                 the sweep, as ``'lost': True``, and not written);
  records dup.   sweep: no index twice in the results file;
  procs left     every process of the run's family (its children,
                 recursively: forkserver, workers, resource tracker; a
                 union of snapshots taken every 0.1 s up to the signal,
                 or the end of the sweep whose worker was killed)
                 has ended 20 s after the signal (worker-kill: 20 s after
                 the sweep ended); zombies count as ended;
  resume equal   paper: after the rerun DIR holds exactly the files of an
                 uninterrupted run; sweep: the resumed file's records
                 equal the reference sweep's (same settings, status ok,
                 ``mse`` to 1e-12 relative).

Every subprocess runs under ``--timeout`` seconds (default 300); one that
hangs is killed with its family and its trial fails.  The script exits
with status 1 if any check failed, and prints what failed for each trial.
"""

import argparse
import collections
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import psutil

from backends import table                      # noqa: E402  (same folder)

KINDS = ('paper-sigint', 'paper-sigkill', 'sweep-sigint', 'sweep-sigkill',
         'worker-kill')
COLUMNS = ('delivered', 'exit codes', 'files complete', 'records lost',
           'records dup.', 'procs left', 'resume equal')
APPLIES = {'paper': ('delivered', 'exit codes', 'files complete',
                     'procs left', 'resume equal'),
           'sweep': COLUMNS}
NRUNS = 64
PAPER_ARGS = ['--scenarios', '1', '--T', '0.01', '--backend', 'scheduled']
LEFTOVER = re.compile(r'\A\..+\.[0-9a-f]{8}\.tmp')
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
PNG_END = b'IEND\xaeB`\x82'

SWEEP_JOB = textwrap.dedent('''\
    """One 64-run sweep (written and run by benchmarks/fault_trials.py)."""
    import json
    import os
    import sys


    def main(out, summary):
        import numpy as np

        import nfblocks as nfb
        from nfblocks.paper import scenarios

        scen = scenarios.build(2, 'ctpd', T=0.2)
        settings = nfb.grid(Kp=np.linspace(50.0, 400.0, {n}).tolist())
        print('sweep job: imported, sweeping', file=sys.stderr, flush=True)
        res = nfb.sweep(scen, settings, workers=2, out=out,
                        backend='scheduled')
        rows = [{{'index': r['index'], 'status': r['status'],
                  'lost': bool(r.get('lost')), 'error': r.get('error')}}
                for r in res]
        with open(summary + '.part', 'w') as f:
            json.dump(rows, f)
        os.replace(summary + '.part', summary)


    if __name__ == '__main__':
        try:                     # the imports too: Ctrl-C at any moment
            main(sys.argv[1], sys.argv[2])
        except KeyboardInterrupt:
            print('sweep job: interrupted', file=sys.stderr)
            sys.exit(130)
    ''').format(n=NRUNS)


# ---------------------------------------------------------------------------
# Processes
# ---------------------------------------------------------------------------

_JOBS = []                  # every Job started (ended if this script stops)


class Job:
    """A subprocess in a session of its own, its output in files, and the
    union of its descendants seen so far (``family``)."""

    def __init__(self, cmd, folder, name, cwd=None, work_file=None):
        _JOBS.append(self)
        self.name = name
        self.out_path = os.path.join(folder, f'{name}.out')
        self.err_path = os.path.join(folder, f'{name}.err')
        with open(self.out_path, 'wb') as out, \
                open(self.err_path, 'wb') as err:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=err,
                                         cwd=cwd or folder,
                                         start_new_session=True)
        self.start = time.perf_counter()
        # s from the start to: the first line on stderr, or the first bytes
        # of ``work_file``; the first and last snapshot with pool workers
        self.work_file = work_file or self.err_path
        self.first_output = None
        self.workers_seen = None
        self.family = {}
        try:
            self.ps = psutil.Process(self.proc.pid)
        except psutil.Error:             # pragma: no cover - ended at once
            self.ps = None

    def elapsed(self):
        return time.perf_counter() - self.start

    def snapshot(self):
        now = self.elapsed()
        if self.first_output is None and os.path.exists(self.work_file) \
                and os.path.getsize(self.work_file):
            self.first_output = now
        if self.ps is None or self.proc.poll() is not None:
            return
        try:
            for c in self.ps.children(recursive=True):
                self.family.setdefault(c.pid, c)
        except psutil.Error:                # a zombie among them: next time
            pass
        if self.workers():
            first = now if self.workers_seen is None else self.workers_seen[0]
            self.workers_seen = (first, now)

    def workers(self):
        """The pool's workers: children of the child that is the
        forkserver."""
        try:
            servers = [c for c in self.ps.children()
                       if 'forkserver' in ' '.join(c.cmdline())]
            return [w for s in servers for w in s.children()
                    if w.status() != psutil.STATUS_ZOMBIE]
        except psutil.Error:
            return []

    def watch_until(self, moment, every=0.1):
        """Snapshot the family until ``moment`` s after the start or the
        end of the process; True if it still runs."""
        while self.proc.poll() is None:
            left = moment - self.elapsed()
            if left <= 0:
                self.snapshot()
                return True
            self.snapshot()
            time.sleep(min(every, left))
        return False

    def wait(self, timeout):
        """The exit code, or None if it did not end within ``timeout``."""
        try:
            return self.proc.wait(timeout=max(0.0, timeout))
        except subprocess.TimeoutExpired:
            return None

    def stderr_tail(self, n=3):
        try:
            with open(self.err_path, 'rb') as f:
                lines = f.read().decode('utf-8', 'replace').splitlines()
        except OSError:
            return ''
        return ' | '.join(line.strip() for line in lines[-n:])

    def kill_all(self):
        """End the process and every member of its family still alive (all
        started by this script), by pid."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except OSError:
                pass
            self.proc.kill()
            self.proc.wait()
        for p in self.family.values():
            try:
                p.kill()
            except psutil.Error:
                pass


def _await_end(job, res, timeout, since, hung):
    """Wait for ``job`` to end within ``timeout`` of its start; a job that
    does not fails 'exit codes' with the message ``hung`` and is killed.
    Returns its exit code (None: hung) and the members of its process
    family still alive 20 s after ``since`` (a monotonic time; None: when
    the wait ended)."""
    rc = job.wait(timeout - job.elapsed())
    since = time.monotonic() if since is None else since
    if rc is None:
        res.fail('exit codes', hung)
    left = family_left(job.family.values(), since + 20)
    if rc is None:
        job.kill_all()
    return rc, left


def family_left(family, until):
    """The members of ``family`` (psutil.Process) still alive at the
    monotonic time ``until`` (zombies count as ended)."""
    _, alive = psutil.wait_procs(list(family),
                                 timeout=max(0.0, until - time.monotonic()))
    left = []
    for p in alive:
        try:
            if p.status() == psutil.STATUS_ZOMBIE:
                continue
            left.append(f'{p.pid} ({" ".join(p.cmdline())[:80]})')
        except psutil.Error:
            continue
    return left


def run_to_end(cmd, folder, name, timeout, work_file=None):
    """Run ``cmd`` to its end: (exit code or None if it hung, Job)."""
    job = Job(cmd, folder, name, work_file=work_file)
    while job.proc.poll() is None and job.elapsed() < timeout:
        job.snapshot()
        time.sleep(0.1)
    rc = job.wait(timeout - job.elapsed())
    if rc is None:
        job.kill_all()
    return rc, job


# ---------------------------------------------------------------------------
# Checks of files
# ---------------------------------------------------------------------------

def check_file(path):
    """None if the file at ``path`` is whole, else what is wrong."""
    ext = os.path.splitext(path)[1].lower()
    try:
        with open(path, 'rb') as f:
            data = f.read()
    except OSError as exc:
        return f'cannot read: {exc}'
    if ext == '.png':
        if not data.startswith(PNG_SIGNATURE):
            return 'no PNG signature'
        if not data.endswith(PNG_END):
            return 'does not end with IEND'
        try:
            import matplotlib.image
            img = matplotlib.image.imread(path)
            if img.size == 0:
                return 'empty image'
        except Exception as exc:
            return f'matplotlib cannot read it: {type(exc).__name__}: {exc}'
    elif ext == '.gif':
        if not (data.startswith(b'GIF8') and data.endswith(b';')):
            return 'not a whole GIF'
    elif ext == '.json':
        try:
            json.loads(data.decode('utf-8'))
        except ValueError as exc:
            return f'JSON does not parse: {exc}'
    elif ext in ('.md', '.txt'):
        try:
            text = data.decode('utf-8')
        except UnicodeDecodeError as exc:
            return f'not UTF-8: {exc}'
        if not text.strip():
            return 'empty'
    elif ext == '.npz':
        try:
            import numpy as np
            with np.load(path) as z:
                for k in z.files:
                    z[k]
        except Exception as exc:
            return f'numpy cannot read it: {type(exc).__name__}: {exc}'
    elif not data:
        return 'empty'
    return None


def check_folder(folder):
    """(files: sorted relative paths, leftovers, problems) of ``folder``."""
    files, leftovers, problems = [], [], []
    if not os.path.isdir(folder):
        return files, leftovers, problems
    for root, dirs, names in os.walk(folder):
        for name in sorted(names):
            rel = os.path.relpath(os.path.join(root, name), folder)
            if LEFTOVER.match(name):
                leftovers.append(rel)
                continue
            files.append(rel)
            why = check_file(os.path.join(root, name))
            if why:
                problems.append(f'{rel}: {why}')
    return sorted(files), sorted(leftovers), problems


def read_lines(path):
    """(records, bad line numbers, cut-short last line?) of a JSON-lines
    results file."""
    records, bad, cut = [], [], False
    if not os.path.exists(path):
        return records, bad, cut
    with open(path, 'rb') as f:
        data = f.read()
    lines = data.split(b'\n')
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or 'index' not in rec:
                raise ValueError
            records.append(rec)
        except ValueError:
            if k == len(lines) - 1:
                cut = True
            else:
                bad.append(k + 1)
    return records, bad, cut


def same_mse(a, b, rtol=1e-12):
    if a is None or b is None or len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x is None or y is None:
            if x is not y:
                return False
        elif abs(x - y) > rtol * max(abs(x), abs(y)):
            return False
    return True


# ---------------------------------------------------------------------------
# The trials
# ---------------------------------------------------------------------------

def _s(seconds):
    return '?' if seconds is None else f'{seconds:.1f} s'


class Context:
    def __init__(self, args, root):
        self.args, self.root = args, root
        self.python = args.python
        here = os.path.join(os.path.dirname(self.python), 'nfblocks')
        self.nfblocks = [here] if os.path.exists(here) else [
            self.python, '-c',
            'import sys; from nfblocks.cli import main; sys.exit(main())']
        self.paper_ref = None           # (files, seconds, first output)
        self.sweep_ref = None           # ({index: record}, ..., ...)

    def moment(self, rng, ref, high):
        """A random moment (s after the start) for a run like ``ref``:
        between 10 % and ``high`` of its wall time, or (``--phase work``)
        between its first sign of work (paper: a line of output; sweep: a
        record in the results file) and ``high`` of its wall time."""
        dt, first = ref[1], ref[2]
        if self.args.phase == 'work' and first is not None:
            return rng.uniform(first, max(first, high * dt))
        return rng.uniform(0.1, high) * dt

    def paper_cmd(self, out, force=False):
        return self.nfblocks + ['paper', '--out', out] + PAPER_ARGS + (
            ['--force'] if force else [])

    def sweep_cmd(self, folder, summary='summary.json'):
        job = os.path.join(folder, 'sweep_job.py')
        with open(job, 'w') as f:
            f.write(SWEEP_JOB)
        return [self.python, job, os.path.join(folder, 'runs.jsonl'),
                os.path.join(folder, summary)]

    def reference_paper(self):
        if self.paper_ref is None:
            folder = os.path.join(self.root, 'reference-paper')
            os.makedirs(folder)
            out = os.path.join(folder, 'out')
            t0 = time.perf_counter()
            rc, job = run_to_end(self.paper_cmd(out), folder, 'paper',
                                 self.args.timeout)
            dt = time.perf_counter() - t0
            files, leftovers, problems = check_folder(out)
            if rc != 0 or leftovers or problems or not files:
                sys.exit(f'the uninterrupted reference run of nfblocks paper '
                         f'failed (exit code {rc}; {job.stderr_tail()}; '
                         f'leftovers {leftovers}; problems {problems})')
            self.paper_ref = (files, dt, job.first_output)
            print(f'reference: nfblocks paper {" ".join(PAPER_ARGS)} took '
                  f'{dt:.1f} s (first output after {_s(job.first_output)}), '
                  f'files: {", ".join(files)}', flush=True)
        return self.paper_ref

    def reference_sweep(self):
        if self.sweep_ref is None:
            folder = os.path.join(self.root, 'reference-sweep')
            os.makedirs(folder)
            t0 = time.perf_counter()
            rc, job = run_to_end(self.sweep_cmd(folder), folder, 'sweep',
                                 self.args.timeout,
                                 os.path.join(folder, 'runs.jsonl'))
            dt = time.perf_counter() - t0
            recs, bad, cut = read_lines(os.path.join(folder, 'runs.jsonl'))
            by_index = {r['index']: r for r in recs}
            if rc != 0 or bad or cut or sorted(by_index) != list(
                    range(NRUNS)) or len(recs) != NRUNS or any(
                    r['status'] != 'ok' for r in recs):
                sys.exit(f'the uninterrupted reference sweep failed (exit '
                         f'code {rc}; {job.stderr_tail()}; {len(recs)} '
                         f'records)')
            self.sweep_ref = (by_index, dt, job.first_output,
                              job.workers_seen)
            w = job.workers_seen
            print(f'reference: the {NRUNS}-run sweep on 2 workers took '
                  f'{dt:.1f} s (first record after {_s(job.first_output)}; '
                  f'pool workers seen ' + (f'from {w[0]:.1f} to {w[1]:.1f} s'
                                           if w else 'never') + ')',
                  flush=True)
        return self.sweep_ref


def _signal(job, sig, to_group):
    try:
        if to_group:
            os.killpg(job.proc.pid, sig)
        else:
            job.proc.send_signal(sig)
    except (ProcessLookupError, PermissionError):
        pass


def _traceback(job):
    """The outermost and innermost frames of a traceback on the job's
    stderr ('' if none)."""
    try:
        with open(job.err_path, 'rb') as f:
            lines = f.read().decode('utf-8', 'replace').splitlines()
    except OSError:
        return ''
    if not any(line.startswith('Traceback') for line in lines):
        return ''
    frames = [line.strip() for line in lines
              if line.strip().startswith('File ')]
    keep = frames[:2] + ['...'] + frames[-2:] if len(frames) > 4 else frames
    return ' / '.join(keep) + ' / ' + lines[-1].strip()


def interrupted_run(ctx, job, sig, moment, res, finished):
    """Send ``sig`` at ``moment``; check the exit code and the family.
    ``finished()``: whether the run had done all its work (then a death by
    SIGINT without a traceback is the signal landing in the interpreter's
    exit, after Python reset its SIGINT handler, and passes).  Returns the
    exit code (None: hung, killed)."""
    timeout = ctx.args.timeout
    running = job.watch_until(moment)
    t_sig = time.monotonic()
    if running:
        _signal(job, sig, sig == signal.SIGINT and
                ctx.args.sigint_to == 'group')
    res.check('delivered', running, f'finished after {job.elapsed():.2f} s, '
              f'before the signal at {moment:.2f} s')
    rc, left = _await_end(job, res, timeout, t_sig,
                          f'did not end within the timeout of {timeout:.0f} '
                          f's after the signal (killed)')
    if rc is not None:
        ok = rc == 0 or (rc == 130 if sig == signal.SIGINT else rc == -sig)
        why = f'exit code {rc}'
        if rc == -signal.SIGINT and sig == signal.SIGINT:
            tb = _traceback(job)
            if not tb and finished():
                ok = True
                res.note(f'died of SIGINT (the shell shows 130) with no '
                         f'traceback after finishing its work: the signal '
                         f'at {moment:.2f} s landed in the interpreter\'s '
                         f'exit')
            elif tb:
                why += (' (died of SIGINT: an uncaught KeyboardInterrupt '
                        'outside the handler that gives 130, the shell '
                        'shows 130; traceback: ' + tb + ')')
            else:
                why += (' (died of SIGINT, no traceback, work not finished;'
                        ' stderr: ' + job.stderr_tail(2) + ')')
        res.check('exit codes', ok, why)
        if running and rc == 0:
            res.note(f'the signal at {moment:.2f} s reached the running '
                     f'process, which still exited with 0')
    res.check('procs left', not left, f'alive 20 s after the signal: {left}')
    if left:
        for p in job.family.values():
            try:
                p.kill()
            except psutil.Error:
                pass
    return rc


def trial_paper(ctx, kind, folder, rng, res):
    ref = ctx.reference_paper()
    ref_files = ref[0]
    sig = signal.SIGINT if kind == 'paper-sigint' else signal.SIGKILL
    out = os.path.join(folder, 'out')
    moment = ctx.moment(rng, ref, 1.0)
    res.moment = moment
    job = Job(ctx.paper_cmd(out), folder, 'interrupted')
    rc = interrupted_run(ctx, job, sig, moment, res,
                         lambda: 'total time' in job.stderr_tail(1))
    if rc is None:
        return
    files, leftovers, problems = check_folder(out)
    res.check('files complete', not problems,
              f'after the interrupted run: {problems}')
    if leftovers:
        res.note(f'left by the interrupted run: {leftovers}'
                 + (' (SIGINT: the writer should have removed them)'
                    if sig == signal.SIGINT else ''))
    res.detail = (f'{len(files)} files, {len(leftovers)} temporary after the '
                  f'{"Ctrl-C" if sig == signal.SIGINT else "kill"}')
    rc2, job2 = run_to_end(ctx.paper_cmd(out, force=True), folder, 'rerun',
                           ctx.args.timeout)
    res.check('exit codes', rc2 == 0,
              f'the --force rerun exited with {rc2}: {job2.stderr_tail()}')
    files, leftovers, problems = check_folder(out)
    res.check('files complete', not problems and not leftovers,
              f'after the --force rerun: problems {problems}, temporary '
              f'files {leftovers}')
    res.check('resume equal', files == ref_files,
              f'after the --force rerun DIR holds {files}, an uninterrupted '
              f'run {ref_files}')


def check_resumed(ctx, out_path, res, lost_allowed=()):
    ref = ctx.reference_sweep()[0]
    recs, bad, cut = read_lines(out_path)
    res.check('files complete', not bad and not cut,
              f'after the resume: bad lines {bad}, cut-short last line {cut}')
    count = collections.Counter(r['index'] for r in recs)
    missing = sorted(set(range(NRUNS)) - set(count))
    extra = sorted(set(count) - set(range(NRUNS)))
    dups = sorted(i for i, n in count.items() if n > 1)
    res.check('records lost', not missing and not extra,
              f'after the resume missing {missing}, unknown {extra}')
    res.check('records dup.', not dups, f'after the resume twice: {dups}')
    differ = []
    for r in recs:
        want = ref.get(r['index'])
        if want is None or r['status'] != 'ok' or \
                r['setting'] != want['setting'] or not same_mse(
                    r['metrics'].get('mse'), want['metrics'].get('mse')):
            differ.append(r['index'])
    res.check('resume equal', not differ and not missing,
              f'records that differ from the reference: {sorted(differ)}')


def trial_sweep(ctx, kind, folder, rng, res):
    sig = signal.SIGINT if kind == 'sweep-sigint' else signal.SIGKILL
    out_path = os.path.join(folder, 'runs.jsonl')
    moment = ctx.moment(rng, ctx.reference_sweep(), 0.95)
    res.moment = moment
    summary = 'summary-interrupted.json'
    job = Job(ctx.sweep_cmd(folder, summary), folder, 'interrupted',
              work_file=out_path)
    rc = interrupted_run(ctx, job, sig, moment, res, lambda: os.path.exists(
        os.path.join(folder, summary)))
    if rc is None:
        return
    recs, bad, cut = read_lines(out_path)
    ok = not bad and (not cut or sig == signal.SIGKILL)
    res.check('files complete', ok, f'after the interrupted sweep: bad lines '
              f'{bad}, cut-short last line {cut}')
    count = collections.Counter(r['index'] for r in recs)
    dups = sorted(i for i, n in count.items() if n > 1)
    res.check('records dup.', not dups,
              f'after the interrupted sweep twice: {dups}')
    res.detail = (f'{len(count)} runs in the file'
                  + (', a cut-short line' if cut else ''))
    rc2, job2 = run_to_end(ctx.sweep_cmd(folder, 'summary-resume.json'),
                           folder, 'resume', ctx.args.timeout)
    res.check('exit codes', rc2 == 0,
              f'the resume exited with {rc2}: {job2.stderr_tail()}')
    check_resumed(ctx, out_path, res)


def trial_worker_kill(ctx, kind, folder, rng, res):
    ref = ctx.reference_sweep()
    timeout = ctx.args.timeout
    out_path = os.path.join(folder, 'runs.jsonl')
    # the pool's workers live for a short part of the sweep (after the
    # imports and the forkserver's preloading): wait for them, then a
    # random part of the time they were alive in the reference sweep
    seen = ref[3]
    span = 1.0 if seen is None else max(0.1, seen[1] - seen[0])
    delay = rng.uniform(0.0, 0.8) * span
    job = Job(ctx.sweep_cmd(folder), folder, 'sweep', work_file=out_path)
    victim, appeared = None, None
    while victim is None and job.proc.poll() is None and \
            job.elapsed() < timeout:
        job.snapshot()
        workers = job.workers()
        if workers and appeared is None:
            appeared = job.elapsed()
        if workers and job.elapsed() >= appeared + delay:
            victim = rng.choice(sorted(workers, key=lambda p: p.pid))
            try:
                victim.send_signal(signal.SIGKILL)
                res.moment = job.elapsed()
            except psutil.Error:
                victim = None
        else:
            time.sleep(0.02)
    if victim is None:
        res.moment = job.elapsed()
    res.check('delivered', victim is not None,
              'the sweep ended before a worker could be killed')
    while job.proc.poll() is None and job.elapsed() < timeout:
        job.snapshot()
        time.sleep(0.2)
    rc, left = _await_end(job, res, timeout, None,
                          f'the sweep did not finish within {timeout:.0f} s '
                          f'after a worker was killed (killed)')
    if rc is not None:
        res.check('exit codes', rc == 0, f'the sweep exited with {rc}: '
                  f'{job.stderr_tail()}')
    res.check('procs left', not left,
              f'alive 20 s after the sweep ended: {left}')
    lost = []
    summary = os.path.join(folder, 'summary.json')
    if rc == 0 and os.path.exists(summary):
        with open(summary) as f:
            rows = json.load(f)
        lost = [r['index'] for r in rows if r['lost']]
        failed = [r['index'] for r in rows
                  if r['status'] != 'ok' and not r['lost']]
        res.check('records lost', len(lost) <= 1 and not failed,
                  f'the sweep lost runs {lost} (at most 1 allowed) and '
                  f'failed runs {failed}')
        recs, bad, cut = read_lines(out_path)
        written = collections.Counter(r['index'] for r in recs)
        expect = set(range(NRUNS)) - set(lost)
        res.check('records lost', set(written) == expect,
                  f'before the resume the file holds {len(written)} runs, '
                  f'lost written: {sorted(set(lost) & set(written))}, '
                  f'missing: {sorted(expect - set(written))}')
        res.check('records dup.', all(n == 1 for n in written.values()),
                  'before the resume some runs are in the file twice')
        res.check('files complete', not bad and not cut,
                  f'before the resume: bad lines {bad}, cut {cut}')
    elif rc == 0:
        res.fail('records lost', 'the sweep wrote no summary')
    res.detail = f'lost {lost}' if victim is not None else 'no kill'
    rc2, job2 = run_to_end(ctx.sweep_cmd(folder, 'summary-resume.json'),
                           folder, 'resume', timeout)
    res.check('exit codes', rc2 == 0,
              f'the resume exited with {rc2}: {job2.stderr_tail()}')
    check_resumed(ctx, out_path, res)


TRIALS = {'paper-sigint': trial_paper, 'paper-sigkill': trial_paper,
          'sweep-sigint': trial_sweep, 'sweep-sigkill': trial_sweep,
          'worker-kill': trial_worker_kill}


class Result:
    """The checks of one trial: a column passes unless a check of it
    failed."""

    def __init__(self, kind):
        self.kind = kind
        self.failed = collections.defaultdict(list)
        self.notes, self.moment, self.detail = [], None, ''
        self.delivered = True

    def check(self, column, ok, why):
        if column == 'delivered':
            self.delivered = bool(ok)
            if not ok:
                self.notes.append(why)
        elif not ok:
            self.failed[column].append(why)

    def fail(self, column, why):
        self.check(column, False, why)

    def note(self, text):
        self.notes.append(text)


# ---------------------------------------------------------------------------

def _kinds(values):
    if not values:
        return list(KINDS)
    chosen = []
    for v in values:
        for part in v.split(','):
            part = part.strip()
            if not part:
                continue
            if part.isdigit() and 1 <= int(part) <= len(KINDS):
                part = KINDS[int(part) - 1]
            if part not in KINDS:
                raise SystemExit(f'--only: unknown trial kind {part!r} '
                                 f'(choose from {", ".join(KINDS)} or 1-5)')
            if part not in chosen:
                chosen.append(part)
    return [k for k in KINDS if k in chosen]


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0] + ' ' + __doc__.splitlines()[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='trial kinds: ' + ', '.join(KINDS))
    ap.add_argument('--trials', type=int, default=10, metavar='N',
                    help='trials per kind (default 10)')
    ap.add_argument('--seed', type=int, default=0,
                    help='seed of the random moments (default 0)')
    ap.add_argument('--only', action='append', metavar='KIND',
                    help='run only these kinds (repeatable or a comma list; '
                         'names or 1-5)')
    ap.add_argument('--keep', action='store_true',
                    help='keep the temporary folders (their path is printed)')
    ap.add_argument('--timeout', type=float, default=300.0, metavar='S',
                    help='seconds each subprocess may take (default 300)')
    ap.add_argument('--sigint-to', choices=('group', 'process'),
                    default='group',
                    help="Ctrl-C to the run's process group, as a terminal "
                         "sends it (default), or to its main process only")
    ap.add_argument('--phase', choices=('any', 'work'), default='any',
                    help="where the random moments fall: 'any' (default): "
                         "10 %% to the end of the reference run's wall "
                         "time, start-up (imports) included; 'work': from "
                         "the reference run's first sign of work (paper: "
                         "a line of progress, after the imports; sweep: a "
                         "record in the results file) to the end")
    ap.add_argument('--python', default=sys.executable,
                    help='the Python with nfblocks (default: this one)')
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error('--trials must be >= 1')
    kinds = _kinds(args.only)
    rng = random.Random(args.seed)
    root = tempfile.mkdtemp(prefix='nfblocks-fault-trials-')
    ctx = Context(args, root)
    print(f'fault trials: {", ".join(kinds)}; {args.trials} per kind, seed '
          f'{args.seed}, moments in phase {args.phase!r}, SIGINT to the '
          f'{args.sigint_to}; load average '
          f'{", ".join(f"{x:.2f}" for x in os.getloadavg())} on '
          f'{os.cpu_count()} cores; folder {root}', flush=True)
    t_all = time.perf_counter()
    rows, failures = [], []
    try:
        for kind in kinds:
            group = 'paper' if kind.startswith('paper') else 'sweep'
            # the reference runs are not part of the kind's time
            (ctx.reference_paper if group == 'paper'
             else ctx.reference_sweep)()
            t0 = time.perf_counter()
            results = []
            for n in range(args.trials):
                folder = os.path.join(root, kind, f'trial{n + 1:02d}')
                os.makedirs(folder)
                res = Result(kind)
                ts = time.perf_counter()
                try:
                    TRIALS[kind](ctx, kind, folder, rng, res)
                except Exception as exc:           # a bug of this script
                    res.fail('exit codes', f'the trial raised '
                             f'{type(exc).__name__}: {exc}')
                results.append(res)
                bad = sorted(res.failed)
                print(f'{kind} {n + 1}/{args.trials}: signal at '
                      f'{res.moment or 0:.2f} s'
                      f'{"" if res.delivered else " (run had ended)"}, '
                      f'{res.detail}; {time.perf_counter() - ts:.1f} s; '
                      + ('FAILED: ' + ', '.join(bad) if bad else 'ok'),
                      flush=True)
                for col in bad:
                    for why in res.failed[col]:
                        failures.append(f'{kind} trial {n + 1}, {col}: {why}')
                for text in res.notes:
                    print(f'    note: {text}', flush=True)
            dt = time.perf_counter() - t0
            row = [kind, args.trials]
            for col in COLUMNS:
                if col not in APPLIES[group]:
                    row.append('-')
                elif col == 'delivered':
                    row.append(sum(r.delivered for r in results))
                else:
                    row.append(sum(col not in r.failed for r in results))
            rows.append(row + [f'{dt:.1f}'])
    finally:
        for job in _JOBS:               # only if this script was stopped
            if job.proc.poll() is None:
                job.kill_all()
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    table(f'passes out of N per check ({time.perf_counter() - t_all:.0f} s '
          f'in all, references included)', rows,
          ['trial kind', 'trials'] + list(COLUMNS) + ['seconds'])
    if args.keep:
        print(f'\nkept: {root}')
    if failures:
        print('\nfailed checks:')
        for f in failures:
            print(f'  {f}')
        return 1
    print('\nall checks passed')
    return 0


if __name__ == '__main__':
    sys.exit(main())
