"""The compiled-code cache on disk: its folders, the writes into it, the
source files a cache key hashes, and the cache as a whole.

Both compiled backends keep generated modules in the nfblocks cache
(:func:`nfblocks._cache.cache_root`): ``compiled/`` holds the per-loop
modules of ``backend='compiled-inline'`` (:func:`cache_dir`), ``kernels/``
the block kernel entries and the driver of ``backend='compiled'``
(:func:`kernels_dir`), and the compile times of the kernels recorded for
the next estimate (:func:`_estimates`, :func:`_record_time`).  A cache key
hashes the source files of the kernels and of what they reach
(:func:`reachable`, :func:`_source_files`); a module is written only when
its text changed (:func:`_write`).  :func:`cache_info` and
:func:`cache_clear` (exported by :mod:`nfblocks.engine.kernelcode`) report
and empty the cache.
"""

from __future__ import annotations

import inspect
import json
import os


def cache_dir():
    """The folder of the generated modules: ``compiled/`` in the nfblocks
    cache (``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
    ``~/.cache/nfblocks``)."""
    from .._cache import cache_root
    return str(cache_root() / 'compiled')


def kernels_dir():
    """The folder of the entry modules: ``kernels/`` in the nfblocks cache
    (``$NFBLOCKS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nfblocks``, else
    ``~/.cache/nfblocks``)."""
    from .._cache import cache_root
    return str(cache_root() / 'kernels')


def _file_bytes(path):
    try:
        with open(path, 'rb') as fh:
            return fh.read()
    except (TypeError, OSError):
        return b''


def reachable(fns, modules=True):
    """The functions (and, with ``modules``, the modules) of the
    top-level packages of ``fns`` and of nfblocks that ``fns`` reference
    through their globals, followed recursively (numba dispatchers read as
    their Python functions; a module stands for its own functions), each
    once, ``fns`` first."""
    seen = set()
    stack = list(fns)
    tops = {getattr(fn, '__module__', '') .split('.')[0] for fn in fns}
    tops.add('nfblocks')

    def ours(obj):
        mod = getattr(obj, '__module__', None) or getattr(obj, '__name__', '')
        return isinstance(mod, str) and mod.split('.')[0] in tops

    while stack:
        obj = stack.pop()
        obj = getattr(obj, 'py_func', obj)          # a numba dispatcher
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        yield obj
        if inspect.isfunction(obj):
            glb = obj.__globals__
            for name in obj.__code__.co_names:
                ref = getattr(glb.get(name), 'py_func', glb.get(name))
                if (inspect.isfunction(ref) or (
                        modules and inspect.ismodule(ref))) and ours(ref):
                    stack.append(ref)
        elif inspect.ismodule(obj):
            for ref in vars(obj).values():
                ref = getattr(ref, 'py_func', ref)
                if inspect.isfunction(ref) and ours(ref) and \
                        getattr(ref, '__module__', '') == obj.__name__:
                    stack.append(ref)


def _source_files(fns):
    """``{path: bytes}`` of the files of the kernels ``fns`` and of what
    they reach (:func:`reachable`): what the compiled code was made from,
    since numba's cache does not check callees in other files."""
    files = {}
    for obj in reachable(fns):
        try:
            path = inspect.getsourcefile(obj)
        except TypeError:
            path = None
        if path and path not in files:
            files[path] = _file_bytes(path)
    return files


def _write(path, source):
    """Write ``source`` to ``path`` unless it already holds it (keeping its
    time stamp, which numba's cache index checks)."""
    try:
        with open(path, encoding='utf-8') as fh:
            if fh.read() == source:
                return False
    except OSError:
        pass
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(source)
    os.replace(tmp, path)
    return True


_TIMES_FILE = 'compile_times.json'


def _estimates():
    try:
        with open(os.path.join(kernels_dir(), _TIMES_FILE)) as fh:
            data = json.load(fh)
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _record_time(name, seconds):
    folder = kernels_dir()
    path = os.path.join(folder, _TIMES_FILE)
    data = _estimates()
    data[name] = round(float(seconds), 3)
    try:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, 'w') as fh:
            json.dump(data, fh, indent=0, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass


# ---------------------------------------------------------------------------
# The cache folder as a whole
# ---------------------------------------------------------------------------

def _folder_stats(path):
    files = size = 0
    for root, _, names in os.walk(path):
        for name in names:
            try:
                size += os.path.getsize(os.path.join(root, name))
                files += 1
            except OSError:
                pass
    return files, size


def cache_info():
    """What the compiled-code cache holds.

    Returns
    -------
    dict
        ``root`` (the folder), and for ``kernels`` (the block kernel
        entries and the driver, :mod:`nfblocks.engine.kernelcode`) and
        ``compiled`` (the per-loop modules of ``backend='compiled-inline'``):
        ``path``, ``modules`` (generated modules marked good), ``files``
        and ``bytes`` (everything in the folder, numba's machine code
        included); ``kernels`` also lists ``entries``: ``{kernel: compile
        seconds}`` as last recorded.

    Examples
    --------
    >>> import nfblocks.engine.kernelcode as kc
    >>> sorted(kc.cache_info())
    ['compiled', 'kernels', 'root']
    """
    from .._cache import cache_root
    root = cache_root()
    out = {'root': str(root)}
    for key in ('kernels', 'compiled'):
        path = root / key
        files, size = _folder_stats(path)
        try:
            mods = sum(1 for n in os.listdir(path) if n.endswith('.ok'))
        except OSError:
            mods = 0
        out[key] = {'path': str(path), 'modules': mods, 'files': files,
                    'bytes': size}
    out['kernels']['entries'] = _estimates()
    return out


def cache_clear():
    """Empty the compiled-code cache (``kernels/`` and ``compiled/`` of the
    nfblocks cache; built FMUs are left alone); the number of files
    removed.  Code loaded in this process stays loaded."""
    import shutil
    from .._cache import cache_root
    root = cache_root()
    removed = 0
    for key in ('kernels', 'compiled'):
        path = root / key
        removed += _folder_stats(path)[0]
        shutil.rmtree(path, ignore_errors=True)
    return removed
