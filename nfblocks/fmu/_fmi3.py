"""FMI 3.0 behind the FMI 2.0 surface of :mod:`._fmi` (not public API).

An FMI 3.0 FMU is used exactly like an FMI 2.0 one, so that the Model
Exchange block and the Co-Simulation master need no FMI 3.0 code:

* :func:`normalize` rewrites fmpy's model description of an FMI 3.0 FMU in
  the FMI 2.0 vocabulary at load time (``Float64``/``Float32`` variables read
  as type ``'Real'``, ``Int8`` .. ``UInt64`` as ``'Integer'``; the FMI 3.0
  type kept in ``v.fmi_type``; the event indicators counted; the interface
  flags under their FMI 2.0 names) and refuses what has no FMI 2.0
  counterpart here (arrays, clocks);
* :func:`functions3` binds the ``fmi3*`` functions of the binary and
  returns them as a dict keyed by the **FMI 2.0 names**, whose values take
  the **FMI 2.0 arguments and return FMI 2.0 status codes** (the FMI 3.0
  instance pointer in place of the ``fmi2Component``).  Where the two
  standards have the same signature the ctypes function itself is the value
  (``fmi2SetTime`` is ``fmi3SetTime``, ``fmi2GetDerivatives`` is
  ``fmi3GetContinuousStateDerivatives``, ...: no Python layer in the hot
  path); elsewhere a small wrapper translates (``nValues`` of the getters
  and setters, 1-byte ``fmi3Boolean`` <-> ``fmi2Boolean`` ints, the event
  info of ``fmi3UpdateDiscreteStates``, the extra outputs of ``fmi3DoStep``,
  ``fmi2SetupExperiment`` remembered for ``fmi3EnterInitializationMode``,
  and the typed getters and setters dispatched by the value reference's
  FMI 3.0 type).

:mod:`._fmi` (the loader) calls :func:`normalize` and :func:`functions3`;
this module imports only :mod:`._fmi_common`, so the dependency is one-way.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import urllib.parse
import urllib.request
from ctypes import addressof, c_bool, c_char_p, c_double, c_int, c_size_t, c_void_p

import numpy as np

from ._fmi_common import (CS, ME, STATUS, FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED,
                          EventInfo, FMULoadError, _logger)

__all__ = ['normalize', 'functions3', 'FMI2_TYPE']

_P = c_void_p
_LOG = ctypes.CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)

_INT_TYPES = ('Int8', 'UInt8', 'Int16', 'UInt16', 'Int32', 'UInt32', 'Int64', 'UInt64')
#: FMI 3.0 variable type -> the FMI 2.0 type it reads as (others stay as they are)
FMI2_TYPE = {'Float64': 'Real', 'Float32': 'Real', 'Boolean': 'Boolean', 'String': 'String',
             'Enumeration': 'Enumeration', **{t: 'Integer' for t in _INT_TYPES}}
#: numpy dtypes of the FMI 3.0 types moved through the typed getters and setters
_DTYPE = {'Float64': np.float64, 'Float32': np.float32, 'Int8': np.int8, 'UInt8': np.uint8,
          'Int16': np.int16, 'UInt16': np.uint16, 'Int32': np.int32, 'UInt32': np.uint32,
          'Int64': np.int64, 'UInt64': np.uint64, 'Boolean': np.bool_}
_INT32 = (-2 ** 31, 2 ** 31 - 1)

_GETSET = (c_int, [_P, _P, c_size_t, _P, c_size_t])
_SIGS3 = {
    'fmi3InstantiateModelExchange': (_P, [c_char_p, c_char_p, c_char_p, c_bool, c_bool, _P,
                                          _LOG]),
    'fmi3InstantiateCoSimulation': (_P, [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool,
                                         c_bool, _P, c_size_t, _P, _LOG, _P]),
    'fmi3FreeInstance': (None, [_P]),
    'fmi3EnterInitializationMode': (c_int, [_P, c_bool, c_double, c_double, c_bool, c_double]),
    'fmi3ExitInitializationMode': (c_int, [_P]),
    'fmi3Terminate': (c_int, [_P]),
    'fmi3Reset': (c_int, [_P]),
    'fmi3SetString': _GETSET,
    'fmi3GetFMUState': (c_int, [_P, _P]),
    'fmi3SetFMUState': (c_int, [_P, _P]),
    'fmi3FreeFMUState': (c_int, [_P, _P]),
    'fmi3GetDirectionalDerivative': (c_int, [_P, _P, c_size_t, _P, c_size_t, _P, c_size_t, _P,
                                             c_size_t]),
    # Model Exchange
    'fmi3EnterEventMode': (c_int, [_P]),
    'fmi3UpdateDiscreteStates': (c_int, [_P] * 7),
    'fmi3EnterContinuousTimeMode': (c_int, [_P]),
    'fmi3CompletedIntegratorStep': (c_int, [_P, c_bool, _P, _P]),
    'fmi3SetTime': (c_int, [_P, c_double]),
    'fmi3SetContinuousStates': (c_int, [_P, _P, c_size_t]),
    'fmi3GetContinuousStateDerivatives': (c_int, [_P, _P, c_size_t]),
    'fmi3GetContinuousStates': (c_int, [_P, _P, c_size_t]),
    'fmi3GetEventIndicators': (c_int, [_P, _P, c_size_t]),
    # Co-Simulation
    'fmi3DoStep': (c_int, [_P, c_double, c_double, c_bool, _P, _P, _P, _P]),
}
for _t in _DTYPE:
    _SIGS3[f'fmi3Get{_t}'] = _SIGS3[f'fmi3Set{_t}'] = _GETSET

#: the fmi3 function behind each fmi2 name (for error messages); the typed
#: getters and setters name the one that failed (see Functions3.fmi3_name)
NAMES = {
    'fmi2FreeInstance': 'fmi3FreeInstance',
    'fmi2SetupExperiment': 'fmi3EnterInitializationMode',
    'fmi2EnterInitializationMode': 'fmi3EnterInitializationMode',
    'fmi2ExitInitializationMode': 'fmi3ExitInitializationMode',
    'fmi2Terminate': 'fmi3Terminate', 'fmi2Reset': 'fmi3Reset',
    'fmi2GetReal': 'fmi3GetFloat64', 'fmi2SetReal': 'fmi3SetFloat64',
    'fmi2GetInteger': 'fmi3GetInt32', 'fmi2SetInteger': 'fmi3SetInt32',
    'fmi2GetBoolean': 'fmi3GetBoolean', 'fmi2SetBoolean': 'fmi3SetBoolean',
    'fmi2SetString': 'fmi3SetString',
    'fmi2GetFMUstate': 'fmi3GetFMUState', 'fmi2SetFMUstate': 'fmi3SetFMUState',
    'fmi2FreeFMUstate': 'fmi3FreeFMUState',
    'fmi2GetDirectionalDerivative': 'fmi3GetDirectionalDerivative',
    'fmi2EnterEventMode': 'fmi3EnterEventMode',
    'fmi2NewDiscreteStates': 'fmi3UpdateDiscreteStates',
    'fmi2EnterContinuousTimeMode': 'fmi3EnterContinuousTimeMode',
    'fmi2CompletedIntegratorStep': 'fmi3CompletedIntegratorStep',
    'fmi2SetTime': 'fmi3SetTime', 'fmi2SetContinuousStates': 'fmi3SetContinuousStates',
    'fmi2GetDerivatives': 'fmi3GetContinuousStateDerivatives',
    'fmi2GetContinuousStates': 'fmi3GetContinuousStates',
    'fmi2GetEventIndicators': 'fmi3GetEventIndicators',
    'fmi2DoStep': 'fmi3DoStep',
}


# ------------------------------------------------------------ model description
def _variable_class():
    from attrs import define, field
    from fmpy.model_description import ModelVariable

    @define(eq=False)
    class Variable3(ModelVariable):
        """fmpy's ModelVariable of an FMI 3.0 FMU with its FMI 2.0 type in
        ``type`` and its FMI 3.0 type in ``fmi_type``."""
        fmi_type: str = field(default=None, repr=False)

    return Variable3


_Variable3 = None


def normalize(md, path, folder=None):
    """Rewrite fmpy's model description ``md`` of an FMI 3.0 FMU in place in
    the FMI 2.0 vocabulary (see the module docstring); FMULoadError naming
    ``path`` for what cannot be used (variables with dimensions, clocks)."""
    global _Variable3
    import attrs
    if _Variable3 is None:
        _Variable3 = _variable_class()
    if any(isinstance(v, _Variable3) for v in md.modelVariables):
        return md                # done already
    for v in md.modelVariables:
        if v.dimensions:
            shape = tuple(v.shape) if v.shape else ()
            raise FMULoadError(
                path, f"has the variable {v.name!r} with dimensions (an FMI 3.0 array"
                + (f" of shape {shape}" if shape else "") + "); nfblocks.fmu supports FMI "
                "3.0 FMUs with scalar variables only")
        if v.type == 'Clock' or v.clocks:
            raise FMULoadError(
                path, f"has the {'clock' if v.type == 'Clock' else 'clocked'} variable "
                f"{v.name!r}; nfblocks.fmu does not support FMI 3.0 clocks")
    names = [f.name for f in attrs.fields(type(md.modelVariables[0]))] \
        if md.modelVariables else []
    new = {}
    for v in md.modelVariables:
        w = _Variable3.__new__(_Variable3)
        for n in names:
            object.__setattr__(w, n, getattr(v, n))
        w.fmi_type = v.type
        w.type = FMI2_TYPE.get(v.type, v.type)
        new[id(v)] = w

    def same(v):
        return new.get(id(v), v) if v is not None else None

    for w in new.values():
        w.derivative = same(w.derivative)
        w.alias = same(w.alias)
    md.modelVariables = [new[id(v)] for v in md.modelVariables]
    for unknowns in (md.outputs, md.derivatives, md.clockedStates, md.initialUnknowns,
                     md.eventIndicators):
        for u in unknowns:
            u.variable = same(u.variable)
            if u.dependencies is not None:
                u.dependencies = [same(d) for d in u.dependencies]
    # counts as FMI 2.0 gives them (scalars only, so one per element)
    md.numberOfEventIndicators = len(md.eventIndicators)
    md.numberOfContinuousStates = len(md.derivatives)
    # interface flags under their FMI 2.0 names
    extra = _interface_attributes(folder)
    for key, desc in (('ModelExchange', md.modelExchange), ('CoSimulation', md.coSimulation)):
        if desc is None:
            continue
        attrib = extra.get(key, {})
        desc.providesDirectionalDerivative = \
            attrib.get('providesDirectionalDerivatives') in ('true', '1')
        if key == 'ModelExchange':
            desc.completedIntegratorStepNotNeeded = not desc.needsCompletedIntegratorStep
    return md


def _interface_attributes(folder):
    """The attributes of the ModelExchange and CoSimulation elements."""
    if folder is None:
        return {}
    try:
        from lxml import etree
        root = etree.parse(str(folder / 'modelDescription.xml')).getroot()
    except Exception:            # pragma: no cover - fmpy has just read it
        return {}
    return {el.tag: dict(el.attrib) for el in root if el.tag in ('ModelExchange',
                                                                 'CoSimulation')}


# --------------------------------------------------------------- log messages
_envs: dict = {}                 # instanceEnvironment key -> instance name (bytes)
_env_counter = itertools.count(1)


def _log_message(env, status, category, message):
    name = _envs.get(env)
    if name is None:             # not ours (or after fmi3FreeInstance): print it
        text = message.decode('utf-8', 'replace') if message else ''
        label = STATUS[status] if 0 <= status < 6 else str(status)
        print(f"[{label}] {text}")
        return
    _logger(None, name, status, category, message)


_log_callback = _LOG(_log_message)   # kept alive for the life of the process


def _note(st, text, status=3):
    """A message of the adapter itself in the instance's log."""
    if st is not None:
        _logger(None, st.name, status, b'nfblocks', text.encode())


def _resource_path(uri):
    """FMI 3.0 wants the resources folder as a file path with a trailing separator."""
    if not uri:
        return None
    text = uri.decode() if isinstance(uri, bytes) else str(uri)
    if text.startswith('file:'):
        text = urllib.request.url2pathname(urllib.parse.urlparse(text).path)
    if not text.endswith(os.sep):
        text += os.sep
    return text.encode()


def _addr(p):
    """The address held by a pointer argument (int, ctypes object, byref, None)."""
    if p is None or isinstance(p, int):
        return p or 0
    return ctypes.cast(p, c_void_p).value or 0


class _State:
    """What the adapter keeps per FMI 3.0 instance."""

    __slots__ = ('env', 'name', 'setup', 'terminated', 'last_time', 'failed', 'flags',
                 'time', 'a', 't_addr')

    def __init__(self, env, name):
        self.env, self.name = env, name
        self.setup = (False, 0.0, 0.0, False, 0.0)
        self.terminated = False
        self.last_time = None
        self.failed = None               # (fmi2 name, fmi3 function) of the last failure
        self.flags = (c_bool * 5)()      # the fmi3Boolean outputs of a call
        self.time = c_double()
        base = addressof(self.flags)
        self.a = [base + i for i in range(5)]
        self.t_addr = addressof(self.time)

    def reset(self):
        self.terminated = False
        self.last_time = None


class Functions3(dict):
    """The FMI 2.0-named functions of an FMI 3.0 binary (see :func:`functions3`)."""

    def fmi3_name(self, comp, fname):
        """The fmi3 function that ``fname`` (an fmi2 name) called last and
        that failed, for error messages."""
        st = self._states.get(comp)
        if st is not None and st.failed is not None and st.failed[0] == fname:
            return st.failed[1]
        if fname == 'fmi2Instantiate':
            return self._instantiate
        return NAMES.get(fname, fname)


# ------------------------------------------------------------------ functions
def functions3(dll, kind, *, md=None, path=None):
    """The functions of an FMI 3.0 binary ``dll`` for interface ``kind``
    (``ME`` or ``CS``) keyed by their FMI 2.0 names, with the FMI
    2.0 signatures and status codes (see the module docstring).  ``md`` (the
    normalized model description) gives the FMI 3.0 type of each value
    reference; without it every Real is a Float64, every Integer an Int32.
    A required function missing from the binary is an FMULoadError naming
    ``path`` and the fmi3 function; optional ones (fmi2Reset, the FMU state,
    directional derivatives) are left out, as for FMI 2.0."""
    what = 'Model Exchange' if kind == ME else 'Co-Simulation'
    vr_type = {}
    if md is not None:
        for v in md.modelVariables:
            t = getattr(v, 'fmi_type', v.type)
            vr_type[v.valueReference] = 'Int64' if t == 'Enumeration' else t
    present = set(vr_type.values())

    def bind(name, required=True):
        try:
            f = getattr(dll, name)
        except AttributeError:
            if required:
                raise FMULoadError(path, f"does not export {name} from its binary (required "
                                   f"for FMI 3.0 {what})") from None
            return None
        f.restype, f.argtypes = _SIGS3[name]
        return f

    states = {}                  # instance pointer -> _State
    out = Functions3()
    out._states = states
    out._instantiate = ('fmi3InstantiateModelExchange' if kind == ME
                        else 'fmi3InstantiateCoSimulation')
    inst3 = bind(out._instantiate)
    free3 = bind('fmi3FreeInstance')
    enter_init3 = bind('fmi3EnterInitializationMode')
    reset3 = bind('fmi3Reset', required=False)

    # ---- life cycle
    def instantiate(name, kind2, token, resource_uri, callbacks, visible, logging_on):
        key = next(_env_counter)
        _envs[key] = name
        res = _resource_path(resource_uri)
        if kind == ME:
            comp = inst3(name, token, res, visible, logging_on, key, _log_callback)
        else:
            comp = inst3(name, token, res, visible, logging_on, False, False, None, 0, key,
                         _log_callback, None)
        if not comp:
            _envs.pop(key, None)
            return None
        states[comp] = _State(key, name)
        return comp

    def free_instance(comp):
        st = states.pop(comp, None)
        try:
            free3(comp)
        finally:
            if st is not None:
                _envs.pop(st.env, None)

    def setup_experiment(comp, tol_defined, tol, start, stop_defined, stop):
        states[comp].setup = (bool(tol_defined), float(tol), float(start), bool(stop_defined),
                              float(stop))
        return 0

    def enter_initialization_mode(comp):
        st = states[comp]
        st.reset()
        return enter_init3(comp, *st.setup)

    out.update({
        'fmi2Instantiate': instantiate,
        'fmi2FreeInstance': free_instance,
        'fmi2SetupExperiment': setup_experiment,
        'fmi2EnterInitializationMode': enter_initialization_mode,
        'fmi2ExitInitializationMode': bind('fmi3ExitInitializationMode'),
        'fmi2Terminate': bind('fmi3Terminate'),
    })
    if reset3 is not None:
        def reset(comp):
            st = states.get(comp)
            if st is not None:
                st.reset()
            return reset3(comp)
        out['fmi2Reset'] = reset

    # ---- values, by the FMI 3.0 type of each value reference
    def typed(family, default, out_dtype):
        """(get, set) of one FMI 2.0 family ('Real', 'Integer', 'Boolean')."""
        types = sorted({t for t in present if FMI2_TYPE.get(t) == family} | {default})
        getters = {t: bind(f'fmi3Get{t}', required=t in present or t == 'Float64')
                   for t in types}
        setters = {t: bind(f'fmi3Set{t}', required=t in present or t == 'Float64')
                   for t in types}
        fmap = {vr: t for vr, t in vr_type.items() if t in types}
        ctype = np.ctypeslib.as_ctypes_type(out_dtype)
        fname = {'Real': ('fmi2GetReal', 'fmi2SetReal'),
                 'Integer': ('fmi2GetInteger', 'fmi2SetInteger'),
                 'Boolean': ('fmi2GetBoolean', 'fmi2SetBoolean')}[family]
        plans = {}
        # the default type moves without conversion: a call all of it goes
        # straight to its fmi3 function
        same = np.dtype(_DTYPE[default]) == np.dtype(out_dtype)
        g_default, s_default = getters[default], setters[default]

        def plan(vr, n):
            """[(type, indices or None, value references)] of a call, or None
            when it can go straight to the fmi3 function of the default type."""
            raw = ctypes.string_at(_addr(vr), 4 * n)
            p = plans.get(raw, False)
            if p is False:
                vrs = np.frombuffer(raw, dtype=np.uint32)
                kinds = [fmap.get(int(r), default) for r in vrs]
                if same and g_default is not None and all(k == default for k in kinds):
                    p = None
                elif all(k == kinds[0] for k in kinds):
                    p = [(kinds[0], None, vrs)]
                else:
                    p = []
                    for t in dict.fromkeys(kinds):
                        idx = np.array([i for i, k in enumerate(kinds) if k == t])
                        p.append((t, idx, np.ascontiguousarray(vrs[idx])))
                if len(plans) > 256:
                    plans.clear()
                plans[raw] = p
            return p

        def failed(comp, which, t, status, detail=None):
            st = states.get(comp)
            if st is not None:
                st.failed = (which, f'fmi3{"Get" if which[4] == "G" else "Set"}{t}')
                if detail:
                    _note(st, f"nfblocks: {detail}")
            return status

        def get(comp, vr, n, values):
            if not n:
                return 0
            p = plan(vr, n)
            if p is None:
                s = g_default(comp, vr, n, values, n)
                return s if s in (0, 1) else failed(comp, fname[0], default, s)
            outv = np.ctypeslib.as_array((ctype * n).from_address(_addr(values)))
            status = 0
            for t, idx, vrs in p:
                f = getters[t]
                if f is None:
                    return failed(comp, fname[0], t, 3, f"the FMU does not export fmi3Get{t}")
                m = len(vrs)
                tmp = np.zeros(m, dtype=_DTYPE[t])
                s = f(comp, vrs.ctypes.data, m, tmp.ctypes.data, m)
                if s not in (0, 1):
                    return failed(comp, fname[0], t, s)
                status = max(status, s)
                if family == 'Integer' and t in ('UInt32', 'Int64', 'UInt64') and m and (
                        int(tmp.min()) < _INT32[0] or int(tmp.max()) > _INT32[1]):
                    return failed(comp, fname[0], t, 3, f"fmi3Get{t} returned a value outside "
                                  "the 32-bit range of an FMI 2.0 Integer")
                if idx is None:
                    outv[:] = tmp
                else:
                    outv[idx] = tmp
            return status

        def set_(comp, vr, n, values):
            if not n:
                return 0
            p = plan(vr, n)
            if p is None:
                s = s_default(comp, vr, n, values, n)
                return s if s in (0, 1) else failed(comp, fname[1], default, s)
            inv = np.ctypeslib.as_array((ctype * n).from_address(_addr(values)))
            status = 0
            for t, idx, vrs in p:
                f = setters[t]
                if f is None:
                    return failed(comp, fname[1], t, 3, f"the FMU does not export fmi3Set{t}")
                vals = inv if idx is None else inv[idx]
                if family == 'Integer' and t != 'Int32':
                    info = np.iinfo(_DTYPE[t])
                    if vals.size and (int(vals.min()) < info.min or int(vals.max()) > info.max):
                        return failed(comp, fname[1], t, 3, f"{vals.tolist()} out of the range "
                                      f"of {t} [{info.min}, {info.max}] (value references "
                                      f"{vrs.tolist()})")
                tmp = np.ascontiguousarray(vals != 0 if t == 'Boolean' else vals,
                                           dtype=_DTYPE[t])
                m = len(vrs)
                s = f(comp, vrs.ctypes.data, m, tmp.ctypes.data, m)
                if s not in (0, 1):
                    return failed(comp, fname[1], t, s)
                status = max(status, s)
            return status

        # no conversion ever needed: the fmi3 function itself, with nValues = nvr
        if types == [default] and same and g_default is not None:
            def get_direct(comp, vr, n, values):
                return g_default(comp, vr, n, values, n)

            def set_direct(comp, vr, n, values):
                return s_default(comp, vr, n, values, n)
            return get_direct, set_direct
        return get, set_

    out['fmi2GetReal'], out['fmi2SetReal'] = typed('Real', 'Float64', np.float64)
    out['fmi2GetInteger'], out['fmi2SetInteger'] = typed('Integer', 'Int32', np.int32)
    out['fmi2GetBoolean'], out['fmi2SetBoolean'] = typed('Boolean', 'Boolean', np.intc)
    set_str3 = bind('fmi3SetString', required='String' in present)

    def set_string(comp, vr, n, values):
        if set_str3 is None:
            return 3 if n else 0
        return set_str3(comp, vr, n, values, n)
    out['fmi2SetString'] = set_string

    # ---- FMU state, directional derivatives (optional)
    for n2, n3 in (('fmi2GetFMUstate', 'fmi3GetFMUState'), ('fmi2SetFMUstate', 'fmi3SetFMUState'),
                   ('fmi2FreeFMUstate', 'fmi3FreeFMUState')):
        f = bind(n3, required=False)
        if f is not None:
            out[n2] = f
    dd3 = bind('fmi3GetDirectionalDerivative', required=False)
    if dd3 is not None:
        def directional_derivative(comp, unknowns, n_unknown, knowns, n_known, seed, sens):
            return dd3(comp, unknowns, n_unknown, knowns, n_known, seed, n_known, sens,
                       n_unknown)
        out['fmi2GetDirectionalDerivative'] = directional_derivative

    if kind == ME:
        update3 = bind('fmi3UpdateDiscreteStates')
        cis3 = bind('fmi3CompletedIntegratorStep')

        def new_discrete_states(comp, info_p):
            st = states[comp]
            a = st.a
            st.flags[:] = [False] * 5
            st.time.value = 0.0
            status = update3(comp, a[0], a[1], a[2], a[3], a[4], st.t_addr)
            info = EventInfo.from_address(_addr(info_p))
            f = st.flags
            info.newDiscreteStatesNeeded = int(f[0])
            info.terminateSimulation = int(f[1])
            info.nominalsOfContinuousStatesChanged = int(f[2])
            info.valuesOfContinuousStatesChanged = int(f[3])
            info.nextEventTimeDefined = int(f[4])
            info.nextEventTime = st.time.value if f[4] else 0.0
            return status

        def completed_integrator_step(comp, no_set_prior, enter_p, term_p):
            st = states[comp]
            st.flags[0] = st.flags[1] = False
            status = cis3(comp, bool(no_set_prior), st.a[0], st.a[1])
            c_int.from_address(_addr(enter_p)).value = int(st.flags[0])
            c_int.from_address(_addr(term_p)).value = int(st.flags[1])
            return status

        out.update({
            'fmi2EnterEventMode': bind('fmi3EnterEventMode'),
            'fmi2NewDiscreteStates': new_discrete_states,
            'fmi2EnterContinuousTimeMode': bind('fmi3EnterContinuousTimeMode'),
            'fmi2CompletedIntegratorStep': completed_integrator_step,
            # same signatures: the fmi3 functions themselves
            'fmi2SetTime': bind('fmi3SetTime'),
            'fmi2SetContinuousStates': bind('fmi3SetContinuousStates'),
            'fmi2GetDerivatives': bind('fmi3GetContinuousStateDerivatives'),
            'fmi2GetContinuousStates': bind('fmi3GetContinuousStates'),
            'fmi2GetEventIndicators': bind('fmi3GetEventIndicators'),
        })
    elif kind == CS:
        step3 = bind('fmi3DoStep')

        def do_step(comp, t, h, no_set_prior):
            st = states[comp]
            a = st.a
            st.flags[:] = [False] * 5
            st.time.value = float('nan')
            status = step3(comp, t, h, bool(no_set_prior), a[0], a[1], a[2], st.t_addr)
            last = st.time.value
            st.last_time = last if last == last else None
            if st.flags[1]:
                # terminateSimulation: FMI 2.0 says it with fmi2Discard and
                # the fmi2Terminated status
                st.terminated = True
                if status in (0, 1):
                    status = 2
            return status

        def get_boolean_status(comp, status_kind, value_p):
            st = states.get(comp)
            if st is None or status_kind != FMI2_TERMINATED:
                return 3
            c_int.from_address(_addr(value_p)).value = int(st.terminated)
            return 0

        def get_real_status(comp, status_kind, value_p):
            st = states.get(comp)
            if st is None or status_kind != FMI2_LAST_SUCCESSFUL_TIME or st.last_time is None:
                return 3
            c_double.from_address(_addr(value_p)).value = st.last_time
            return 0

        out.update({'fmi2DoStep': do_step, 'fmi2GetBooleanStatus': get_boolean_status,
                    'fmi2GetRealStatus': get_real_status})
    return out
