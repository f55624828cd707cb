"""The block contract: :class:`Block`.

A :class:`Block` is a :class:`control.NonlinearIOSystem` whose constructor
declares everything a consumer (the engine's backends, linearization,
co-simulation, the catalogue) may use, and nothing else is read:

=================  ==========================================================
declaration        meaning
=================  ==========================================================
``inputs``,        signal names (python-control's); they wire by name in
``outputs``,       :func:`control.interconnect`
``states``
``params``         python-control's params: ``{name: default}``, numbers a
                   user tunes or sweeps (gains, masses, adaptation rates,
                   bounds), given at run time through ``params=`` of
                   :func:`nfblocks.simulate`, :func:`control.interconnect`,
                   :func:`control.input_output_response`, ...  Each value is
                   a float or a float array of fixed shape.
``constants``      construction data the kernels need (structure: sizes,
                   index arrays, switches); fixed for the life of the block
``x0``             initial state
``feedthrough``    which outputs depend directly on which inputs (bool, or a
                   bool array of shape (noutputs, ninputs))
``update``,        the kernels, written **once** over plain arrays:
``output``         ``update(t, x, u, p, dx)`` writes ``dx/dt`` into ``dx``,
                   ``output(t, x, u, p, y)`` writes the outputs into ``y``;
                   ``p`` is a named tuple of the params and constants.  They
                   run in Python and, jitted by numba, in the scheduled and
                   compiled backends, so they must stay in the part of
                   Python and numpy that numba compiles (loops over arrays,
                   ``math`` functions, array arithmetic); module-level
                   functions are cached on disk by numba.  A block class
                   declaring ``compilable = False`` runs them as Python
                   only (see :class:`Block`)
``jacobian``       optional ``jacobian(t, x, u, p) -> (A, B, C, D)``, the
                   analytic linearization with the same ``p``
``jacobian_kind``  how ``jacobian`` gets its numbers: ``'analytic'``
                   (default), ``'directional-derivative'`` (an FMU's own)
                   or ``'central-difference'`` (inside the block); reported
                   by :func:`nfblocks.linearize_along` as ``block_methods``
``breakpoints``,   solver hints: times where the block's functions jump, and
``max_step``       a step bound that resolves its fastest oscillation
``events``         optional :class:`~nfblocks.Events`: state events (zero
                   crossings of indicator functions of ``(t, x, u, p)``),
                   time events, and the update at each (new states, a
                   request to stop); :func:`nfblocks.simulate` locates and
                   applies them
=================  ==========================================================

A static block (no states) passes ``update=None``; ``output=None`` means the
outputs are the states.

Examples
--------
A proportional-derivative controller as a user block, tuned at run time:

>>> import numpy as np, nfblocks as nfb
>>> def pd_output(t, x, u, p, y):
...     n = y.size
...     for i in range(n):
...         y[i] = p.Kp * u[i] + p.Kd * u[n + i]
>>> pd = nfb.Block(None, pd_output, inputs=['e[0]', 'de[0]'],
...                outputs=['tau[0]'], params={'Kp': 100.0, 'Kd': 20.0},
...                feedthrough=True, name='pd')
>>> pd.output(0.0, [], [0.1, -1.0]).tolist()
[-10.0]
>>> pd.output(0.0, [], [0.1, -1.0], params={'Kp': 300.0}).tolist()
[10.0]
"""

from __future__ import annotations

import collections
import inspect
import math
import os
import warnings

import numpy as np
import control as ct

from .._checks import floats, real
from ._events import Events

__all__ = ['Block', 'ParamSpec', 'param']

_JACOBIAN_KINDS = ('analytic', 'directional-derivative', 'central-difference')

try:                                        # numba is a default dependency
    import numba as _numba
except ImportError:                         # pragma: no cover - no numba
    _numba = None


class ParamSpec:
    """How a block turns a run-time value of one of its params into the
    array its kernels read.

    Parameters
    ----------
    default : float or array_like
        The default value (already in the kernel's form).
    convert : callable, optional
        ``convert(value) -> value in the kernel's form``; raises
        ValueError/TypeError naming the param.  Default: a finite float (for
        a scalar default) or a float array of the default's shape (a scalar
        is broadcast).
    doc : str, optional
        One line for the block catalogue (unit, paper equation).
    """

    __slots__ = ('default', 'convert', 'doc')

    def __init__(self, default, convert=None, doc=''):
        self.default = default
        self.convert = convert
        self.doc = doc


def param(default, convert=None, doc=''):
    """Shorthand for :class:`ParamSpec`."""
    return ParamSpec(default, convert, doc)


class DefaultConvert:
    """The default param conversion: a finite float for a scalar default,
    else a float array of the default's shape (a scalar is broadcast);
    bools and strings (numeric ones too, in any entry) are refused.  A
    class, so blocks pickle."""

    __slots__ = ('name', 'shape')

    def __init__(self, name, default):
        self.name, self.shape = name, np.shape(default)

    def __call__(self, value):
        name, shape = self.name, self.shape
        arr = floats(f"param {name!r}", value)
        if not shape:
            if arr.ndim:
                raise ValueError(f"param {name!r} must be a scalar, got "
                                 f"shape {arr.shape}")
            v = float(arr)
            if not math.isfinite(v):
                raise ValueError(f"param {name!r} must be finite, got "
                                 f"{value!r}")
            return v
        if arr.ndim == 0:
            arr = np.full(shape, float(arr))
        if arr.shape != shape:
            raise ValueError(f"param {name!r} must have shape {shape} (or be "
                             f"a scalar), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"param {name!r} must be finite, got {value!r}")
        return np.ascontiguousarray(arr)

    def __getstate__(self):
        return (self.name, self.shape)

    def __setstate__(self, state):
        self.name, self.shape = state


def _freeze(value):
    if isinstance(value, np.ndarray):
        value = np.ascontiguousarray(value)
        value.setflags(write=False)
    return value


def _frozen_copy(value):
    """A read-only copy of an array (as the defaults are, so a kernel sees
    one argument type whether a param is its default or given at run
    time); other values unchanged."""
    if isinstance(value, np.ndarray):
        value = np.array(value, order='C')
        value.setflags(write=False)
    return value


def _check_feedthrough(value, noutputs, ninputs, name):
    shape = (noutputs, ninputs)
    if isinstance(value, (bool, np.bool_)):
        return np.full(shape, bool(value))
    arr = np.asarray(value)
    if arr.dtype.kind not in 'bui' or arr.shape != shape:
        raise ValueError(
            f"feedthrough of block {name!r} must be a bool or a boolean "
            f"array of shape (noutputs, ninputs) = {shape}, got {value!r}")
    return arr.astype(bool)


def _tuple_name(fields):
    """A reversible, identifier-safe class name for a field list."""
    return 'BlockParams_' + '_'.join(f'{len(f)}{f}' for f in fields)


def _fields_of(name):
    body = name[len('BlockParams_'):]
    fields = []
    while body:
        k = 0
        while body[k].isdigit():
            k += 1
        size = int(body[:k])
        fields.append(body[k:k + size])
        body = body[k + size + 1:]
    return tuple(fields)


def _tuple_type(fields):
    """One named-tuple class per field list, importable as
    ``nfblocks.blocks._block.<name>`` in any process (so numba's disk cache,
    which pickles the argument types, finds it again)."""
    name = _tuple_name(fields)
    cls = globals().get(name)
    if cls is None:
        cls = collections.namedtuple(name, tuple(fields), module=__name__)
        globals()[name] = cls
    return cls


def __getattr__(name):
    if name.startswith('BlockParams_'):
        return _tuple_type(_fields_of(name))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _rebuild_tuple(fields, values):
    return _tuple_type(fields)(*values)


class Block(ct.NonlinearIOSystem):
    """A python-control block with a declared contract (module docstring).

    Parameters
    ----------
    update : callable or None
        ``update(t, x, u, p, dx)``: write the state derivative into ``dx``.
        None for a static block.
    output : callable or None
        ``output(t, x, u, p, y)``: write the outputs into ``y``.  None: the
        outputs are the states.
    inputs, outputs, states : list of str or int
        Signal names (python-control's keywords).
    params : dict, optional
        ``{name: default}`` or ``{name: ParamSpec}``; the run-time params.
    constants : dict, optional
        ``{name: value}``: fixed data the kernels read as ``p.name``.
    x0 : array_like, optional
        Initial state (default zero).
    feedthrough : bool or array_like of bool, optional
        Which outputs depend directly on which inputs.  Default True (every
        output on every input: always safe, but a loop then needs the other
        blocks to break every cycle).
    jacobian : callable, optional
        ``jacobian(t, x, u, p) -> (A, B, C, D)``.
    jacobian_kind : {'analytic', 'directional-derivative', 'central-difference'}
        How ``jacobian`` computes (default ``'analytic'``).
    breakpoints : sequence of float, optional
        Times where the block's functions jump.
    max_step : float, optional
        Largest solver step that resolves the block (default inf).
    events : Events, optional
        The block's state and time events and its update at each (see
        :class:`~nfblocks.Events`).
    name : str, optional
        System name.
    doc : dict, optional
        Catalogue entries: ``{'summary': ..., 'equations': ...}``.

    Attributes
    ----------
    compilable : bool
        Class attribute: whether the block's kernels may be compiled by
        numba (True).  A subclass whose kernels call code numba cannot
        compile by design (an FMU through ctypes, any Python object) sets it
        False: its kernels then always run as the Python functions given,
        with no compile attempt (and no probe call at construction); a loop
        with it runs on the scheduled backend under ``backend='auto'``,
        without a :class:`~nfblocks.engine.simulation.BackendNotice`, and
        the compiled backends refuse it, naming the block.

    Notes
    -----
    ``sys.p`` is the named tuple the kernels see for the current params
    (after ``sys._update_params``); :meth:`param_tuple` builds one for any
    params dict.  Blocks pickle when their kernels are module-level
    functions (every bundled block's are).
    """

    compilable = True

    def __init__(self, update, output, *, inputs, outputs, states=None,
                 params=None, constants=None, x0=None, feedthrough=True,
                 jacobian=None, jacobian_kind='analytic', breakpoints=(),
                 max_step=math.inf, events=None, name=None, doc=None):
        for what, fn in (('update', update), ('output', output),
                         ('jacobian', jacobian)):
            if fn is not None and not callable(fn):
                raise TypeError(f"{what} must be callable or None, got "
                                f"{fn!r}")
        if update is None:
            if states not in (None, 0, []):
                raise ValueError("a block with states needs an update "
                                 "kernel (update=None means static)")
            states = None
        elif states is None:
            raise ValueError("a block with an update kernel must declare its "
                             "states")
        specs = {}
        for key, value in (params or {}).items():
            if not isinstance(key, str) or not key.isidentifier():
                raise ValueError(f"param names must be identifiers, got "
                                 f"{key!r}")
            spec = value if isinstance(value, ParamSpec) else ParamSpec(value)
            if spec.convert is None:
                spec = ParamSpec(spec.default,
                                 DefaultConvert(key, spec.default),
                                 spec.doc)
            specs[key] = ParamSpec(_freeze(spec.convert(spec.default)),
                                   spec.convert, spec.doc)
        consts = {}
        for key, value in (constants or {}).items():
            if not isinstance(key, str) or not key.isidentifier():
                raise ValueError(f"constant names must be identifiers, got "
                                 f"{key!r}")
            if key in specs:
                raise ValueError(f"{key!r} is both a param and a constant")
            consts[key] = _freeze(value)
        self._kernel_update = update
        self._kernel_output = output
        self._kernel_jacobian = jacobian
        self._param_specs = specs
        self._constants = consts
        self._fields = tuple(specs) + tuple(consts)
        super().__init__(
            self._updfcn if update is not None else None,
            self._outfcn if output is not None else None,
            inputs=inputs, outputs=outputs, states=states, name=name,
            params={k: s.default for k, s in specs.items()})
        # python-control keeps one label for a name given twice
        for kind, given in (('inputs', inputs), ('outputs', outputs),
                            ('states', states)):
            if len(getattr(self, f'{kind[:-1]}_labels')) != getattr(
                    self, f'n{kind}'):
                names = list(given) if isinstance(given, (list, tuple)) \
                    else [given]
                twice = sorted({s for s in names if names.count(s) > 1})
                raise ValueError(
                    f"block {self.name!r}: {kind} must have distinct names "
                    f"(signals wire by name), got {twice or names} more "
                    f"than once")
        nx = self.nstates
        if x0 is None:
            x0 = np.zeros(nx)
        x0 = floats(f"x0 of block {self.name!r}", x0)
        if x0.ndim > 1:
            raise ValueError(f"x0 of block {self.name!r} must be a vector of "
                             f"{nx} values, got shape {x0.shape}")
        x0 = x0.reshape(-1)
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 of block {self.name!r} must be {nx} finite "
                             f"values, got {x0!r}")
        self.x0 = _freeze(x0)
        self.feedthrough = _check_feedthrough(
            feedthrough if output is not None else False, self.noutputs,
            self.ninputs, self.name)
        bps = tuple(sorted(floats(f"breakpoints of block {self.name!r}",
                                  breakpoints).reshape(-1).tolist()))
        if any(not math.isfinite(b) for b in bps):
            raise ValueError(f"breakpoints of block {self.name!r} must be "
                             f"finite, got {breakpoints!r}")
        self.breakpoints = bps
        self.max_step = real(f"max_step of block {self.name!r}", max_step,
                             positive=True, finite=False)
        if events is not None and not isinstance(events, Events):
            raise TypeError(f"events of block {self.name!r} must be an "
                            f"nfblocks.Events or None, got {events!r}")
        self.events = events
        if jacobian_kind not in _JACOBIAN_KINDS:
            raise ValueError(f"jacobian_kind of block {self.name!r} must be one "
                             f"of {_JACOBIAN_KINDS}, got {jacobian_kind!r}")
        self.jacobian_kind = jacobian_kind
        self.doc = dict(doc or {})
        self._p_key = None
        self.p = self.param_tuple(None)
        self._jit = None
        if type(self).compilable:
            self._check_kernels()

    def _check_kernels(self):
        """The kernels' signatures, and one call of each in Python at t = 0
        with ``x0``, zero inputs and the default params: a kernel that cannot
        take ``(t, x, u, p, out)`` (the Jacobian ``(t, x, u, p)``), that
        indexes past an array or that leaves an entry of its output array
        unwritten is an error here, naming the block and the kernel, not a
        raw error (or a value left over in the buffer) in the run.  Other
        exceptions at the probe point are left to the run to report."""
        kernels = (('update', self._kernel_update, 'dx', self.nstates),
                   ('output', self._kernel_output, 'y', self.noutputs),
                   ('jacobian', self._kernel_jacobian, None, None))
        for kind, fn, out, n in kernels:
            if fn is None:
                continue
            py = getattr(fn, 'py_func', fn)       # a numba dispatcher's
            args = '(t, x, u, p)' if out is None else f'(t, x, u, p, {out})'
            try:
                inspect.signature(py).bind(*range(4 if out is None else 5))
            except TypeError:
                raise TypeError(
                    f"block {self.name!r}: its {kind} kernel must take "
                    f"{args}, got {getattr(py, '__name__', py)}"
                    f"{inspect.signature(py)}") from None
            except ValueError:                     # no signature to read
                continue
            if out is None:
                continue
            x, u = self.x0.copy(), np.zeros(self.ninputs)
            buf = np.full(n, _UNWRITTEN)
            try:
                with np.errstate(all='ignore'), warnings.catch_warnings():
                    warnings.simplefilter('ignore')
                    py(0.0, x, u, self.p, buf)
            except IndexError as exc:
                raise IndexError(
                    f"block {self.name!r}: its {kind} kernel indexes past an "
                    f"array at t = 0 (x has {self.nstates} entries, u "
                    f"{self.ninputs}, {out} {n}): {exc}") from None
            except Exception:                      # noqa: BLE001
                continue
            unset = np.flatnonzero(buf.view(np.uint64) == _UNWRITTEN_BITS)
            if unset.size:
                raise ValueError(
                    f"block {self.name!r}: its {kind} kernel must write "
                    f"every entry of {out} on every call; at t = 0 (x = x0, "
                    f"u = 0) it left {', '.join(f'{out}[{i}]' for i in unset)}"
                    f" unwritten (their value would be whatever the buffer "
                    f"held)")

    # ---------------------------------------------------------- declaration
    @property
    def param_specs(self):
        """``{name: ParamSpec}`` of the run-time params."""
        return dict(self._param_specs)

    @property
    def constants(self):
        """``{name: value}`` of the construction data the kernels read."""
        return dict(self._constants)

    @property
    def kernels(self):
        """``(update, output)`` kernel functions (None where absent)."""
        return self._kernel_update, self._kernel_output

    @property
    def has_jacobian(self):
        """Whether the block has an analytic Jacobian: declared, or trivial
        (a source: no states and no inputs)."""
        return self._kernel_jacobian is not None or (
            self.nstates == 0 and self.ninputs == 0)

    # ---------------------------------------------------------------- params
    def param_values(self, params=None):
        """The params the kernels see: defaults overridden by ``params``
        (unknown names are ignored, as python-control does, since one
        params dict serves every block of a loop); each value converted and
        checked by its :class:`ParamSpec`.

        A name qualified by the block's name, ``'<block>.<param>'``, is
        this block's alone and wins over the plain ``'<param>'`` that every
        block declaring it reads: two blocks of one kind in a loop (two
        arms, two instances of one FMU) take different values so.

        Examples
        --------
        >>> import nfblocks as nfb
        >>> e = nfb.filtered_error(5.0, name='err1')
        >>> float(e.param_values({'Lambda': 2.0, 'err1.Lambda': 3.0})
        ...       ['Lambda'][0, 0])
        3.0
        """
        out = {}
        prefix = f'{self.name}.'
        for key, spec in self._param_specs.items():
            if params is not None and (prefix + key in params
                                       or key in params):
                value = params.get(prefix + key, params.get(key))
                if value is spec.default:
                    out[key] = value
                else:
                    try:
                        out[key] = _frozen_copy(spec.convert(value))
                    except (TypeError, ValueError) as exc:
                        raise type(exc)(f"block {self.name!r}: {exc}") \
                            from None
            else:
                out[key] = spec.default
        return out

    def param_tuple(self, params=None):
        """The named tuple ``p`` the kernels read (params, then constants)."""
        vals = self.param_values(params)
        return _tuple_type(self._fields)(
            *[vals[k] for k in self._param_specs],
            *self._constants.values())

    def _update_params(self, params):
        super()._update_params(params)
        self.p = self.param_tuple(self._current_params)
        self._p_key = self._current_params

    def _tuple_for(self, params):
        if params is self._p_key or params is self._current_params:
            return self.p
        return self.param_tuple(params)

    # ------------------------------------------------------ python-control
    def _jitted(self):
        """numba-compiled (update, output), or the Python kernels when numba
        is missing or cannot compile them, or the class declares
        ``compilable = False`` (then numba is not tried)."""
        if self._jit is None:
            if type(self).compilable:
                self._jit = jit_kernels(self)
            else:
                self._jit = Jitted(self._kernel_update, self._kernel_output,
                                   False, f"its class {type(self).__name__} "
                                   f"declares compilable = False (its kernels "
                                   f"run as Python)")
        return self._jit

    def _updfcn(self, t, x, u, params=None):
        dx = np.empty(self.nstates)
        self._jitted().update(float(t), _vec(x), _vec(u),
                              self._tuple_for(params), dx)
        return dx

    def _outfcn(self, t, x, u, params=None):
        y = np.empty(self.noutputs)
        self._jitted().output(float(t), _vec(x), _vec(u),
                              self._tuple_for(params), y)
        return y

    def jacobian(self, t, x, u, params=None):
        """Analytic ``(A, B, C, D)`` at ``(t, x, u)`` with ``params`` (the
        current params when None).  A source block (no states, no inputs)
        has the trivial one; otherwise NotImplementedError when the block
        declares none (see :attr:`has_jacobian`)."""
        if self._kernel_jacobian is None and self.has_jacobian:
            return (np.zeros((0, 0)), np.zeros((0, 0)),
                    np.zeros((self.noutputs, 0)), np.zeros((self.noutputs, 0)))
        if self._kernel_jacobian is None:
            raise NotImplementedError(f"block {self.name!r} declares no "
                                      f"analytic Jacobian")
        p = self.p if params is None else self.param_tuple(params)
        return self._kernel_jacobian(float(t), _vec(x), _vec(u), p)

    # --------------------------------------------------------------- pickle
    def __getstate__(self):
        state = self.__dict__.copy()
        # what nfblocks.simulate keeps on a block run on its own (its
        # backends, its events' engine) belongs to this object, not a copy
        state.pop('_nfblocks_backends', None)
        state['_jit'] = None
        state['_p_key'] = None
        state['p'] = None
        # python-control stores bound methods (fine) or lambdas for absent
        # functions (not picklable): rebuild those on load
        for key in ('updfcn', 'outfcn'):
            if getattr(state.get(key), '__self__', None) is not self:
                state[key] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        zero = _zero_fcn
        if self.updfcn is None:
            self.updfcn = zero
        if self.outfcn is None and self.noutputs == 0:
            self.outfcn = zero
        self.p = self.param_tuple(self._current_params)

    def __copy__(self):
        new = object.__new__(type(self))
        new.__setstate__(self.__getstate__())
        return new

    def __str__(self):
        text = super().__str__()
        if self._constants:
            text += f"\nConstants: {list(self._constants)}"
        return text


#: A NaN whose payload no arithmetic produces: entries of a kernel's
#: output array still holding it after a call were not written.
_UNWRITTEN_BITS = np.uint64(0x7ff4_0bad_0bad_0bad)
_UNWRITTEN = _UNWRITTEN_BITS.view(np.float64)


def _zero_fcn(t, x, u, params=None):
    return np.zeros(0)


def _vec(a):
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1:
        return a
    return np.ascontiguousarray(a, dtype=float).reshape(-1)


# ---------------------------------------------------------------------------
# numba
# ---------------------------------------------------------------------------

class Jitted:
    """A block's kernels as numba dispatchers (or Python where not jitted).

    Attributes
    ----------
    update, output : callable or None
    compiled : bool
        True when numba compiles both kernels.
    reason : str
        Why not, when ``compiled`` is False.
    """

    __slots__ = ('update', 'output', 'compiled', 'reason', 'update_entry',
                 'output_entry')

    def __init__(self, update, output, compiled, reason='',
                 entries=(None, None)):
        self.update, self.output = update, output
        self.compiled, self.reason = compiled, reason
        # the compiled entry points for (float, C arrays, p, C array): a
        # call from Python without numba's type dispatch (about 3x less
        # overhead); the scheduled backend passes exactly those types
        self.update_entry = entries[0] or update
        self.output_entry = entries[1] or output


_JIT_CACHE = {}


def _njit(fn):
    """One dispatcher per kernel function (cached on disk for module-level
    functions).  Called from Python (the scheduled backend) it runs its own
    compiled code; called from jitted code (the compiled backend's
    generated module) numba inlines it at its IR level, so the whole loop
    is optimised as one function (constant sizes folded, no per-call
    argument passing or reference counting)."""
    disp = _JIT_CACHE.get(fn)
    if disp is None:
        disp = _numba.njit(cache=_cacheable(fn), nogil=True,
                           inline='always')(fn)
        _JIT_CACHE[fn] = disp
    return disp


def _cacheable(fn):
    """Whether numba can cache ``fn`` on disk: a module-level function of a
    real source file, or of an IPython cell (numba has a locator for
    those); not a closure, nor code run by ``exec`` or ``python -c``."""
    if '<locals>' in getattr(fn, '__qualname__', '<locals>'):
        return False
    try:
        path = inspect.getsourcefile(fn) or inspect.getfile(fn)
    except TypeError:
        return False
    return os.path.isfile(path) or 'ipykernel' in path or \
        path.startswith('<ipython-input')


def probe(block):
    """The point ``(t, x, u)`` at which a block's compiled kernels are
    checked against its Python kernels before they are used."""
    rng = np.random.default_rng(0)
    return (0.1, rng.standard_normal(block.nstates) * 0.1,
            rng.standard_normal(block.ninputs) * 0.1)


def kernels_agree(a, b):
    """Whether a compiled kernel's result ``b`` is the Python kernel's
    ``a`` (to 1e-9 relative, NaN where NaN)."""
    return np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True)


def jit_kernels(block):
    """Compile a block's kernels with numba and check them against the
    Python kernels once; :class:`Jitted` (``compiled=False`` and the reason
    when numba is missing or refuses them)."""
    upd, out = block.kernels
    if _numba is None:
        return Jitted(upd, out, False, 'numba is not installed')
    try:
        ju = _njit(upd) if upd is not None else None
        jo = _njit(out) if out is not None else None
        t, x, u = probe(block)
        p = block.p
        for fn, jfn, size in ((upd, ju, block.nstates),
                              (out, jo, block.noutputs)):
            if fn is None:
                continue
            a, b = np.empty(size), np.empty(size)
            fn(t, x, u, p, a)
            jfn(t, x, u, p, b)
            if not kernels_agree(a, b):
                return Jitted(upd, out, False,
                              'its numba-compiled kernel disagrees with '
                              'the Python one')
    except Exception as exc:   # numba's typing errors have many classes
        first = str(exc).strip().splitlines()
        return Jitted(upd, out, False,
                      f"numba cannot compile its kernels "
                      f"({type(exc).__name__}: {first[0] if first else ''})")
    return Jitted(ju, jo, True, entries=(_entry(ju, x, u, p),
                                         _entry(jo, x, u, p)))


def _entry(disp, x, u, p):
    """The entry point of ``disp`` for arguments typed as (float, x, u, p,
    out): writable C-contiguous float64 vectors and ``p``."""
    if disp is None:
        return None
    try:
        sig = tuple(disp.typeof_pyval(a) for a in (0.1, x, u, p, x))
        return disp.overloads[sig].entry_point
    except (KeyError, AttributeError, TypeError):
        return None


def is_block(sys):
    """Whether ``sys`` is a :class:`Block`."""
    return isinstance(sys, Block)


def leaves(sys):
    """The leaf systems of ``sys`` (through nested interconnects), in state
    order."""
    inner = getattr(sys, 'system', None)       # the scheduled wrapper
    if isinstance(inner, ct.InputOutputSystem) and inner is not sys:
        yield from leaves(inner)
    elif isinstance(sys, ct.InterconnectedSystem):
        for s in sys.syslist:
            yield from leaves(s)
    else:
        yield sys


def initial_state(sys):
    """The initial state of ``sys`` from its blocks' declared ``x0`` (zero
    for leaves that are not :class:`Block`)."""
    parts = [leaf.x0 if isinstance(leaf, Block) else np.zeros(leaf.nstates)
             for leaf in leaves(sys)]
    x0 = np.concatenate(parts) if parts else np.zeros(0)
    if x0.size != sys.nstates:          # not a plain interconnect of leaves
        return np.zeros(sys.nstates)
    return x0
