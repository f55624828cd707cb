"""Build of the bundled two-link-arm FMU (``nfblocks_arm2``) from its C source.

The C source and ``modelDescription.xml`` ship as package data in
``nfblocks/fmu/sources/`` (a link to the repository's ``fmus/arm2/``).
The build needs only a C compiler (``$CC``, else
``cc`` or ``gcc``) and the FMI 2.0 headers that fmpy ships in
``fmpy/c-code``.  Built FMUs are cached in the user cache directory
(``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
``~/.cache/nfblocks``), keyed by a hash of the sources, the headers, the
platform and the compiler, so an edit of the sources rebuilds.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .._cache import cache_root

__all__ = ['build_arm_fmu', 'bundled_arm_fmu', 'SOURCES_DIR', 'MODEL_IDENTIFIER',
           'BuildError']

SOURCES_DIR = Path(__file__).resolve().parent / 'sources'
MODEL_IDENTIFIER = 'nfblocks_arm2'
_C_FILES = ('nfblocks_arm2.c',)


class BuildError(RuntimeError):
    """The bundled FMU could not be compiled."""


def _fmi_headers_dir():
    try:
        import fmpy
    except ImportError:
        raise BuildError("fmpy is not installed (it ships the FMI 2.0 headers): "
                         "pip install 'nfblocks[fmu]'") from None
    d = Path(fmpy.__file__).resolve().parent / 'c-code'
    if not (d / 'fmi2Functions.h').is_file():
        raise BuildError(
            f"fmpy's FMI 2.0 headers were not found (expected {d / 'fmi2Functions.h'}); "
            "reinstall fmpy")
    return d


def _compiler():
    cc = os.environ.get('CC')
    if cc:
        return cc.split()
    for name in ('cc', 'gcc', 'clang'):
        path = shutil.which(name)
        if path:
            return [path]
    raise BuildError(
        "no C compiler found: install gcc (or set $CC) to build the bundled FMU")


def _platform():
    try:
        import fmpy
    except ImportError:
        raise BuildError("fmpy is not installed: pip install 'nfblocks[fmu]'") from None
    return fmpy.platform, fmpy.sharedLibraryExtension


def cache_dir():
    """The directory where built FMUs are cached."""
    return cache_root()


def sources_hash():
    """Hash of everything the built FMU depends on (sources, headers, platform, compiler)."""
    h = hashlib.sha256()
    for name in sorted(_C_FILES + ('modelDescription.xml',)):
        h.update(name.encode())
        h.update((SOURCES_DIR / name).read_bytes())
    hdr = _fmi_headers_dir()
    for name in ('fmi2Functions.h', 'fmi2FunctionTypes.h', 'fmi2TypesPlatform.h'):
        h.update((hdr / name).read_bytes())
    plat, ext = _platform()
    h.update(f'{plat}{ext}{sys.platform}'.encode())
    h.update(' '.join(_compiler()).encode())
    return h.hexdigest()[:16]


def _compile(tmp: Path):
    plat, ext = _platform()
    if plat.startswith('win'):
        raise BuildError(
            "building with the system C compiler is supported on Linux and macOS; on "
            "Windows use fmpy.build.build_platform_binary (CMake) on the extracted "
            f"FMU sources in {SOURCES_DIR}")
    libdir = tmp / 'binaries' / plat
    libdir.mkdir(parents=True)
    lib = libdir / (MODEL_IDENTIFIER + ext)
    cmd = _compiler() + ['-std=c99', '-O2', '-fPIC', '-Wall', '-Wextra']
    cmd += ['-dynamiclib'] if sys.platform == 'darwin' else ['-shared']
    cmd += ['-I', str(_fmi_headers_dir()), '-I', str(SOURCES_DIR)]
    cmd += [str(SOURCES_DIR / f) for f in _C_FILES]
    cmd += ['-o', str(lib), '-lm']
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(f"could not run the C compiler {cmd[0]!r}: {exc}") from None
    if proc.returncode != 0:
        raise BuildError(
            f"compiling the bundled FMU failed (exit {proc.returncode}):\n"
            f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return lib, proc.stderr


def build_arm_fmu(out=None):
    """Compile the bundled two-link-arm FMU and write the ``.fmu`` file.

    Parameters
    ----------
    out : str or path-like, optional
        Where to write the FMU.  A directory gets ``nfblocks_arm2.fmu`` inside
        it.  Default: the user cache directory, keyed by the sources' hash
        (what :func:`bundled_arm_fmu` uses).

    Returns
    -------
    pathlib.Path
        The written FMU (zip with ``modelDescription.xml``,
        ``binaries/<platform>/nfblocks_arm2.<so|dylib>`` and ``sources/``).

    Raises
    ------
    BuildError
        No C compiler, missing FMI headers, or the compilation failed.
    """
    if out is None:
        out = cache_dir() / f'{MODEL_IDENTIFIER}-{sources_hash()}.fmu'
    out = Path(out).expanduser()
    if out.is_dir():
        out = out / f'{MODEL_IDENTIFIER}.fmu'
    out.parent.mkdir(parents=True, exist_ok=True)
    from ._fmi import _TEMP_PREFIX, remove_orphans
    remove_orphans()
    with tempfile.TemporaryDirectory(
            prefix=f'{_TEMP_PREFIX}{os.getpid()}-') as tmp:
        tmp = Path(tmp)
        lib, _ = _compile(tmp)
        from .._files import atomic_write
        # a temporary file, renamed to out when complete and removed on any
        # error or Ctrl-C: neither concurrent builders nor an interrupted
        # build ever see a partial FMU
        with atomic_write(out, 'wb') as fh, \
                zipfile.ZipFile(fh, 'w', zipfile.ZIP_DEFLATED) as zf:
            zf.write(SOURCES_DIR / 'modelDescription.xml', 'modelDescription.xml')
            zf.write(lib, f'binaries/{lib.parent.name}/{lib.name}')
            for f in _C_FILES:
                zf.write(SOURCES_DIR / f, f'sources/{f}')
            zf.writestr('documentation/index.html', _DOC)
    return out


def bundled_arm_fmu():
    """Path of the bundled two-link-arm FMU, built on first use and cached.

    The file lives in the user cache directory (see :func:`cache_dir`) under a
    name that contains the hash of the sources; it is rebuilt when the
    sources, the FMI headers, the platform or the compiler change.
    """
    path = cache_dir() / f'{MODEL_IDENTIFIER}-{sources_hash()}.fmu'
    if not path.is_file():
        build_arm_fmu(path)
    return path


_DOC = """<html><body><h1>nfblocks_arm2</h1>
<p>Planar two-link elbow arm of Theodoridis et al. (IJRA 2011), section 6:
tau = M(q) ddq + Vm(q,dq) dq + G(q) + tau_d. States and outputs q1, q2, dq1, dq2;
inputs tau1, tau2, tau_d1, tau_d2; fixed parameters m1, m2, a1, a2, g.</p>
<p>Co-Simulation: fmi2DoStep integrates with fixed-step classical RK4, inputs
held constant over the communication step H, n = ceil(H/h_max) internal steps of
length H/n (parameter h_max, default 1e-3 s). A non-finite input gives fmi2Error,
a non-finite state fmi2Discard.</p>
<p>Model Exchange: no event indicators, no time events,
completedIntegratorStep not needed.</p></body></html>
"""
