"""``nfblocks fmu build [--out PATH]`` and ``nfblocks fmu export
MODULE:OBJECT --out X.fmu``."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys


def main(argv=None):
    """Entry point of the ``nfblocks fmu`` subcommand; returns the exit code.

    ``argv`` are the arguments after ``fmu`` (e.g. ``['build', '--out', 'x.fmu']``).
    """
    from ._build import BuildError, build_arm_fmu
    parser = argparse.ArgumentParser(prog='nfblocks fmu',
                                     description='The bundled two-link-arm FMU.')
    sub = parser.add_subparsers(dest='command', required=True)
    b = sub.add_parser(
        'build', help='compile the bundled FMU (FMI 2.0, ME + CS)',
        description='Compile the bundled two-link-arm FMU (FMI 2.0, Model '
                    'Exchange and Co-Simulation) and write it as one .fmu '
                    'file; print its path. Writes only that file (the C '
                    'compiler works in a temporary folder, removed '
                    'afterwards). The file is written under a temporary '
                    'name in the same folder and renamed when complete, so '
                    'an existing FMU is replaced only by a complete one, '
                    'also when the build is interrupted.')
    b.add_argument('--out', metavar='PATH', default=None,
                   help='output .fmu file, or a folder to write '
                        'nfblocks_arm2.fmu into (default: the user cache, '
                        'as used by nfblocks.fmu.bundled_arm_fmu())')
    e = sub.add_parser(
        'export', help='export a Block or a loop of Blocks as an FMU',
        description='Export a Block, or an interconnect of Blocks, as a '
                    'standalone FMI 2.0 or 3.0 FMU (Model Exchange and/or '
                    'Co-Simulation) whose binary needs neither Python nor '
                    'nfblocks; print its path.  OBJECT is the name of the '
                    'system in MODULE, or of a function of no arguments '
                    'that returns it.')
    e.add_argument('target', metavar='MODULE:OBJECT',
                   help='an importable module (pkg.mod) or a .py file, and '
                        'the name of the system or of a function making it')
    e.add_argument('--out', metavar='X.fmu', required=True,
                   help='the .fmu file to write')
    e.add_argument('--kind', choices=('both', 'me', 'cs'), default='both',
                   help='Model Exchange, Co-Simulation or both (default)')
    e.add_argument('--fmi-version', type=int, choices=(2, 3), default=2,
                   help='FMI 2.0 (default) or 3.0')
    e.add_argument('--name', default=None,
                   help="the model identifier (default: the system's name)")
    e.add_argument('--step', type=float, default=1e-3,
                   help='the Co-Simulation RK4 step, s (default 0.001)')
    args = parser.parse_args(argv)
    if args.command == 'export':
        return _export(parser, args)
    if args.command == 'build':
        try:
            path = build_arm_fmu(args.out)
        except BuildError as exc:
            print(f"nfblocks fmu build: {exc}", file=sys.stderr)
            return 1
        except OSError as exc:
            print(f"nfblocks fmu build: cannot write the FMU: {exc}",
                  file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("nfblocks fmu build: interrupted; the FMU file is as it "
                  "was before, or complete", file=sys.stderr)
            return 130
        print(path)
        return 0
    return 2  # pragma: no cover


def _load(target):
    """The system that ``MODULE:OBJECT`` names (a function of no arguments
    is called)."""
    module, sep, name = target.rpartition(':')
    if not sep or not module or not name:
        raise ValueError(f"expected MODULE:OBJECT, got {target!r}")
    if module.endswith('.py') or os.sep in module:
        spec = importlib.util.spec_from_file_location(
            os.path.splitext(os.path.basename(module))[0], module)
        if spec is None or not os.path.isfile(module):
            raise ValueError(f"no Python file {module!r}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod        # its kernels are found by name
        spec.loader.exec_module(mod)
    else:
        mod = importlib.import_module(module)
    try:
        obj = getattr(mod, name)
    except AttributeError:
        raise ValueError(f"{module!r} has no {name!r}") from None
    return obj() if callable(obj) and not hasattr(obj, 'nstates') else obj


def _export(parser, args):
    from ._export import ExportError, export
    try:
        system = _load(args.target)
        path = export(system, args.out, kind=args.kind, name=args.name,
                      step=args.step, fmi_version=args.fmi_version)
    except (ValueError, TypeError, ImportError, ExportError) as exc:
        print(f"nfblocks fmu export: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("nfblocks fmu export: interrupted; nothing was written",
              file=sys.stderr)
        return 130
    print(path)
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
