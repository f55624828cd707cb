"""Low-level FMI 2.0 and 3.0 access shared by the Model Exchange block and
the Co-Simulation master (not public API).

An FMU file is extracted once into a private temporary folder (after checking
that no archive member points outside it) and its shared library is loaded
once per process while something uses it: :func:`load` hands out a
:class:`Library` with one use taken, every :class:`Instance` takes one more,
and when the last use is released the library is unloaded and the folder
removed.  Each :class:`Instance` is one ``fmi2Component`` with its own
memory.  The FMI functions are called through ctypes with fixed argument
types, bypassing fmpy's per-call logging wrappers, because the Model Exchange
block calls them several times per right-hand-side evaluation.

An FMI 3.0 FMU goes through the same surface: its model description is
rewritten in the FMI 2.0 vocabulary at load time and its ``fmi3*``
functions are handed out under their FMI 2.0 names, with the FMI 2.0
signatures and status codes (see :mod:`._fmi3`), so the users of this
module see an FMI 2.0 FMU either way.

The error classes, status codes and ``EventInfo`` are defined in
:mod:`._fmi_common` (shared with :mod:`._fmi3`) and re-exported here.
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import os
import pathlib
import re
import shutil
import tempfile
import threading
import weakref
import zipfile
import zlib
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p

import numpy as np

from .._process import alive
from ._fmi3 import functions3, normalize
from ._fmi_common import (CS, ME, STATUS, FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED,
                          EventInfo, FMUCallError, FMUError, FMULoadError, FMUTerminated,
                          FMUValueError, _logger, _logs)

__all__ = ['FMUError', 'FMULoadError', 'FMUValueError', 'FMUCallError', 'FMUTerminated',
           'load', 'Instance', 'STATUS']

_OK = (0, 1)          # fmi2OK, fmi2Warning: the call did its work


# ---------------------------------------------------------------- callbacks
_counter = itertools.count(1)
_lock = threading.RLock()   # re-entrant: a finalizer may release a library under it
_callbacks = None


def require_fmpy():
    try:
        import fmpy  # noqa: F401
    except ImportError:
        raise ImportError(
            "nfblocks.fmu needs fmpy (the FMU runtime): pip install 'nfblocks[fmu]' "
            "or pip install fmpy") from None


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
    'fmi2GetDirectionalDerivative': (c_int, [_P, _P, c_size_t, _P, c_size_t, _P, _P]),
    # Model Exchange
    'fmi2EnterEventMode': (c_int, [_P]),
    'fmi2NewDiscreteStates': (c_int, [_P, _P]),
    'fmi2EnterContinuousTimeMode': (c_int, [_P]),
    'fmi2CompletedIntegratorStep': (c_int, [_P, c_int, _P, _P]),
    'fmi2SetTime': (c_int, [_P, c_double]),
    'fmi2SetContinuousStates': (c_int, [_P, _P, c_size_t]),
    'fmi2GetDerivatives': (c_int, [_P, _P, c_size_t]),
    'fmi2GetContinuousStates': (c_int, [_P, _P, c_size_t]),
    'fmi2GetEventIndicators': (c_int, [_P, _P, c_size_t]),
    # Co-Simulation
    'fmi2DoStep': (c_int, [_P, c_double, c_double, c_int]),
    'fmi2GetBooleanStatus': (c_int, [_P, c_int, _P]),
    'fmi2GetRealStatus': (c_int, [_P, c_int, _P]),
}
_ME_ONLY = {'fmi2EnterEventMode', 'fmi2NewDiscreteStates', 'fmi2EnterContinuousTimeMode',
            'fmi2CompletedIntegratorStep', 'fmi2SetTime', 'fmi2SetContinuousStates',
            'fmi2GetDerivatives', 'fmi2GetContinuousStates', 'fmi2GetEventIndicators'}
_CS_ONLY = {'fmi2DoStep', 'fmi2GetBooleanStatus', 'fmi2GetRealStatus'}
_OPTIONAL = {'fmi2GetFMUstate', 'fmi2SetFMUstate', 'fmi2FreeFMUstate', 'fmi2Reset',
             'fmi2GetBooleanStatus', 'fmi2GetRealStatus', 'fmi2GetDirectionalDerivative'}
#: the FMI versions read (an FMI 3.0 FMU is adapted, see _fmi3)
VERSIONS = ('2.0', '3.0')

_DRIVE = re.compile(r'^[A-Za-z]:')


def _member_target(root, name, path):
    """The extraction target of archive member ``name`` under ``root``
    (a resolved folder), or FMULoadError when it would land elsewhere."""
    outside = FMULoadError(
        path, f"contains the archive member {name!r}, which points outside the folder it "
        "is extracted to (an absolute path or a '..' component); refusing to extract it")
    if '\\' in name or '\0' in name:
        raise FMULoadError(
            path, f"contains the archive member {name!r} with a backslash or NUL in its name "
            "(zip member names use forward slashes); refusing to extract it")
    if name.startswith('/') or _DRIVE.match(name) or '..' in name.split('/'):
        raise outside
    target = os.path.realpath(os.path.join(root, *[p for p in name.split('/') if p]))
    if target != root and not target.startswith(root + os.sep):
        raise outside
    return target


def _extract(path, dest):
    """Extract the zip file ``path`` into the folder ``dest``, member by
    member, refusing members outside ``dest`` (FMULoadError naming ``path``)."""
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise FMULoadError(
            path, "is not an FMU: it is not a zip archive (an FMU is a zip file with "
            "modelDescription.xml at its top level)") from None
    except OSError as exc:
        raise FMULoadError(path, f"cannot be read ({exc.strerror or exc})") from None
    with zf:
        infos = zf.infolist()
        names = [i.filename for i in infos]
        if 'modelDescription.xml' not in names:
            nested = [n for n in names if n.endswith('/modelDescription.xml')]
            hint = (f" (it has {nested[0]!r}: zip the contents of that folder, not the "
                    "folder)") if nested else ""
            raise FMULoadError(
                path, f"is not an FMU: the zip archive has no modelDescription.xml at its "
                f"top level{hint}")
        root = os.path.realpath(dest)
        targets = [_member_target(root, n, path) for n in names]
        try:
            for info, target in zip(infos, targets):
                if info.is_dir() or target == root:
                    os.makedirs(target, exist_ok=True)
                    continue
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with zf.open(info) as src, open(target, 'wb') as out:
                    shutil.copyfileobj(src, out)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError,
                RuntimeError) as exc:
            raise FMULoadError(
                path, f"is a damaged or unsupported zip archive ({type(exc).__name__}: "
                f"{exc})") from None
        except OSError as exc:
            raise FMULoadError(
                path, f"could not be extracted to {dest!r} ({exc.strerror or exc})") from None


def _read_model_description(path, folder):
    from fmpy import read_model_description
    try:
        from lxml.etree import XMLSyntaxError
    except ImportError:      # pragma: no cover - fmpy depends on lxml
        XMLSyntaxError = SyntaxError
    try:
        return read_model_description(str(folder))
    except XMLSyntaxError as exc:
        raise FMULoadError(path, f"has a modelDescription.xml that is not well-formed XML "
                           f"({exc})") from None
    except Exception as exc:     # fmpy's ValidationError and whatever a bad file raises
        detail = exc.problems if hasattr(exc, 'problems') else [str(exc)]
        detail = '; '.join(str(d) for d in list(detail)[:3]) or type(exc).__name__
        raise FMULoadError(path, f"has an invalid modelDescription.xml ({detail})") from None


def _dlclose(dll):
    """Unload a shared library loaded by ctypes (ctypes never does)."""
    try:
        import _ctypes
        if os.name == 'nt':    # pragma: no cover - Windows
            _ctypes.FreeLibrary(dll._handle)
        else:
            _ctypes.dlclose(dll._handle)
    except Exception:          # pragma: no cover - leave it loaded
        pass


def _remove_tree(folder):
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


#: Extraction folders: ``<temp dir>/nfblocks-fmu-<pid>-<random>``.
_TEMP_PREFIX = 'nfblocks-fmu-'
_orphans_removed = False


def remove_orphans(tmpdir=None):
    """Remove the extraction folders of processes that no longer run (a
    process stopped by SIGKILL or SIGTERM runs no clean-up); returns their
    paths.  Done once per process, before its first extraction."""
    global _orphans_removed
    _orphans_removed = True
    tmpdir = tempfile.gettempdir() if tmpdir is None else tmpdir
    removed = []
    try:
        entries = os.listdir(tmpdir)
    except OSError:
        return removed
    for name in entries:
        head, _, rest = name[len(_TEMP_PREFIX):].partition('-')
        if not name.startswith(_TEMP_PREFIX) or not head.isdigit() or \
                not rest or int(head) == os.getpid() or alive(int(head)):
            continue
        path = os.path.join(tmpdir, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def temp_folder():
    """A new extraction folder named after this process (see
    :func:`remove_orphans`)."""
    if not _orphans_removed:
        remove_orphans()
    return tempfile.mkdtemp(prefix=f'{_TEMP_PREFIX}{os.getpid()}-')


class Library:
    """An FMU in use: its model description, extracted folder and loaded
    shared library (one per file version and process, shared by users).

    ``users`` counts the uses taken with :meth:`acquire` (one is taken for
    the caller of :func:`load`, one by every :class:`Instance`); the last
    :meth:`release` unloads the shared library and removes the extracted
    folder.  Nothing can be done with a closed library.
    """

    def __init__(self, path):
        require_fmpy()
        self.path = path          # absolute
        self.users = 0
        self.closed = False
        self.dlls = {}
        self.funcs = {}
        self.fmi3 = False
        self._tmp = None
        self._cleanup = None
        src = pathlib.Path(path)
        try:
            if src.is_dir():
                if not (src / 'modelDescription.xml').is_file():
                    raise FMULoadError(
                        path, "is a folder without modelDescription.xml (an extracted FMU "
                        "has it at its top level)")
                self.unzipdir = src
            else:
                self._tmp = temp_folder()
                # removed at the last release, else when the library is
                # collected, else at exit
                self._cleanup = weakref.finalize(self, _remove_tree, self._tmp)
                _extract(path, self._tmp)
                self.unzipdir = pathlib.Path(self._tmp)
            md = _read_model_description(path, self.unzipdir)
            if md.fmiVersion not in VERSIONS:
                raise FMULoadError(
                    path, f"is an FMI {md.fmiVersion} FMU; nfblocks.fmu supports FMI 2.0 and "
                    "FMI 3.0")
            self.fmi3 = md.fmiVersion == '3.0'
            if not md.guid:
                token = "instantiationToken" if self.fmi3 else "guid"
                raise FMULoadError(path, f"has no {token} in its modelDescription.xml")
            if md.modelExchange is None and md.coSimulation is None:
                raise FMULoadError(
                    path, "declares neither a ModelExchange nor a CoSimulation interface")
            if self.fmi3:
                normalize(md, path, self.unzipdir)
                # the FMI 3.0 binaries folder is named differently: say so
                # now, whatever the interface asked for later
                descs = [d for d in (md.modelExchange, md.coSimulation) if d is not None]
                if not any(self._binary(d.modelIdentifier)[1].is_file() for d in descs):
                    raise self._no_binary(self._binary(descs[0].modelIdentifier)[0])
            self.md = md
            self.variables = {v.name: v for v in md.modelVariables}
        except BaseException:
            self._close()
            raise

    # ------------------------------------------------------------ lifetime
    def acquire(self):
        """Take one use; False when the library is already closed."""
        with _lock:
            self.users += 1          # first, so that a release run meanwhile keeps it open
            if self.closed:
                self.users -= 1
                return False
            return True

    def release(self):
        """Give back one use; the last one closes the library."""
        with _lock:
            if self.closed:
                return
            self.users -= 1
            if self.users <= 0:
                self._close()

    def _close(self):
        with _lock:
            self.closed = True
            if _libraries.get(getattr(self, '_key', None)) is self:
                del _libraries[self._key]
            dlls, self.dlls, self.funcs = self.dlls, {}, {}
        for dll in dlls.values():
            _dlclose(dll)
        if self._cleanup is not None:
            self._cleanup()

    # ------------------------------------------------------------ binaries
    def _dll(self, ident):
        if self.closed:
            raise FMUError(f"nfblocks.fmu: the FMU {self.path!r} was released", path=self.path)
        dll = self.dlls.get(ident)
        if dll is not None:
            return dll
        rel, lib = self._binary(ident)
        if not lib.is_file():
            raise self._no_binary(rel)
        try:
            dll = ctypes.CDLL(str(lib))
        except OSError as exc:
            raise FMULoadError(
                self.path, f"has a binary {rel.as_posix()} that cannot be loaded ({exc})") \
                from None
        self.dlls[ident] = dll
        return dll

    def _binary(self, ident):
        """(relative path, path) of the shared library of ``ident``."""
        import fmpy
        if not ident or '/' in ident or '\\' in ident or ident in ('.', '..'):
            raise FMULoadError(self.path, f"has an invalid modelIdentifier {ident!r}")
        # FMI 2.0: binaries/linux64, FMI 3.0: binaries/x86_64-linux
        folder = fmpy.platform_tuple if self.fmi3 else fmpy.platform
        rel = pathlib.Path('binaries') / folder / (ident + fmpy.sharedLibraryExtension)
        return rel, self.unzipdir / rel

    def _no_binary(self, rel):
        bins = self.unzipdir / 'binaries'
        have = sorted(p.name for p in bins.iterdir() if p.is_dir()) if bins.is_dir() else []
        srcs = (self.unzipdir / 'sources').is_dir()
        where = rel.as_posix() + (", the FMI 3.0 folder of this platform" if self.fmi3 else "")
        return FMULoadError(
            self.path, f"has no binary for this platform ({where}; it has "
            + (f"binaries for {have}" if have else "no binaries") + ")"
            + ("; it ships sources: compile them with fmpy.build.build_platform_binary"
               if srcs else ""))

    def functions(self, kind):
        """The bound FMI functions of interface ``kind`` (ME or CS)."""
        if kind in self.funcs and not self.closed:
            return self.funcs[kind]
        desc = self.md.modelExchange if kind == ME else self.md.coSimulation
        if desc is None:
            raise FMULoadError(self.path, "has no " + (
                "Model Exchange" if kind == ME else "Co-Simulation") + " interface")
        dll = self._dll(desc.modelIdentifier)
        if self.fmi3:
            out = functions3(dll, kind, md=self.md, path=self.path)
            self.funcs[kind] = out
            return out
        out = {}
        for fname, (res, args) in _SIGS.items():
            if kind == CS and fname in _ME_ONLY or kind == ME and fname in _CS_ONLY:
                continue
            try:
                f = getattr(dll, fname)
            except AttributeError:
                if fname in _OPTIONAL:
                    continue
                raise FMULoadError(
                    self.path, f"does not export {fname} from its binary (required for "
                    + ("Model Exchange" if kind == ME else "Co-Simulation") + ")") from None
            f.restype, f.argtypes = res, args
            out[fname] = f
        self.funcs[kind] = out
        return out


_libraries: dict = {}


def load(path):
    """The :class:`Library` of an FMU file or extracted folder, with one use
    taken for the caller (give it back with ``lib.release()``).

    Shared while in use, per file version (path, modification time, size).
    Every failure is an :class:`FMULoadError` naming the file, and leaves no
    extracted folder behind.
    """
    try:
        given = os.fspath(path)
    except TypeError:
        raise FMULoadError(None, f"path must be a str or path-like (a .fmu file or an "
                           f"extracted FMU folder), got {path!r}") from None
    if isinstance(given, bytes):
        given = os.fsdecode(given)
    p = os.path.abspath(given)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise FMULoadError(p, "does not exist (no such file or directory)") from None
    except OSError as exc:
        raise FMULoadError(p, f"cannot be read ({exc.strerror or exc})") from None
    key = (p, st.st_mtime_ns, st.st_size)
    with _lock:
        lib = _libraries.get(key)
        if lib is not None and lib.acquire():
            return lib
        lib = Library(p)
        lib._key = key
        lib.acquire()
        _libraries[key] = lib
    return lib


def _vr_array(vrs):
    return (c_uint * max(len(vrs), 1))(*vrs)


def _free_component(free_instance, comp, name, live, lib):
    live[0] = False
    try:
        if comp:
            free_instance(comp)
    finally:
        _logs.pop(name, None)
        lib.release()


class Instance:
    """One FMI 2.0 component, or FMI 3.0 instance (Model Exchange or
    Co-Simulation); holds one use of its :class:`Library` until freed."""

    def __init__(self, lib, kind, name):
        self.kind = kind
        self.f = lib.functions(kind)
        if not lib.acquire():
            raise FMUError(f"nfblocks.fmu: the FMU {lib.path!r} was released", path=lib.path)
        self.lib = lib
        try:
            with _lock:
                self.name = f"{name}#{next(_counter)}"
            self.log = _logs[self.name] = collections.deque(maxlen=50)
            comp = self.f['fmi2Instantiate'](
                self.name.encode(), kind, lib.md.guid.encode(),
                (lib.unzipdir / 'resources').as_uri().encode(),
                ctypes.addressof(callbacks()), 0, 0)
            if not comp:
                fname = self._name3('fmi2Instantiate', None)
                raise FMUCallError(fname, 3, messages=self.log, instance=self.name,
                                   path=lib.path,
                                   detail=f'{fname} returned NULL (the FMU refused '
                                          'to create an instance)')
        except BaseException:
            _logs.pop(getattr(self, 'name', None), None)
            lib.release()
            raise
        self.c = comp
        self.live = [True]
        self._finalizer = weakref.finalize(self, _free_component, self.f['fmi2FreeInstance'],
                                           comp, self.name, self.live, lib)

    # status handling
    def _name3(self, fname, comp):
        """The fmi3 function behind ``fname`` for an FMI 3.0 FMU, else ``fname``."""
        name3 = getattr(self.f, 'fmi3_name', None)
        return fname if name3 is None else name3(comp, fname)

    def error(self, fname, status, time=None, detail=None):
        """The :class:`FMUCallError` of ``fname`` returning ``status`` (for
        an FMI 3.0 FMU, naming the fmi3 function that failed)."""
        name = self._name3(fname, getattr(self, 'c', None))
        if name != fname and detail is None and isinstance(status, int) and 0 <= status < 6:
            detail = f"{name} returned fmi3{STATUS[status]}"
        return FMUCallError(name, status, time, self.log, self.name, self.lib.path, detail)

    def check(self, fname, status, time=None):
        if status not in _OK:
            raise self.error(fname, status, time)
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
                raise FMUValueError(f"nfblocks.fmu: cannot set variable {v.name!r} of type "
                                    f"{v.type}", path=self.lib.path)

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

    def terminated(self):
        """Whether a Co-Simulation FMU says it wants to end the simulation
        (``fmi2GetBooleanStatus(fmi2Terminated)``); False when it cannot say."""
        f = self.f.get('fmi2GetBooleanStatus')
        if f is None or not self.live[0]:
            return False
        flag = c_int(0)
        return f(self.c, FMI2_TERMINATED, byref(flag)) in _OK and bool(flag.value)

    def last_successful_time(self):
        """``fmi2GetRealStatus(fmi2LastSuccessfulTime)``, or None."""
        f = self.f.get('fmi2GetRealStatus')
        if f is None or not self.live[0]:
            return None
        t = c_double(float('nan'))
        if f(self.c, FMI2_LAST_SUCCESSFUL_TIME, byref(t)) in _OK and np.isfinite(t.value):
            return float(t.value)
        return None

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
        raise self.error('fmi2NewDiscreteStates', 3, detail=(
            'the event iteration did not converge: fmi2NewDiscreteStates still set '
            'newDiscreteStatesNeeded after 1000 calls'))
