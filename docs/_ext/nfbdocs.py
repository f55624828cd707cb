"""Sphinx helpers of the nfblocks documentation (used by ``docs/conf.py``).

* :func:`api_tables` -- the public names of each module of the API
  reference, each under the one name it is documented by;
* :func:`sync_examples` -- the gallery's copy of ``examples/*.py``;
* :func:`reset_argv` -- the command line each example runs with in the
  gallery (a short horizon, an output folder in the build tree);
* the ``command-help`` directive -- the ``--help`` text of an ``nfblocks``
  subcommand, taken from the command line parser itself.
"""

from __future__ import annotations

import contextlib
import filecmp
import importlib
import inspect
import io
import os
import shutil
import types
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive

# ---------------------------------------------------------------------------
# API reference
# ---------------------------------------------------------------------------

def _api_modules(path=Path(__file__).resolve().parents[1] / 'api.rst'):
    """The modules docs/api.rst lists under its autosummary, in its order:
    the one list of the API reference's modules."""
    out, inside = [], False
    for line in path.read_text(encoding='utf-8').splitlines():
        if line.startswith('.. autosummary::'):
            inside = True
        elif inside and line.strip() and not line.strip().startswith(':'):
            if not line.startswith('   '):
                break
            out.append(line.strip())
    return tuple(out)


#: The modules of the API reference, in the order their names are claimed:
#: an object exported by several of them is documented once, under the
#: first (the top level first), and the others link to that page.
API_MODULES = _api_modules()

#: The sections of a module page: (key, title).
SECTIONS = (('functions', 'Functions'), ('classes', 'Classes'),
            ('exceptions', 'Exceptions and warnings'), ('data', 'Data'))


def public_names(module):
    """The public names of ``module``: its ``__all__``, else every name not
    starting with an underscore that is not a module."""
    names = getattr(module, '__all__', None)
    if names is not None:
        return list(names)
    return sorted((n for n, v in vars(module).items()
                   if not n.startswith('_')
                   and not isinstance(v, types.ModuleType)), key=str.lower)


def _kind(obj):
    if inspect.isclass(obj):
        return 'exceptions' if issubclass(obj, BaseException) else 'classes'
    if callable(obj):
        return 'functions'
    return 'data'


def api_tables(modules=API_MODULES):
    """``{module: {section: [documented name, ...]}}`` for the module pages.

    A function or class exported by several modules is documented under the
    first of ``modules`` that exports it (``nfblocks.linearize_along``, not
    ``nfblocks.analysis.linearize_along``); the later modules list it under
    that name, so it has one page and one index entry.  Data is documented
    where it is listed.
    """
    claimed = {}
    tables = {}
    for modname in modules:
        module = importlib.import_module(modname)
        table = {key: [] for key, _ in SECTIONS}
        for name in public_names(module):
            try:
                obj = getattr(module, name)
            except AttributeError:
                raise AttributeError(
                    f"{modname}.__all__ lists {name!r}, which the module does "
                    f"not define") from None
            if isinstance(obj, types.ModuleType):
                continue
            kind = _kind(obj)
            full = f'{modname}.{name}'
            if kind != 'data':
                full = claimed.setdefault(id(obj), full)
            table[kind].append(full)
        tables[modname] = table
    return tables


# ---------------------------------------------------------------------------
# Gallery
# ---------------------------------------------------------------------------

#: The header of the gallery page (sphinx-gallery's GALLERY_HEADER.rst).
GALLERY_HEADER = """\
Examples
========

The scripts of the repository's ``examples/`` folder, run when these pages
were built.  Each takes ``--out DIR`` for the files it writes (default: the
current folder).  Here they ran with a short horizon and, where they
simulate, on the scheduled backend (so that building these pages compiles
no loop): their numbers are those of the short runs, not of the defaults
the scripts' docstrings describe.  ``python examples/<name>.py --help``
lists a script's options.
"""


def sync_examples(src, dst):
    """Make ``dst`` hold the gallery header and a copy of every
    ``src/*.py`` (files that did not change are left as they are, so the
    gallery reruns only changed examples; copies of removed examples are
    deleted).  Returns the example file names."""
    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    names = sorted(p.name for p in src.glob('*.py'))
    for name in names:
        if not (dst / name).exists() or not filecmp.cmp(
                src / name, dst / name, shallow=False):
            shutil.copyfile(src / name, dst / name)
    for old in dst.glob('*.py'):
        if old.name not in names:
            old.unlink()
    header = dst / 'GALLERY_HEADER.rst'
    if not header.exists() or header.read_text(encoding='utf-8') != GALLERY_HEADER:
        header.write_text(GALLERY_HEADER, encoding='utf-8')
    return names


#: Extra arguments of each example in the gallery: short horizons, and the
#: scheduled backend for the examples that simulate, so that a build on a
#: machine whose cache holds no compiled loop compiles none (each loop shape
#: takes 10-30 s to compile; the scheduled backend runs the same kernels).
EXAMPLE_ARGS = {
    'export_controller.py': ['--T', '2'],
    'fmu_scenario1.py': ['--T', '2', '--backend', 'scheduled'],
    'linearize_scenario1.py': ['--horizon', '6', '--points', '40',
                               '--backend', 'scheduled'],
    'operating_point_bode.py': [],
    'own_blocks.py': ['--T', '2', '--backends', 'scheduled'],
    'robots_nfn.py': ['--robot', 'ur5', '--T', '2', '--backend', 'scheduled'],
    'three_link_nfn.py': ['--T', '6', '--backend', 'scheduled'],
    'tvlqr.py': ['--horizon', '2'],
}

#: The build's output folder, set by ``conf.py`` when the builder starts.
OUTDIR = None


def example_argv(name, outdir, cwd=None):
    """The arguments example ``name`` runs with in the gallery: its entry
    of :data:`EXAMPLE_ARGS` (none for an example not listed) and
    ``--out outdir/_examples_output/<name without .py>`` (relative to
    ``cwd`` when given, so that the paths the example prints are short)."""
    out = Path(outdir) / '_examples_output' / Path(name).stem
    if cwd is not None:
        try:
            out = Path(os.path.relpath(out, cwd))
        except ValueError:             # another drive (Windows): keep it
            pass
    return ['--out', str(out)] + list(EXAMPLE_ARGS.get(name, []))


def reset_argv(gallery_conf, script_vars):
    """sphinx-gallery's ``reset_argv``: :func:`example_argv` of the running
    example, in the output folder of the build (sphinx-gallery runs an
    example in its own folder)."""
    if OUTDIR is None:
        raise RuntimeError('nfbdocs.OUTDIR is not set: conf.py sets it when '
                           'the builder starts')
    src = Path(script_vars['src_file'])
    return example_argv(src.name, OUTDIR, cwd=src.parent)


def fmu_example_skip_reason():
    """Why the FMU example cannot run here ('' when it can): it needs fmpy
    and a C compiler to build the bundled FMU."""
    try:
        from nfblocks.fmu import bundled_arm_fmu
        bundled_arm_fmu()
    except Exception as exc:           # ImportError, BuildError, OSError
        return f'{type(exc).__name__}: {exc}'
    return ''


def robots_example_skip_reason():
    """Why the robots example cannot run here ('' when it can): it needs
    Pinocchio and example-robot-data (the ``robots`` extra)."""
    try:
        import pinocchio  # noqa: F401
        import example_robot_data
        example_robot_data.load
    except (ImportError, AttributeError) as exc:
        return f'{type(exc).__name__}: {exc}'
    return ''


# ---------------------------------------------------------------------------
# The command line's help
# ---------------------------------------------------------------------------

def command_help(args, width=79):
    """The text ``nfblocks <args> --help`` prints, from
    :func:`nfblocks.cli.main` in this process."""
    from nfblocks.cli import main
    buf = io.StringIO()
    old = os.environ.get('COLUMNS')
    os.environ['COLUMNS'] = str(width)
    try:
        with contextlib.redirect_stdout(buf):
            try:
                main(list(args) + ['--help'])
            except SystemExit:
                pass
    finally:
        if old is None:
            del os.environ['COLUMNS']
        else:
            os.environ['COLUMNS'] = old
    text = buf.getvalue()
    if not text.startswith('usage:'):
        raise ValueError(f"'nfblocks {' '.join(args)} --help' printed no "
                         f"usage: {text[:200]!r}")
    return text


class CommandHelp(Directive):
    """``.. command-help:: paper`` -- the literal output of
    ``nfblocks paper --help``."""

    required_arguments = 1
    final_argument_whitespace = True

    def run(self):
        text = command_help(self.arguments[0].split())
        return [nodes.literal_block(text, text, language='text')]


def setup(app):
    app.add_directive('command-help', CommandHelp)
    return {'parallel_read_safe': True, 'parallel_write_safe': True}
