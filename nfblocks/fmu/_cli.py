"""``nfblocks fmu build [--out PATH]``."""

from __future__ import annotations

import argparse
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
    args = parser.parse_args(argv)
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


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
