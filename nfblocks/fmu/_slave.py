"""One Co-Simulation FMU of the co-simulation master (not public API).

* :class:`Slave` -- the wrapper around one FMU instance: the exchanged
  inputs and outputs (Real, Integer, Enumeration, Boolean, as floats), which
  of them are discrete, the outputs' declared dependencies, reset and
  initialization, and the FMU state saved and restored for a rollback;
* :func:`state_map` -- the state vector of a run: the loop's state labels,
  ``X0`` split into the rest of the loop's initial state and the FMUs'
  start values, and where each recorded state is read from.
"""

from __future__ import annotations

import ctypes
import math
import weakref

import numpy as np
import control as ct

from ._fmi import CS, FMUError, FMULoadError, FMUValueError, Instance, load, _vr_array
from ._names import loop_name, resolve_mapping, settable
from ..blocks._block import initial_state

__all__ = ['Slave', 'state_map']


#: the FMU variable types exchanged with the loop
_EXCHANGED = ('Real', 'Integer', 'Enumeration', 'Boolean')
_STATE_FUNCS = ('fmi2GetFMUstate', 'fmi2SetFMUstate', 'fmi2FreeFMUstate')


def _is_discrete(v):
    """Whether an FMU variable only changes at events (FMI 2.0: every
    non-Real variable, and Real ones not declared continuous)."""
    return v.type != 'Real' or (v.variability or 'continuous') != 'continuous'


def _groups(variables):
    """(type, positions, value references) for each exchanged type present."""
    out = []
    for kind in ('Real', 'Integer', 'Boolean'):
        pos = [i for i, v in enumerate(variables)
               if (v.type == kind or kind == 'Integer' and v.type == 'Enumeration')]
        if pos:
            out.append((kind, np.array(pos, dtype=int),
                        [variables[i].valueReference for i in pos]))
    return out


class Slave:
    """One Co-Simulation FMU of the master (holds one use of the FMU file
    until :meth:`release` or garbage collection)."""

    def __init__(self, name, path, mapping=None, parameters=None, start_values=None):
        lib = self.lib = load(path)
        self._release = weakref.finalize(self, lib.release)
        self.inst = None
        self._states = {}
        try:
            self._setup(name, mapping, parameters, start_values)
        except BaseException:
            self.release()
            raise

    def _setup(self, name, mapping, parameters, start_values):
        lib = self.lib
        md = lib.md
        if md.coSimulation is None:
            raise FMULoadError(
                lib.path, "has no Co-Simulation interface; wrap a Model Exchange FMU with "
                "nfblocks.fmu_plant() and simulate the loop instead", who='cosimulate')
        funcs = lib.functions(CS)     # the binary is there and loads
        self.name = name
        self.names = names = resolve_mapping(lib, mapping)
        self.items = settable(lib, parameters, names, 'parameters') + \
            settable(lib, start_values, names, 'start_values')
        ex = lambda v: v.type in _EXCHANGED and loop_name(names, v.name) is not None  # noqa: E731
        self.in_v = [v for v in md.modelVariables if v.causality == 'input' and ex(v)]
        self.out_v = [v for v in md.modelVariables if v.causality == 'output' and ex(v)]
        self.inputs = [loop_name(names, v.name) for v in self.in_v]
        self.outputs = [loop_name(names, v.name) for v in self.out_v]
        self.in_types = [v.type for v in self.in_v]
        self.out_types = [v.type for v in self.out_v]
        self.in_discrete = np.array([_is_discrete(v) for v in self.in_v], dtype=bool)
        self.out_discrete = np.array([_is_discrete(v) for v in self.out_v], dtype=bool)
        # ModelStructure/Outputs: the variables each output depends on (None:
        # not declared, which FMI 2.0 reads as "depends on every known")
        deps = {}
        for u in md.outputs:
            if u.variable is not None:
                deps[u.variable.name] = None if u.dependencies is None else \
                    {d.name for d in u.dependencies}
        self.out_deps = [deps.get(v.name) for v in self.out_v]
        self._out_groups = _groups(self.out_v)
        self._out_real_only = all(t == 'Real' for t in self.out_types)
        self._out_vr = [v.valueReference for v in self.out_v]
        self.states_v = [d.variable.derivative for d in md.derivatives
                         if d.variable.derivative is not None]
        self.states = [loop_name(names, v.name) for v in self.states_v]
        self.variable_step = bool(md.coSimulation.canHandleVariableCommunicationStepSize)
        self.can_rollback = bool(md.coSimulation.canGetAndSetFMUstate) and \
            all(f in funcs for f in _STATE_FUNCS)
        self.set_driven([])

    # ------------------------------------------------------------ lifetime
    def begin(self, t0, extra_items):
        """A fresh or reset instance in initialization mode at ``t0``."""
        self.free_states()
        if self.inst is not None:
            try:
                self.inst.call('fmi2Reset')
            except (FMUError, KeyError):
                # no usable fmi2Reset: start from a fresh instance instead
                self.free()
        if self.inst is None:
            self.inst = Instance(self.lib, CS, self.name)
        self.inst.call('fmi2SetupExperiment', 0, 0.0, float(t0), 0, 0.0)
        self.inst.set_values(self.items + extra_items)
        self.inst.call('fmi2EnterInitializationMode')

    def end_init(self):
        self.inst.call('fmi2ExitInitializationMode')

    def free_states(self):
        """Free the FMU states taken by :meth:`save_state` (idempotent)."""
        states, self._states = self._states, {}
        inst = self.inst
        if inst is None or not inst.live[0]:
            return
        for st in states.values():
            if st:
                inst.f['fmi2FreeFMUstate'](inst.c, ctypes.byref(st))

    def free(self):
        self.free_states()
        if self.inst is not None:
            self.inst.free()
            self.inst = None

    def release(self):
        """Free the instance and give back the use of the FMU file (idempotent)."""
        self.free()
        self._release()

    # ------------------------------------------------------------ values
    def read_outputs(self):
        """The exchanged outputs as floats, in :attr:`outputs` order."""
        if self._out_real_only:
            return self.inst.get_real(self._out_vr)
        out = np.empty(len(self.out_v))
        for kind, pos, vrs in self._out_groups:
            if kind == 'Real':
                out[pos] = self.inst.get_real(vrs)
                continue
            n = len(vrs)
            buf = (ctypes.c_int * n)()
            self.inst.call('fmi2GetInteger' if kind == 'Integer' else 'fmi2GetBoolean',
                           _vr_array(vrs), n, buf)
            out[pos] = buf[:] if kind == 'Integer' else [1.0 if b else 0.0 for b in buf]
        return out

    def set_driven(self, idx):
        """Remember which inputs (indices into :attr:`in_v`) the loop drives."""
        self.driven_idx = list(idx)
        self.driven = bool(self.driven_idx)
        self.driven_names = [self.inputs[i] for i in self.driven_idx]
        self.driven_vr = [self.in_v[i].valueReference for i in self.driven_idx]
        self.driven_cont = np.array([not self.in_discrete[i] for i in self.driven_idx],
                                    dtype=bool)
        self._in_groups = _groups([self.in_v[i] for i in self.driven_idx])
        self._in_real_only = all(self.in_types[i] == 'Real' for i in self.driven_idx)

    def _integer(self, pos, value, t, kind):
        i = self.driven_idx[pos]
        v = float(value)
        name, var = self.inputs[i], self.in_v[i]
        label = repr(name) if name == var.name else f"{name!r} (FMU variable {var.name!r})"
        near = round(v) if math.isfinite(v) else None
        if near is None or abs(v - near) > 1e-9 * max(1.0, abs(v)) or \
                (kind == 'Boolean' and near not in (0, 1)) or not -2 ** 31 <= near < 2 ** 31:
            want = "0 or 1 (False or True)" if kind == 'Boolean' else \
                "an integer (within 1e-9, in the 32-bit range)"
            raise FMUValueError(
                f"cosimulate: the {var.type} input {label} of the FMU {self.name!r} "
                f"({self.lib.path!r}) must be {want}, got {v!r} at t = {t:.9g}",
                path=self.lib.path)
        return int(near)

    def set_inputs(self, values, t):
        """Set the driven inputs to ``values`` (Integer and Boolean ones
        rounded, FMUValueError naming the input for a value that is not)."""
        if self._in_real_only:
            self.inst.set_real(self.driven_vr, values)
            return
        for kind, pos, vrs in self._in_groups:
            if kind == 'Real':
                self.inst.set_real(vrs, np.asarray(values)[pos])
                continue
            n = len(vrs)
            buf = (ctypes.c_int * n)(*[self._integer(p, values[p], t, kind) for p in pos])
            self.inst.call('fmi2SetInteger' if kind == 'Integer' else 'fmi2SetBoolean',
                           _vr_array(vrs), n, buf)

    # ------------------------------------------------------------ rollback
    def save_state(self, slot):
        st = self._states.get(slot)
        if st is None:
            st = self._states[slot] = ctypes.c_void_p()
        self.inst.call('fmi2GetFMUstate', ctypes.byref(st))

    def restore_state(self, slot):
        self.inst.call('fmi2SetFMUstate', self._states[slot])




def state_map(rest, loop, slaves, X0):
    """The states of a run and where they come from.

    Parameters
    ----------
    rest : control.InterconnectedSystem
        The rest of the loop (the python-control blocks).
    loop : control.InterconnectedSystem or None
        The full loop the FMUs were taken out of, if any.
    slaves : list of Slave
    X0 : array_like or None
        As for :func:`cosimulate`: the loop's state vector (a scalar is
        broadcast); the entries of FMU states become start values of the
        matching FMU state variables.  None: the loop's ``x0`` (as
        :func:`nfblocks.simulate` takes it), else the blocks' own initial
        states and the FMUs' start values.

    Returns
    -------
    labels : list of str
        The state labels (the loop's, else the rest's followed by
        ``<fmu name><delim><state>`` for each FMU state).
    xr : ndarray
        The initial state of ``rest``.
    extra : dict
        ``{fmu name: [(ModelVariable, start value), ...]}`` from ``X0``.
    sources : list of tuple
        For each label: ``('r', index into xr)``, ``('f', (slave, value
        reference))`` or ``('nan', None)`` (an FMU state not exposed).

    Raises
    ------
    TypeError, ValueError
        ``X0`` is not an array of finite numbers of the right size, or sets
        a nonzero value for a state that no FMU state variable maps to.
    """
    delim = ct.config.defaults['iosys.state_name_delim']
    xr = np.zeros(rest.nstates)
    rpos = {lab: i for i, lab in enumerate(rest.state_labels)}
    extra = {s.name: [] for s in slaves}
    if loop is not None:
        labels = loop.state_labels
    else:
        labels = list(rest.state_labels) + [f"{s.name}{delim}{x}" for s in slaves
                                            for x in s.states]
    if X0 is None and loop is not None:
        X0 = initial_state(loop)    # as nfblocks.simulate does
    if X0 is None:              # the blocks' own initial states, FMUs' start values
        xr[:] = initial_state(rest)
    else:
        try:
            x0 = np.asarray(X0, dtype=float).ravel()
        except (TypeError, ValueError):
            raise TypeError(f"cosimulate: X0 must be an array of numbers, got "
                            f"{X0!r}") from None
        if not np.all(np.isfinite(x0)):
            bad = [lab for lab, v in zip(labels, np.broadcast_to(x0, (len(labels),)))
                   if not np.isfinite(v)] if x0.size in (1, len(labels)) else []
            raise ValueError("cosimulate: X0 must be finite, got non-finite entries"
                             + (f" for the states {bad}" if bad else f" in {X0!r}"))
        if x0.size == 1:
            x0 = np.full(len(labels), x0[0])
        if x0.size != len(labels):
            raise ValueError(
                f"cosimulate: X0 must have {len(labels)} entries (states {labels}), "
                f"got {x0.size}")
        for lab, val in zip(labels, x0):
            if lab in rpos:
                xr[rpos[lab]] = val
                continue
            for s in slaves:
                pre = s.name + delim
                if lab.startswith(pre) and lab[len(pre):] in s.states:
                    v = s.states_v[s.states.index(lab[len(pre):])]
                    extra[s.name].append((v, val))
                    break
            else:
                if val != 0:
                    raise ValueError(
                        f"cosimulate: X0 sets state {lab!r} = {val}, but no FMU state "
                        "variable maps to it (map the FMU's states, or pass start_values)")
    # where each recorded state is read from
    st_src = []
    for lab in labels:
        if lab in rpos:
            st_src.append(('r', rpos[lab]))
            continue
        src = ('nan', None)
        for s in slaves:
            pre = s.name + delim
            if lab.startswith(pre) and lab[len(pre):] in s.states:
                src = ('f', (s, s.states_v[s.states.index(lab[len(pre):])].valueReference))
        st_src.append(src)
    return labels, xr, extra, st_src
