"""Low-level FMI 2.0 access shared by the Model Exchange block and the
Co-Simulation master (not public API).

One shared library is loaded once per extracted FMU and process; each
:class:`Instance` is one ``fmi2Component`` with its own memory.  The FMI
functions are called through ctypes with fixed argument types, bypassing
fmpy's per-call logging wrappers, because the Model Exchange block calls them
several times per right-hand-side evaluation.
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import os
import pathlib
import shutil
import tempfile
import threading
import weakref
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p

import numpy as np

__all__ = ['FMUError', 'load', 'Instance', 'STATUS']

STATUS = ('OK', 'Warning', 'Discard', 'Error', 'Fatal', 'Pending')
ME, CS = 0, 1


class FMUError(RuntimeError):
    """An FMI call failed.

    Attributes
    ----------
    function : str   the FMI function
    status : str     'Discard', 'Error' or 'Fatal'
    time : float or None   simulation time of the failure
    messages : list of str   the FMU's last log messages
    """

    def __init__(self, function, status, time=None, messages=(), instance=''):
        self.function = function
        self.status = STATUS[status] if isinstance(status, int) and 0 <= status < 6 else str(status)
        self.time = time
        self.messages = list(messages)
        where = f" at t = {time:.9g}" if time is not None else ""
        who = f" (instance {instance!r})" if instance else ""
        log = ("; FMU log: " + " | ".join(self.messages[-5:])) if self.messages else ""
        super().__init__(f"{function} returned fmi2{self.status}{where}{who}{log}")


# ---------------------------------------------------------------- callbacks
_logs: dict = {}          # instance name -> deque of messages
_counter = itertools.count(1)
_lock = threading.Lock()
_callbacks = None


def require_fmpy():
    try:
        import fmpy  # noqa: F401
    except ImportError:
        raise ImportError(
            "nfblocks.fmu needs fmpy (the FMU runtime): pip install 'nfblocks[fmu]' "
            "or pip install fmpy") from None


def _logger(env, instance_name, status, category, message):
    name = instance_name.decode('utf-8', 'replace') if instance_name else ''
    log = _logs.get(name)
    if log is None:      # not ours: behave like fmpy's default logger
        from fmpy.fmi2 import printLogMessage
        printLogMessage(env, instance_name, status, category, message)
        return
    text = message.decode('utf-8', 'replace') if message else ''
    label = STATUS[status] if 0 <= status < 6 else str(status)
    log.append(f"[{label}] {text}")


def callbacks():
    """The process-wide fmi2CallbackFunctions (logger dispatching by instance name).

    fmpy's native logger proxy (which formats the variadic arguments) keeps
    one Python logger per process, so all instances share one structure and
    messages are routed by their instance name.
    """
    global _callbacks
    with _lock:
        if _callbacks is None:
            require_fmpy()
            from fmpy import calloc, free
            from fmpy.fmi2 import (fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                                   fmi2CallbackAllocateMemoryTYPE,
                                   fmi2CallbackFreeMemoryTYPE)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(_logger)
            # libc's calloc/free passed straight through (no Python thunk);
            # stepFinished stays NULL (asynchronous doStep is not used)
            cb.allocateMemory = ctypes.cast(calloc, fmi2CallbackAllocateMemoryTYPE)
            cb.freeMemory = ctypes.cast(free, fmi2CallbackFreeMemoryTYPE)
            cb.componentEnvironment = None
            try:   # fmpy's native proxy formats the logger's variadic arguments
                from fmpy.logging import addLoggerProxy
                addLoggerProxy(byref(cb))
            except Exception:  # pragma: no cover - the raw format string is logged then
                pass
            _callbacks = cb
    return _callbacks


class EventInfo(ctypes.Structure):
    """fmi2EventInfo."""
    _fields_ = [('newDiscreteStatesNeeded', c_int), ('terminateSimulation', c_int),
                ('nominalsOfContinuousStatesChanged', c_int),
                ('valuesOfContinuousStatesChanged', c_int),
                ('nextEventTimeDefined', c_int), ('nextEventTime', c_double)]


# ------------------------------------------------------------------ library
_P = c_void_p
_SIGS = {
    'fmi2Instantiate': (_P, [c_char_p, c_int, c_char_p, c_char_p, _P, c_int, c_int]),
    'fmi2FreeInstance': (None, [_P]),
    'fmi2SetupExperiment': (c_int, [_P, c_int, c_double, c_double, c_int, c_double]),
    'fmi2EnterInitializationMode': (c_int, [_P]),
    'fmi2ExitInitializationMode': (c_int, [_P]),
    'fmi2Terminate': (c_int, [_P]),
    'fmi2Reset': (c_int, [_P]),
    'fmi2GetReal': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2SetReal': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2GetInteger': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2SetInteger': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2GetBoolean': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2SetBoolean': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2SetString': (c_int, [_P, _P, c_size_t, _P]),
    'fmi2GetFMUstate': (c_int, [_P, _P]),
    'fmi2SetFMUstate': (c_int, [_P, _P]),
    'fmi2FreeFMUstate': (c_int, [_P, _P]),
    # Model Exchange
    'fmi2EnterEventMode': (c_int, [_P]),
    'fmi2NewDiscreteStates': (c_int, [_P, _P]),
    'fmi2EnterContinuousTimeMode': (c_int, [_P]),
    'fmi2CompletedIntegratorStep': (c_int, [_P, c_int, _P, _P]),
    'fmi2SetTime': (c_int, [_P, c_double]),
    'fmi2SetContinuousStates': (c_int, [_P, _P, c_size_t]),
    'fmi2GetDerivatives': (c_int, [_P, _P, c_size_t]),
    'fmi2GetContinuousStates': (c_int, [_P, _P, c_size_t]),
    # Co-Simulation
    'fmi2DoStep': (c_int, [_P, c_double, c_double, c_int]),
}
_ME_ONLY = {'fmi2EnterEventMode', 'fmi2NewDiscreteStates', 'fmi2EnterContinuousTimeMode',
            'fmi2CompletedIntegratorStep', 'fmi2SetTime', 'fmi2SetContinuousStates',
            'fmi2GetDerivatives', 'fmi2GetContinuousStates'}
_OPTIONAL = {'fmi2GetFMUstate', 'fmi2SetFMUstate', 'fmi2FreeFMUstate', 'fmi2Reset'}


class Library:
    """An extracted FMU: its model description and its loaded shared library."""

    def __init__(self, path):
        require_fmpy()
        from fmpy import read_model_description, extract
        import fmpy
        src = pathlib.Path(path)
        if not src.exists():
            raise ValueError(f"fmu: no such file or directory {str(path)!r}")
        if src.is_dir():
            self.unzipdir = src
            self._tmp = None
        else:
            self._tmp = tempfile.mkdtemp(prefix='nfblocks-fmu-')
            extract(str(src), self._tmp)
            self.unzipdir = pathlib.Path(self._tmp)
            weakref.finalize(self, shutil.rmtree, self._tmp, True)
        self.path = str(src)
        md = read_model_description(str(self.unzipdir))
        if md.fmiVersion != '2.0':
            raise ValueError(
                f"fmu: {self.path!r} is an FMI {md.fmiVersion} FMU; nfblocks.fmu supports FMI 2.0")
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        ids = {md.modelExchange.modelIdentifier if md.modelExchange else None,
               md.coSimulation.modelIdentifier if md.coSimulation else None} - {None}
        self.dlls = {}
        for ident in ids:
            lib = self.unzipdir / 'binaries' / fmpy.platform / (ident + fmpy.sharedLibraryExtension)
            if not lib.is_file():
                raise ValueError(
                    f"fmu: {self.path!r} has no binary for this platform ({lib.relative_to(self.unzipdir)}); "
                    "if it ships sources, compile them with fmpy.build.build_platform_binary")
            self.dlls[ident] = ctypes.CDLL(str(lib))
        self.funcs = {}

    def functions(self, kind):
        """The bound FMI functions of interface ``kind`` (ME or CS)."""
        if kind in self.funcs:
            return self.funcs[kind]
        desc = self.md.modelExchange if kind == ME else self.md.coSimulation
        dll = self.dlls[desc.modelIdentifier]
        out = {}
        for fname, (res, args) in _SIGS.items():
            if kind == CS and fname in _ME_ONLY or kind == ME and fname == 'fmi2DoStep':
                continue
            try:
                f = getattr(dll, fname)
            except AttributeError:
                if fname in _OPTIONAL:
                    continue
                raise ValueError(f"fmu: {self.path!r} does not export {fname}") from None
            f.restype, f.argtypes = res, args
            out[fname] = f
        self.funcs[kind] = out
        return out


_libraries: dict = {}


def load(path):
    """The :class:`Library` of an FMU file or extracted directory (cached per file version)."""
    p = os.path.abspath(os.fspath(path))
    try:
        st = os.stat(p)
    except OSError:
        raise ValueError(f"fmu: no such file or directory {os.fspath(path)!r}") from None
    key = (p, st.st_mtime_ns, st.st_size)
    with _lock:
        lib = _libraries.get(key)
        if lib is None:
            lib = _libraries[key] = Library(p)
    return lib


def _vr_array(vrs):
    return (c_uint * max(len(vrs), 1))(*vrs)


def _free_component(free_instance, comp, name, live):
    live[0] = False
    if comp:
        free_instance(comp)
    _logs.pop(name, None)


class Instance:
    """One FMI 2.0 component (Model Exchange or Co-Simulation)."""

    def __init__(self, lib, kind, name):
        self.lib = lib
        self.kind = kind
        self.f = lib.functions(kind)
        with _lock:
            self.name = f"{name}#{next(_counter)}"
        self.log = _logs[self.name] = collections.deque(maxlen=50)
        comp = self.f['fmi2Instantiate'](
            self.name.encode(), kind, lib.md.guid.encode(),
            (lib.unzipdir / 'resources').as_uri().encode(),
            ctypes.addressof(callbacks()), 0, 0)
        if not comp:
            _logs.pop(self.name, None)
            raise FMUError('fmi2Instantiate', 3, messages=self.log, instance=self.name)
        self.c = comp
        self.live = [True]
        self._finalizer = weakref.finalize(self, _free_component, self.f['fmi2FreeInstance'],
                                           comp, self.name, self.live)

    # status handling
    def check(self, fname, status, time=None):
        if status > 1:
            raise FMUError(fname, status, time, self.log, self.name)
        return status

    def call(self, fname, *args, time=None):
        if not self.live[0]:
            raise RuntimeError(f"FMU instance {self.name!r} was freed")
        return self.check(fname, self.f[fname](self.c, *args), time)

    @property
    def alive(self):
        return self._finalizer.alive

    def free(self):
        """Free the component (idempotent)."""
        self._finalizer()

    # typed set/get by variable objects
    def set_values(self, items):
        """Set start values / parameters: iterable of (ModelVariable, value)."""
        for v, value in items:
            vr = _vr_array([v.valueReference])
            if v.type == 'Real':
                buf = (c_double * 1)(float(value))
                self.call('fmi2SetReal', vr, 1, buf)
            elif v.type in ('Integer', 'Enumeration'):
                buf = (c_int * 1)(int(value))
                self.call('fmi2SetInteger', vr, 1, buf)
            elif v.type == 'Boolean':
                buf = (c_int * 1)(1 if value else 0)
                self.call('fmi2SetBoolean', vr, 1, buf)
            elif v.type == 'String':
                buf = (c_char_p * 1)(str(value).encode())
                self.call('fmi2SetString', vr, 1, buf)
            else:
                raise TypeError(f"fmu: cannot set variable {v.name!r} of type {v.type}")

    def get_real(self, vrs):
        n = len(vrs)
        out = np.empty(n)
        if n:
            self.call('fmi2GetReal', _vr_array(vrs), n, out.ctypes.data)
        return out

    def set_real(self, vrs, values):
        n = len(vrs)
        if n:
            vals = np.ascontiguousarray(values, dtype=float)
            self.call('fmi2SetReal', _vr_array(vrs), n, vals.ctypes.data)

    def setup_and_initialize(self, start_time, items):
        self.call('fmi2SetupExperiment', 0, 0.0, float(start_time), 0, 0.0)
        self.set_values(items)
        self.call('fmi2EnterInitializationMode')
        self.call('fmi2ExitInitializationMode')

    def event_iteration(self):
        """fmi2NewDiscreteStates until done (ME); returns the last event info."""
        info = EventInfo()
        for _ in range(1000):
            self.call('fmi2NewDiscreteStates', byref(info))
            if not info.newDiscreteStatesNeeded or info.terminateSimulation:
                return info
        raise FMUError('fmi2NewDiscreteStates', 3, messages=['event iteration did not converge'],
                       instance=self.name)
