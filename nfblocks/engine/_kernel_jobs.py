"""Compiling a batch of kernel entries: how long it will take, the line
said before, and the helper process that compiles a share of it.

:func:`_estimate` is a kernel's compile time as last recorded in the cache
(:func:`nfblocks.engine._codecache._estimates`), else one from the size of
its code; :func:`_status` is the one line on stderr before compiling;
:class:`_Helper` is the process that compiles a share of the kernels into
the disk cache (``python -c`` running
:func:`nfblocks.engine.kernelcode._helper_main`).  Which share, and
whether a helper pays at all, :func:`nfblocks.engine.kernelcode.entries_of`
decides.
"""

from __future__ import annotations

import sys

from ._codecache import kernels_dir, reachable


def _code_size(fn):
    """Lines of source of ``fn`` and of the functions it calls
    (:func:`~nfblocks.engine._codecache.reachable`): what numba will
    type."""
    import inspect
    lines = 0
    for obj in reachable([fn], modules=False):
        try:
            lines += len(inspect.getsourcelines(obj)[0])
        except (OSError, TypeError):
            lines += 20
    return lines


def _estimate(est, fn):
    """Seconds to compile ``fn``: as last recorded, else from the size of
    its code (about 0.4 s plus 0.03 s a line, measured on the bundled
    kernels)."""
    name = _kernel_name(fn)
    if name in est:
        return est[name]
    return 0.4 + 0.03 * _code_size(fn)


def _kernel_name(fn):
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', fn)}"


def _status(todo, seconds, stream=None):
    """The one line before compiling the kernels ``todo`` (``[(block,
    role, kernel, lookup)]``), about ``seconds`` in all."""
    stream = sys.stderr if stream is None else stream
    names = sorted({getattr(fn, '__name__', str(fn)) for _, _, fn, _ in todo})
    blocks = sorted({b.name for b, _, _, _ in todo})
    print(f"nfblocks: compiling {len(todo)} block kernel"
          f"{'s' if len(todo) != 1 else ''} "
          f"({', '.join(names)}) of blocks {', '.join(blocks)}, about "
          f"{seconds:.0f} s; once per kind and install, cached in "
          f"{kernels_dir()}", file=stream, flush=True)


class _Helper:
    """A process that compiles a share of the kernels into the disk
    cache (``python -c`` with the blocks pickled on its stdin: it imports
    nothing of the user's script)."""

    def __init__(self, proc):
        self.proc = proc

    @classmethod
    def start(cls, share):
        """``(helper or None, {(id(block), role)} it compiles)``."""
        if not share:
            return None, set()
        import pickle
        import subprocess
        try:
            payload = pickle.dumps([(b, r) for b, r in share])
        except Exception:                  # a block that does not pickle
            return None, set()
        try:
            proc = subprocess.Popen(
                [sys.executable, '-c',
                 'from nfblocks.engine.kernelcode import _helper_main; '
                 '_helper_main()'],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)
            proc.stdin.write(payload)
            proc.stdin.close()
        except OSError:
            return None, set()
        return cls(proc), {(id(b), r) for b, r in share}

    def wait(self):
        try:
            self.proc.wait()
        except KeyboardInterrupt:
            self.stop()
            raise

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
