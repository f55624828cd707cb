"""What a kernel entry is made of: where each field of a block lives,
and the source of the entry module.

:class:`Fields` reads the kind of each param and constant of a block (the
table of :mod:`nfblocks.engine.kernelcode`): a float or an integer read
from the plan's data, a float or integer array viewed in it, or a value
written into the entry's source; it writes the expressions the entry
builds the kernel's named tuple with, and packs a block's descriptor into
:class:`Data`, a plan's float and integer data while it is laid out.
:func:`_source` is the entry module's template.  Compiling, caching and
checking the entries is :mod:`nfblocks.engine.kernelcode`'s (which exports
:class:`Fields`, :class:`Data` and :class:`KernelError`).
"""

from __future__ import annotations

import math

import numpy as np


class KernelError(Exception):
    """A kernel cannot be compiled into an entry (the message says why)."""


# ---------------------------------------------------------------------------
# Fields: where each param and constant of a block lives
# ---------------------------------------------------------------------------

_FLOAT, _FARRAY, _INT, _BOOL, _IARRAY, _BAKED = 'f', 'F', 'i', 'b', 'I', 'c'


def _kind(value, where):
    """``(kind, ndim)`` of one field value (see the module docstring)."""
    if isinstance(value, (bool, np.bool_)):
        return _BOOL, 0
    if isinstance(value, (int, np.integer)):
        return _INT, 0
    if isinstance(value, (float, np.floating)):
        return _FLOAT, 0
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _kind(value.item(), where)
        if value.dtype == np.float64:
            return _FARRAY, value.ndim
        if value.dtype.kind in 'iu' and value.dtype.itemsize <= 8 and (
                value.dtype.kind == 'i' or value.dtype.itemsize < 8):
            return _IARRAY, value.ndim
        if value.dtype.kind in 'biuf':
            return _BAKED, value.ndim
        raise KernelError(f"{where} is an array of dtype {value.dtype}")
    _literal(value, where)                 # raises for what cannot be baked
    return _BAKED, 0


def _literal(value, where):
    """Source of a constant value written into an entry."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, str, int)):
        return repr(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else \
            f"float({repr(value)!r})"
    if isinstance(value, tuple):
        inner = ', '.join(_literal(v, where) for v in value)
        return f"({inner},)" if value else '()'
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        dt = arr.dtype.newbyteorder('<').str
        arr = arr.astype(dt)
        return (f"_const_array({arr.tobytes().hex()!r}, {dt!r}, "
                f"{tuple(arr.shape)!r})")
    raise KernelError(f"{where} is a {type(value).__name__}, which compiled "
                      f"code cannot hold")


class Fields:
    """The layout of one block's kernel tuple ``p``: each field's kind
    (module docstring), and the values written into the entry.

    Parameters
    ----------
    block : nfblocks.Block

    Attributes
    ----------
    names : tuple of str
        The fields (params, then constants).
    kinds : tuple of (str, int)
        ``(kind, ndim)`` per field.
    baked : dict
        ``{name: source}`` of the values written into the entry.
    signature : tuple
        What an entry is compiled for (with the kernel).
    """

    def __init__(self, block):
        self.names = tuple(block._fields)
        p = block.p
        kinds, baked = [], {}
        for name in self.names:
            value = getattr(p, name)
            where = f"field {name!r} of block {block.name!r}"
            kind = _kind(value, where)
            if kind[0] == _BAKED:
                baked[name] = _literal(value, where)
            kinds.append(kind)
        self.kinds = tuple(kinds)
        self.baked = baked
        self.signature = (self.names, self.kinds,
                          tuple(sorted(baked.items())))

    def expressions(self):
        """The source of each field's value in the entry (``d`` the
        descriptor offset, the field descriptors after the three sizes)."""
        out, k = [], 3
        for name, (kind, ndim) in zip(self.names, self.kinds):
            if kind == _BAKED:
                out.append(f"B_{name}")
                continue
            if kind == _FLOAT:
                out.append(f"ap[ip[d + {k}]]")
                k += 1
            elif kind == _INT:
                out.append(f"ip[d + {k}]")
                k += 1
            elif kind == _BOOL:
                out.append(f"ip[d + {k}] != 0")
                k += 1
            else:
                base = 'ap' if kind == _FARRAY else 'ip'
                shape = ', '.join(f"ip[d + {k + 1 + j}]" for j in range(ndim))
                out.append(f"_pview({base}, ip[d + {k}], ({shape},))")
                k += 1 + ndim
        return out

    def pack(self, values, data):
        """Append the block's field descriptors to ``data`` (a
        :class:`Data`): floats (params and float constants) to its float
        area, integers and integer arrays to its integer area."""
        for name, (kind, ndim) in zip(self.names, self.kinds):
            v = values[name]
            if kind == _BAKED:
                continue
            if kind == _FLOAT:
                data.ints.append(data.float_slot(float(v)))
            elif kind == _INT:
                data.ints.append(int(v))
            elif kind == _BOOL:
                data.ints.append(1 if v else 0)
            elif kind == _FARRAY:
                arr = np.asarray(v, dtype=float)
                data.ints.append(data.float_slot(arr.reshape(-1)))
                data.ints.extend(int(s) for s in arr.shape)
            else:
                arr = np.asarray(v)
                data.int_array(arr)
                data.ints.extend(int(s) for s in arr.shape)


class Data:
    """The float and integer data of a plan while it is laid out.

    Parameters
    ----------
    fbase : int
        Where the float area starts in the final ``a``.
    """

    def __init__(self, fbase=0):
        self.fbase = fbase
        self.floats = []                   # chunks (float or 1-D array)
        self.nfloat = 0
        self.ints = []
        self._arrays = []                  # (index in ints, int64 array)

    def float_slot(self, value):
        """Append a float or a 1-D float array; its offset in ``a``."""
        off = self.fbase + self.nfloat
        self.floats.append(value)
        self.nfloat += 1 if np.ndim(value) == 0 else np.size(value)
        return off

    def int_array(self, arr):
        """Append a reference to an integer array (laid out after the
        descriptors by :meth:`finish`)."""
        self._arrays.append((len(self.ints),
                             np.asarray(arr).astype(np.int64).reshape(-1)))
        self.ints.append(-1)

    def descriptor(self, block, fields, values):
        """Append the descriptor of ``block`` (``nx, ni, no`` then its
        fields); its offset in ``I``."""
        d = len(self.ints)
        self.ints.extend((block.nstates, block.ninputs, block.noutputs))
        fields.pack(values, self)
        return d

    def float_array(self):
        """The float area as one array."""
        out = np.empty(self.nfloat)
        k = 0
        for chunk in self.floats:
            if np.ndim(chunk) == 0:
                out[k] = chunk
                k += 1
            else:
                out[k:k + chunk.size] = chunk
                k += chunk.size
        return out

    def finish(self):
        """The integer data ``I`` (int64): the integers, then the integer
        arrays, the references patched."""
        ints = list(self.ints)
        pos = len(ints)
        for idx, arr in self._arrays:
            ints[idx] = pos
            pos += arr.size
        parts = [np.array(ints, dtype=np.int64)] + [a for _, a in
                                                    self._arrays]
        return np.concatenate(parts) if len(parts) > 1 else parts[0]


# ---------------------------------------------------------------------------
# The entry module
# ---------------------------------------------------------------------------

def _source(fields, role):
    """The entry module's source (``K`` the kernel, injected)."""
    exprs = fields.expressions()
    ptuple = f"_P({', '.join(exprs)}{',' if len(exprs) == 1 else ''})"
    baked = [f"B_{name} = {src}" for name, src in fields.baked.items()]
    return '\n'.join([
        '"""Generated by nfblocks.engine.kernelcode (do not edit)."""',
        "import numba as _numba",
        "from numba import carray as _carray",
        "from nfblocks.engine.kernelcode import ENTRY_SIG as _SIG, "
        "pview as _pview",
        "from nfblocks.engine.compiled import _const_array",
        "from nfblocks.blocks._block import _tuple_type",
        "",
        "K = _INJECTED_K           # the kernel, set before this module runs",
        "CACHE = _INJECTED_CACHE   # numba's disk cache, set likewise",
        f"_P = _tuple_type({fields.names!r})",
        *baked,
        "_K = _numba.njit(nogil=True, cache=False)(K)",
        "",
        "",
        "@_numba.cfunc(_SIG, cache=CACHE)",
        "def entry(t, xp, up, yp, ap, ip, d):",
        "    x = _carray(xp, (ip[d],))",
        "    u = _carray(up, (ip[d + 1],))",
        f"    y = _carray(yp, (ip[d + {0 if role == 'update' else 2}],))",
        f"    p = {ptuple}",
        "    try:",
        "        _K(t, x, u, p, y)",
        "    except Exception:",
        "        return 1",
        "    return 0",
        "",
    ])
