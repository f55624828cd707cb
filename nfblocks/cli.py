"""The ``nfblocks`` command.

``nfblocks paper [--out DIR] [--force] [--backend NAME] [--T SECONDS]
[--scenarios LIST] [--animate] [--setting FILE]``
    Run the paper's four scenarios (or those of ``--scenarios``, e.g.
    ``1,3``) and write results.json, report.md, fig3.png ... fig9.png,
    torques4.png and weights1.png
    (with ``--animate`` also anim_scenario<k>.gif) into DIR (default
    ./nfblocks-paper).  DIR is checked before anything is computed: it
    must be creatable and writable, and empty unless ``--force``.
``nfblocks calibrate --out DIR [--workers N] [--scheduler ADDRESS]
[--budget-s S]``
    Search the settings the paper leaves unstated (initial state, solver,
    the MSE's window and signal) for those that reproduce its four printed
    MSEs; write calibration.json, calibration.md and two figures into DIR
    (rerun: resumes from DIR/runs/).
``nfblocks fmu build [--out PATH]``
    Build the bundled two-link-arm FMU (needs fmpy and a C compiler).
``nfblocks fmu export MODULE:OBJECT --out X.fmu [--kind both|me|cs] [--fmi-version 2|3]``
    Export a Block or a loop of Blocks as a standalone FMI 2.0 or 3.0 FMU.
``nfblocks cache info|clear``
    Show or empty the compiled-code cache.
``nfblocks sweep FILE.toml --out PATH [--workers N] [--scheduler ADDRESS]``
    Run the parameter sweep or Monte Carlo study described by FILE.toml
    (docs/sweeps.md), appending one JSON record per run to the results
    file (a rerun resumes), and print a summary table (``--plot PATH``:
    a plot of a metric over a 1-D or 2-D grid).

Every file a command writes (other than the sweep's results file, which
grows one line per run) goes to a temporary name in its folder and is
renamed into place when complete, so a command that fails or is
interrupted leaves each file either as it was or complete.  Ctrl-C ends a
command with exit code 130 and a one-line message; a refused output folder
gives exit code 2.

Examples
--------
An output folder under a regular file is refused at once:

>>> import contextlib, os, sys, tempfile
>>> blocker = os.path.join(tempfile.mkdtemp(), 'a-file')
>>> open(blocker, 'w').close()
>>> with contextlib.redirect_stderr(sys.stdout):      # show the message
...     code = main(['paper', '--out', os.path.join(blocker, 'out')])
... # doctest: +ELLIPSIS
nfblocks paper: cannot create the output folder '...out': Not a directory
>>> code
2
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys

__all__ = ['main']

_PAPER = """\
Run the paper's four scenarios (and the report's extra runs) and write
into DIR: results.json (every run's metrics, the claims and the checks),
report.md (the report), fig3.png ... fig9.png (the paper's figures 3-9),
torques4.png and weights1.png (scenario 4's torques, scenario 1's NFN
weights against the hopping bound),
with --animate anim_scenario1.gif ... anim_scenario4.gif (the arm in
motion in each NFN run) and, with --save-trajectories,
trajectories/<scenario>_<controller>.npz. --scenarios 1,3 runs those
scenarios only (and writes only their figures and animations; the claims
and checks that need another scenario are reported as not run: those of
scenarios 3 and 4 need scenario 2's undisturbed runs as their reference).
Time: the first run on a new machine compiles each block kernel once
(about 30 s; shared by every environment of the same versions, see
'nfblocks cache info'); later runs take about {warm} s for all four
scenarios, plus about
{anim} s with --animate (measured on a shared 2-core machine). DIR is
checked before anything is computed: it must be creatable and writable,
and empty unless --force. Each file is written under a temporary name in
DIR and renamed into place when complete, so a run that fails or is
interrupted (Ctrl-C: exit code 130) leaves each file either as it was or
complete; with --force the files of an earlier run are replaced one by
one, and other files in DIR are left alone. A refused DIR, --scenarios or
--T gives exit code 2."""

#: Measured on a shared 2-core machine (seconds, rounded; ``time nfblocks
#: paper --out DIR --force``, with and without --animate): a warm run (the
#: compiled code cached: 8-12 s wall clock, its "total time" 5-8 s), and
#: what --animate adds for the four GIFs (404 frames: 7-11 s).
_TIMES = {'warm': '8-12', 'anim': '5-10'}

_SWEEP = """\
Run the parameter sweep or Monte Carlo study described by a TOML file
(docs/sweeps.md) and print a summary table. Writes: the results file
--out (JSON lines, one record appended per finished run, so running the
same command again resumes; a line cut short by an interrupt is dropped
then) and, with --plot, the plot (format from its extension: .png, .svg,
.pdf, ...), written under a temporary name and renamed into place when
complete, so an earlier plot is only ever replaced by a complete one.
The spec, --metric and --plot are checked before the first run: a bad
spec gives exit code 1, a --metric the runs will not have or a --plot of
anything but a [grid] of 1 or 2 names exit code 2.
Ctrl-C: exit code 130; the results file keeps the finished runs."""


_CALIBRATE = """\
Search the settings section 6 leaves unstated (the arm's initial state,
the solver and its step, the window, signal and sampling of the MSE) for
those that reproduce the paper's four printed MSEs of scenario 1, and
write into DIR: calibration.json (the best setting, the 20 best, how many
fit within 10, 20 and 50 %, the sensitivity around the best, the paper's
claims under it), calibration.md (the same in words: how far the fit can
be trusted), landscape.png (the fit over the two most influential
settings) and errors.png (scenario 1's errors under our reading and the
best). The runs go through nfblocks.sweep into DIR/runs/, so running the
same command again resumes. By default the whole study takes under 10
minutes on 2 cores. 'nfblocks paper --setting DIR/calibration.json'
reruns the paper under the best setting."""


def _stderr(message, interrupted=False):
    """Print a one-line message to stderr; after Ctrl-C on a terminal, on
    a new line (not after a progress line or the ``^C`` echo)."""
    if interrupted and getattr(sys.stderr, 'isatty', lambda: False)():
        print(file=sys.stderr)
    print(message, file=sys.stderr)


@contextlib.contextmanager
def _ctrl_c_kept():
    """Python drops a ``KeyboardInterrupt`` that lands in a garbage-collection
    callback (it prints "Exception ignored in ..." and goes on), which the
    weak references of matplotlib make likely while figures are drawn;
    raise it again in the main thread's own code instead (shortly after, from
    another thread: raised at once, it would land in this hook and be
    dropped again)."""
    import _thread
    import threading
    previous, timers = sys.unraisablehook, []

    def hook(unraisable):
        if unraisable.exc_type is not None and \
                issubclass(unraisable.exc_type, KeyboardInterrupt):
            again = threading.Timer(0.01, _thread.interrupt_main)
            again.daemon = True
            again.start()
            timers.append(again)
        else:
            previous(unraisable)
    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous
        for again in timers:         # one due now is raised here, not later
            again.join()


def _seconds(text):
    """``--T``: a number (checked against the chosen scenarios after
    parsing, by :func:`nfblocks.paper.report.check_horizon`)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a number: {text!r}") from None


def _scenario_list(text):
    """``--scenarios``: comma-separated scenario numbers, e.g. ``1,3``."""
    from .paper.report import check_scenarios
    parts = [p.strip() for p in text.split(',')]
    if not all(p.isdigit() for p in parts):
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of scenario numbers: {text!r} "
            f"(give e.g. 1,3)")
    try:
        return check_scenarios([int(p) for p in parts])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            str(exc).removeprefix('scenarios: ')) from None


def main(argv=None):
    """Entry point; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog='nfblocks',
        description='Adaptive neuro-fuzzy robot control (Theodoridis et al., '
                    'IJRA 2011) as python-control blocks.')
    parser.add_argument('--version', action='store_true',
                        help='print the version and exit')
    sub = parser.add_subparsers(dest='command')
    p = sub.add_parser('paper', help="reproduce the paper's section 6: "
                                     "writes results.json, report.md and "
                                     "figures (and animations) into --out "
                                     "DIR",
                       description=_PAPER.format(**_TIMES))
    p.add_argument('--out', metavar='DIR', default='nfblocks-paper',
                   help='output folder (default: ./nfblocks-paper); created '
                        'if missing; must be empty unless --force')
    p.add_argument('--force', action='store_true',
                   help='write into DIR even if it holds files (from an '
                        'earlier run): results.json, report.md, the figures '
                        '(and animations, trajectories) are replaced, each '
                        'as a whole; those of scenarios not run are left '
                        'as they are')
    p.add_argument('--save-trajectories', action='store_true',
                   help="also save every run's response (states, inputs, "
                        "outputs, signal names) as DIR/trajectories/"
                        "<scenario>_<controller>.npz; nfblocks.load reads "
                        "them back")
    p.add_argument('--quiet', action='store_true',
                   help='no progress output')
    p.add_argument('--backend', choices=('auto', 'compiled',
                                         'compiled-inline', 'scheduled',
                                         'python-control'),
                   default='auto',
                   help="how loops are evaluated: 'auto' (default: compiled "
                        "with numba when every block compiles, else "
                        "scheduled), or one backend by name (same results "
                        "to round-off; for comparison; 'compiled-inline' "
                        "compiles one module per loop shape)")
    p.add_argument('--T', metavar='SECONDS', type=_seconds, default=None,
                   help="horizon of every run (default: 30, the paper's); "
                        "shorter runs are quicker, e.g. for a try-out, but "
                        "are not the paper's results (report.md says so); "
                        "must be past the start of the chosen scenarios' "
                        "events: > 10 with scenario 4 (its disturbance "
                        "starts at 10 s), > 5 with 2 or 3 (the window after "
                        "the start-up transient; the load drop), >= 0.01 (one "
                        "step of the output grid) with scenario 1 alone")
    p.add_argument('--scenarios', metavar='LIST', type=_scenario_list,
                   default=None,
                   help="comma-separated scenarios to run, e.g. 1,3 (default "
                        "all: 1,2,3,4; each at most once). Only their runs "
                        "(and the report's extra runs of the same scenarios) "
                        "are made, and only their figures written (fig3, "
                        "weights1: 1; fig4-fig7: 2; fig8: 3; fig9, torques4: "
                        "4); report.md says which ran, and the claims and checks that need "
                        "another scenario are reported as not run "
                        "(results.json: \"holds\": null, \"status\": "
                        "\"not run\")")
    p.add_argument('--animate', action='store_true',
                   help="also write anim_scenario<k>.gif for each scenario "
                        "run: the arm in motion in its NFN run, the desired "
                        "tip path and the tip's trail (10 frames per second "
                        "played at 3x real time: a frame every 0.3 simulated "
                        "seconds, 101 frames for a 30 s run; 345 x 345 "
                        "pixels); adds about {anim} s for all four "
                        "scenarios".format(**_TIMES))
    p.add_argument('--setting', metavar='FILE', default=None,
                   help="run every scenario under another reading of the "
                        "settings the paper leaves unstated: FILE is the "
                        "calibration.json of 'nfblocks calibrate' (its best "
                        "setting) or a JSON object with the fields "
                        "initial_state [q1, q2, dq1, dq2], solver (RK45, "
                        "ode45, Euler, Heun, RK4), step, mse_window [t0, t1], "
                        "measure (e or r), sampling (grid or steps); "
                        "report.md says which setting was used (default: "
                        "our documented reading)")
    k = sub.add_parser(
        'calibrate', help="search the paper's unstated settings for those "
                          "that reproduce its printed MSEs: writes "
                          "calibration.json, calibration.md and figures "
                          "into --out DIR", description=_CALIBRATE)
    k.add_argument('--out', metavar='DIR', required=True,
                   help='output folder (created); a rerun with the same DIR '
                        'resumes from the runs in DIR/runs/')
    k.add_argument('--workers', metavar='N', type=int, default=None,
                   help='run on N local worker processes (default: one per '
                        'core this process may use; 1: in this process)')
    k.add_argument('--scheduler', metavar='ADDRESS', default=None,
                   help='run on the Dask cluster of this scheduler (needs '
                        'nfblocks[dask])')
    k.add_argument('--budget-s', metavar='S', type=float, default=420.0,
                   help='seconds for the search (default 420); the '
                        'sensitivity, the claims under the best setting and '
                        'the figures take about a minute or two more')
    k.add_argument('--quiet', action='store_true', help='no progress output')
    w = sub.add_parser(
        'sweep', help='run a parameter sweep or Monte Carlo study from a '
                      'TOML spec (docs/sweeps.md): writes the results file '
                      '--out (and the plot --plot)', description=_SWEEP)
    w.add_argument('spec', metavar='FILE.toml', help='the sweep spec')
    w.add_argument('--out', metavar='PATH', required=True,
                   help='results file (JSON lines, one record per run); '
                        'an existing file is resumed')
    w.add_argument('--workers', metavar='N', type=int, default=None,
                   help='run on N local worker processes')
    w.add_argument('--scheduler', metavar='ADDRESS', default=None,
                   help='run on the Dask cluster of this scheduler (e.g. '
                        'tcp://host:8786; needs nfblocks[dask])')
    w.add_argument('--plot', metavar='PATH', default=None,
                   help='write a plot of --metric over a 1-D grid (line) '
                        'or a 2-D grid (heat map); an existing file is '
                        'replaced')
    w.add_argument('--metric', default='mse',
                   help="metric for the summary and the plot: 'mse' "
                        "(joints summed), 'mse[0]', 'max_abs_e[1]', ... "
                        "(default: mse)")
    w.add_argument('--quiet', action='store_true',
                   help='no progress output')
    c = sub.add_parser(
        'cache', help='show (info) or empty (clear) the compiled-code cache',
        description="The compiled code of the block kernels (compiled once "
                    "per block kind and shared by every environment with "
                    "the same nfblocks, numba and Python versions) and of "
                    "the per-loop modules of backend='compiled-inline'. "
                    "'info' prints where it is and what it holds; 'clear' "
                    "empties it (the next run compiles again).")
    c.add_argument('action', choices=('info', 'clear'))
    sub.add_parser('fmu', help='build the bundled FMU, or export a Block or '
                               'loop as one (nfblocks fmu --help)',
                   add_help=False)
    if argv[:1] == ['fmu']:
        try:
            from .fmu._cli import main as fmu_main
        except ImportError as exc:     # pragma: no cover - fmpy missing
            print(f'nfblocks fmu: {exc}; install nfblocks[fmu]',
                  file=sys.stderr)
            return 1
        return fmu_main(argv[1:])
    args = parser.parse_args(argv)
    if args.version:
        from ._version import __version__
        print(__version__)
        return 0
    if args.command == 'paper':
        from .paper.report import check_horizon
        try:                       # against the chosen scenarios' events
            check_horizon(args.T, args.scenarios)
        except ValueError as exc:
            p.error(f'argument --T: {exc}')
        return _paper(args)
    if args.command == 'cache':
        return _cache(args)
    if args.command == 'calibrate':
        if args.workers is not None and args.scheduler is not None:
            parser.error('give --workers or --scheduler, not both')
        if args.workers is not None and args.workers < 1:
            parser.error('--workers must be >= 1')
        if not args.budget_s > 0:
            parser.error('--budget-s must be > 0')
        return _calibrate(args)
    if args.command == 'sweep':
        if args.workers is not None and args.scheduler is not None:
            parser.error('give --workers or --scheduler, not both')
        if args.workers is not None and args.workers < 1:
            parser.error('--workers must be >= 1')
        return _sweep(args)
    parser.print_help()
    return 2


def _cache(args):
    from .engine.kernelcode import cache_clear, cache_info
    if args.action == 'clear':
        n = cache_clear()
        print(f"removed {n} files from {cache_info()['root']}")
        return 0
    info = cache_info()
    print(f"nfblocks compiled-code cache: {info['root']}")
    for key, what in (('kernels', 'block kernel entries and the driver'),
                      ('compiled', 'per-loop modules of compiled-inline')):
        d = info[key]
        print(f"  {key + '/':10s} {d['modules']:4d} modules, {d['files']:5d} "
              f"files, {d['bytes'] / 1e6:7.1f} MB  ({what})")
    ents = info['kernels']['entries']
    if ents:
        print("  kernels compiled here (last compile time):")
        for name, sec in sorted(ents.items()):
            print(f"    {name}  {sec:.1f} s")
    return 0


def _paper(args):
    from ._files import OutputFolderError, check_output_folder
    from .paper import main as paper_main
    reading = None
    if args.setting is not None:
        from .paper.calibrate import load_reading
        try:
            reading = load_reading(args.setting)
        except (OSError, ValueError) as exc:
            _stderr(f'nfblocks paper: --setting: {exc}')
            return 2
    try:
        with _ctrl_c_kept():
            try:                     # before anything is computed
                check_output_folder(args.out, force=args.force)
            except OutputFolderError as exc:
                hint = ('; pass --force to replace its files, or choose '
                        'another folder with --out') \
                    if exc.reason == 'not empty' else ''
                _stderr(f'nfblocks paper: {exc}{hint}')
                return 2
            paper_main(args.out, progress=not args.quiet,
                       backend=args.backend,
                       save_trajectories=args.save_trajectories, T=args.T,
                       scenarios=args.scenarios, animate=args.animate,
                       reading=reading)
    except KeyboardInterrupt:
        _stderr(f'nfblocks paper: interrupted; each file in {args.out} is '
                f'either as it was before or complete', interrupted=True)
        return 130
    except OSError as exc:
        _stderr(f'nfblocks paper: cannot write the outputs: {exc}')
        return 1
    return 0


def _cores():
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:             # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _calibrate(args):
    from ._files import OutputFolderError, check_output_folder
    try:
        check_output_folder(args.out, force=True)
    except OutputFolderError as exc:
        _stderr(f'nfblocks calibrate: {exc}')
        return 2
    from .paper.calibrate import calibrate
    client = None
    try:
        with _ctrl_c_kept():
            if args.scheduler is not None:
                try:
                    from distributed import Client
                except ImportError:
                    _stderr("nfblocks calibrate: --scheduler needs dask: "
                            "pip install 'nfblocks[dask]'")
                    return 1
                client = Client(args.scheduler)
            workers = None if client is not None else (
                args.workers or _cores())
            calibrate(args.out, workers=workers, executor=client,
                      budget_s=args.budget_s, progress=not args.quiet)
    except KeyboardInterrupt:
        _stderr(f'nfblocks calibrate: interrupted; {args.out}/runs keeps '
                f'the runs that finished (run the same command again to '
                f'resume)', interrupted=True)
        return 130
    except (ValueError, TypeError, ImportError, OSError,
            RuntimeError) as exc:
        _stderr(f'nfblocks calibrate: {exc}')
        return 1
    finally:
        if client is not None:
            client.close()
    return 0


def _sweep(args):
    from ._files import OutputFolderError, check_output_folder
    if args.plot:
        if os.path.isdir(args.plot):
            _stderr(f'nfblocks sweep: --plot {args.plot!r} is a folder; give '
                    f'a file name such as plot.png')
            return 2
        try:                        # before running: the plot's folder
            check_output_folder(os.path.dirname(os.path.abspath(args.plot)),
                                force=True)
        except OutputFolderError as exc:
            _stderr(f'nfblocks sweep: --plot: {exc}')
            return 2
    from .sweeps._spec import cli as sweep_cli
    try:
        with _ctrl_c_kept():
            return sweep_cli(args)
    except KeyboardInterrupt:            # the plot (if any) is old or whole
        _stderr(f'nfblocks sweep: interrupted; {args.out} keeps the runs '
                f'that finished (run the same command again to resume)',
                interrupted=True)
        return 130
    except (ValueError, TypeError, ImportError, OSError) as exc:
        _stderr(f'nfblocks sweep: {exc}')
        return 1


if __name__ == '__main__':       # pragma: no cover
    sys.exit(main())
