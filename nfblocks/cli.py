"""The ``nfblocks`` command.

``nfblocks paper [--out DIR] [--backend NAME]``
    Run the paper's four scenarios and write results.json, report.md and
    fig3.png ... fig9.png into DIR (default ./nfblocks-paper).
``nfblocks fmu build [--out PATH]``
    Build the bundled two-link-arm FMU (needs fmpy and a C compiler).
``nfblocks sweep SPEC.toml --out PATH [--workers N] [--scheduler ADDRESS]``
    Run the parameter sweep or Monte Carlo study described by SPEC.toml
    (docs/sweeps.md), appending one JSON record per run to the results
    file (a rerun resumes), and print a summary table (``--plot PATH``:
    a plot of a metric over a 1-D or 2-D grid).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ['main']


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
    p = sub.add_parser('paper', help="reproduce the paper's section 6")
    p.add_argument('--out', metavar='DIR', default='nfblocks-paper',
                   help='output directory (default: ./nfblocks-paper)')
    p.add_argument('--save-trajectories', action='store_true',
                   help="also save every run's response (states, inputs, "
                        "outputs, signal names) as DIR/trajectories/"
                        "<scenario>_<controller>.npz; nfblocks.load reads "
                        "them back")
    p.add_argument('--quiet', action='store_true',
                   help='no progress output')
    p.add_argument('--backend', choices=('auto', 'compiled', 'scheduled',
                                         'python-control'),
                   default='auto',
                   help="how loops are evaluated: 'auto' (default: compiled "
                        "with numba when every block compiles, else "
                        "scheduled), or one backend by name (same results "
                        "to round-off; for comparison)")
    w = sub.add_parser(
        'sweep', help='run a parameter sweep or Monte Carlo study from a '
                      'TOML spec (docs/sweeps.md)')
    w.add_argument('spec', metavar='SPEC.toml', help='the sweep spec')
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
                        'or a 2-D grid (heat map)')
    w.add_argument('--metric', default='mse',
                   help="metric for the summary and the plot: 'mse' "
                        "(joints summed), 'mse[0]', 'max_abs_e[1]', ... "
                        "(default: mse)")
    w.add_argument('--quiet', action='store_true',
                   help='no progress output')
    sub.add_parser('fmu', help='the bundled FMU (nfblocks fmu build --help)',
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
        from . import __version__
        print(__version__)
        return 0
    if args.command == 'paper':
        from .paper import main as paper_main
        paper_main(args.out, progress=not args.quiet,
                   backend=args.backend,
                   save_trajectories=args.save_trajectories)
        return 0
    if args.command == 'sweep':
        if args.workers is not None and args.scheduler is not None:
            parser.error('give --workers or --scheduler, not both')
        if args.workers is not None and args.workers < 1:
            parser.error('--workers must be >= 1')
        from .sweeps import cli as sweep_cli
        try:
            return sweep_cli(args)
        except (ValueError, TypeError, ImportError, OSError) as exc:
            print(f'nfblocks sweep: {exc}', file=sys.stderr)
            return 1
    parser.print_help()
    return 2


if __name__ == '__main__':       # pragma: no cover
    sys.exit(main())
