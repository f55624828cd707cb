"""The numba switch of the kernel modules.

:mod:`nfblocks.models.kernels` and :mod:`nfblocks.models.serial_kernels`
turn each of their module-level functions into a numba dispatcher with
:func:`jit` (a no-op without numba).  The functions stay defined in their
own modules, so numba's on-disk cache of each lives next to its module.
"""

from __future__ import annotations

try:
    import numba as _numba
except ImportError:                         # pragma: no cover - no numba
    _numba = None

#: Whether numba is installed, so that :func:`jit` makes dispatchers.
JITTED = _numba is not None


def jit(fn, inline='never'):
    """Return ``fn`` compiled lazily by numba, or ``fn`` itself without
    numba.

    Parameters
    ----------
    fn : function
        A module-level function of a kernel module.
    inline : {'never', 'always'}, optional
        ``'always'`` inlines the function into its jitted callers at
        numba's IR level (no call and no array reference counting per
        call).

    Returns
    -------
    numba dispatcher or function
        A ``nopython``, ``nogil`` dispatcher cached on disk, whose
        ``py_func`` is ``fn``.
    """
    if _numba is None:                      # pragma: no cover - no numba
        return fn
    return _numba.njit(cache=True, nogil=True, inline=inline)(fn)
