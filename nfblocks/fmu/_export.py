"""Export a Block, or a loop of Blocks, as a standalone FMI 2.0 or 3.0 FMU.

The loop is compiled as the compiled backend compiles it (one generated
module per loop, the blocks' kernels inlined, see
:mod:`nfblocks.engine.compiled`), wrapped in one C-callable entry
``nfb_eval(which, t, x, u, a, out)``, and numba's LLVM module for that entry
is emitted as position-independent object code.  The object is linked with
a small C layer that implements the FMI functions for Model Exchange and
Co-Simulation (``export_c/nfb_core.h``, the model core and its
integrators, under ``nfb_fmi2.c`` or ``nfb_fmi3.c``), with the system C
compiler.
The binary needs neither Python, numba nor nfblocks at run time: the few
runtime symbols numba's code names (its memory manager, its error
reporting) are defined by the C layer, and an error raised inside the
compiled code becomes ``fmi2Error``.
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import control as ct

from .._checks import real
from .._version import __version__
from ._build import BuildError, _compiler, _fmi_headers_dir, _platform

__all__ = ['export', 'ExportError', 'EXPORT_KINDS']

#: What an exported FMU implements: both FMI 2.0 interfaces, or one.
EXPORT_KINDS = ('both', 'me', 'cs')

_C_DIR = Path(__file__).resolve().parent / 'export_c'
_C_LAYER = {2: 'nfb_fmi2.c', 3: 'nfb_fmi3.c'}
_VERSIONS = {2: 2, '2': 2, '2.0': 2, 3: 3, '3': 3, '3.0': 3}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?"
                   r"(\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?)*$")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*$")
#: Co-Simulation solver settings, after the loop's variables.
SOLVER_VARIABLES = (
    ('solver.step', 'the fixed step of solver.method 0 (RK4), s: a '
                    'communication step is cut into ceil(h / step) equal steps'),
    ('solver.rtol', 'relative tolerance of solver.method 1 (Dormand-Prince)'),
    ('solver.atol', 'absolute tolerance of solver.method 1 (Dormand-Prince)'),
)


class ExportError(RuntimeError):
    """A system that cannot be exported as an FMU, or an export that failed
    (the C compiler, the linker, a runtime symbol the compiled code needs
    that the C layer does not define)."""


def export(system, path, *, kind='both', fmi_version=2, params=None,
           name=None, step=1e-3, description=None, progress=True):
    """Export a Block, or an interconnect of Blocks, as a standalone FMU.

    The FMU's inputs, outputs and continuous states are the system's, with
    its signal and state names; its Real parameters are the blocks'
    run-time params (tunable, start values the blocks' defaults merged with
    ``params``), one variable per array element (``Xf[0,3]``).  Its binary
    holds the system's compiled code for this platform and needs neither
    Python nor nfblocks at run time.

    Parameters
    ----------
    system : nfblocks.Block or control.InterconnectedSystem
        A Block or a loop of Blocks and continuous-time StateSpace systems
        (summing junctions, gains) that the compiled backend runs.  Its
        open inputs become FMU inputs; its outputs FMU outputs.
    path : str or os.PathLike
        The ``.fmu`` file to write (its folder must exist; an existing
        file is replaced, only by a complete FMU).
    kind : {'both', 'me', 'cs'}, optional
        Model Exchange and Co-Simulation in one FMU (default), or one.
    fmi_version : {2, 3}, optional
        FMI 2.0 (default) or 3.0.  FMI 3.0's Co-Simulation holds the inputs
        over a step (it has no input derivatives).
    params : dict, optional
        Run-time params (as given to :func:`nfblocks.simulate`) for the
        parameters' start values; unknown names are an error.
    name : str, optional
        The model name and identifier (a C identifier; default from the
        system's name).
    step : float, optional
        The default of ``solver.step``, the Co-Simulation RK4 step (s).
    description : str, optional
        The model description's text (default: the system's name).
    progress : bool, optional
        Print one line on stderr before compiling, saying what and about
        how long (default True).

    Returns
    -------
    pathlib.Path
        The FMU written.

    Raises
    ------
    TypeError, ValueError
        For a bad argument.
    ExportError
        The system cannot be compiled or declares events, fmpy (for the FMI
        headers) or a C compiler is missing, or compiling or linking the
        binary failed.

    Notes
    -----
    A param name shared by several blocks is one FMU parameter: setting it
    sets every block's copy, as ``params=`` does in a simulation.  Where
    ``params`` set one block's copy apart (``{'g2.k': 5.0}``), each copy is
    a parameter of its own, named as ``params`` names it (``g1.k``,
    ``g2.k``).  Co-Simulation holds the inputs over a communication
    step and integrates with ``solver.method`` 0, a classical RK4 at
    ``solver.step`` (default), or 1, an error-controlled Dormand-Prince
    5(4) at ``solver.rtol`` / ``solver.atol``.  Systems with events are
    refused (FMI events are not written yet), and no directional
    derivatives are provided.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> def gain_out(t, x, u, p, y):
    ...     y[0] = p.k * u[0]
    >>> blk = nfb.Block(None, gain_out, inputs=['u'], outputs=['y'],
    ...                 params={'k': 2.0}, name='gain')
    >>> import os, tempfile
    >>> path = nfb.fmu.export(blk, os.path.join(tempfile.mkdtemp(), 'gain.fmu'),
    ...                       progress=False)
    >>> import fmpy
    >>> [(v.name, v.causality) for v in
    ...  fmpy.read_model_description(str(path)).modelVariables][:3]
    [('u', 'input'), ('y', 'output'), ('k', 'parameter')]
    """
    from ..blocks._block import Block, initial_state
    from ..engine import compiled as _compiled
    from ..engine._codecache import _record_time
    from ..engine._declared import _check_param_names
    from ..engine.hybrid import _subsystems, events_of

    if not isinstance(system, (Block, ct.InterconnectedSystem)):
        raise TypeError(f"export: system must be an nfblocks.Block or a "
                        f"control.InterconnectedSystem of them, got "
                        f"{type(system).__name__}")
    if kind not in EXPORT_KINDS:
        raise ValueError(f"export: kind must be one of {EXPORT_KINDS}, got "
                         f"{kind!r}")
    version = _VERSIONS.get(fmi_version) if not isinstance(
        fmi_version, bool) and isinstance(fmi_version, (int, str)) else None
    if version is None:
        raise ValueError(f"export: fmi_version must be 2 or 3, got "
                         f"{fmi_version!r}")
    step = real('export: step', step, positive=True)
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"export: params must be a dict, got "
                        f"{type(params).__name__}")
    path = Path(os.fspath(path))
    if path.suffix != '.fmu':
        raise ValueError(f"export: path must end in .fmu, got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"export: the folder {str(path.parent)!r} does not "
                         f"exist")
    model = _identifier(system.name if name is None else name, name is None)
    with_events = [getattr(s, 'name', '?') for s in _subsystems(system)
                   if events_of(s)]
    if with_events:
        raise ExportError(f"export: the blocks {with_events} declare events, "
                          f"which an exported FMU does not carry yet")
    if params:
        _check_param_names(system, params)
    plat, ext, cc, headers = _toolchain()      # before compiling anything
    if version == 3:
        import fmpy
        plat = fmpy.platform_tuple
    key = _shape_key(system)
    if progress:
        _announce(system, model, key)
    started = time.perf_counter()
    try:
        loop = _compiled.compile_loop(system)
    except _compiled.NotCompilable as exc:
        raise ExportError(f"export: {exc}") from None
    args0 = loop.pack(params)
    plist = _parameters(loop, args0)
    obj = _object_code(loop, args0.size)
    _record_time(key, time.perf_counter() - started)
    variables = _variables(system, loop, plist)
    guid = '{' + str(uuid.UUID(hashlib.sha256(
        obj + repr(variables).encode() + args0.tobytes()).hexdigest()[:32])) + '}'
    x0 = initial_state(system)
    header = _header(loop, args0, plist, x0, guid, kind, step)
    scalars = _scalars(system, variables, x0, plist, step)
    text = description or f'{system.name}, exported by nfblocks'
    xml = (_model_description2 if version == 2 else _model_description3)(
        model, guid, kind, text, scalars, step)
    with tempfile.TemporaryDirectory(prefix='nfb-export-') as tmp:
        tmp = Path(tmp)
        (tmp / 'nfb_model.o').write_bytes(obj)
        (tmp / 'nfb_model.h').write_text(header)
        lib = tmp / (model + ext)
        _link(tmp, lib, version, cc, headers)
        part = path.with_name(path.name + '.part')
        try:                  # an existing FMU is replaced only when complete
            with zipfile.ZipFile(part, 'w', zipfile.ZIP_DEFLATED) as zf:
                zf.writestr('modelDescription.xml', xml)
                zf.write(lib, f'binaries/{plat}/{lib.name}')
            os.replace(part, path)
        except BaseException:
            part.unlink(missing_ok=True)
            raise
    return path


def _shape_key(system):
    """A key of the system's loop shape (its signals and its blocks'
    kernels), for the record of how long its export compiled."""
    from ..blocks._block import Block, leaves

    kernels = [f"{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', '')}"
               for b in leaves(system) if isinstance(b, Block)
               for fn in b.kernels if fn]
    text = repr((system.state_labels, system.input_labels,
                 system.output_labels, kernels))
    return 'export:' + hashlib.sha256(text.encode()).hexdigest()[:16]


def _announce(system, model, key):
    """The line before compiling: what, and about how long (as the last
    export of this loop shape took; else the kernels' compile-time
    estimates, twice: the loop's module and the exported entry each
    compile every kernel inlined)."""
    from ..blocks._block import Block, leaves
    from ..engine._codecache import _estimates
    from ..engine._kernel_jobs import _estimate

    blocks = [b for b in leaves(system) if isinstance(b, Block)]
    est = _estimates()
    if key in est:
        seconds = est[key]
    else:
        kernels = {id(fn): fn for b in blocks for fn in b.kernels if fn}
        seconds = 2 * sum(_estimate(est, fn) for fn in kernels.values())
    n = len(blocks)
    print(f"nfblocks: exporting {model!r}: compiling the code of its {n} "
          f"block{'s' if n != 1 else ''} for the FMU's binary, about "
          f"{max(seconds, 1.0):.0f} s", file=sys.stderr, flush=True)


def _identifier(name, derived):
    """The model identifier: a C identifier (derived from the system's name,
    or as given)."""
    if not isinstance(name, str) or not name:
        raise TypeError(f"export: name must be a non-empty str, got {name!r}")
    if derived:
        name = re.sub(r'\W', '_', name)
        if not _IDENT.match(name):
            name = 'm_' + name
    if not _IDENT.match(name) or name.startswith('fmi2'):
        raise ValueError(f"export: name must be a C identifier not starting "
                         f"with 'fmi2' (it names the FMU's binary), got "
                         f"{name!r}")
    return name


class _Param:
    """One FMU Real parameter: its name, description, the ``args`` slots it
    writes and its start value."""

    __slots__ = ('name', 'description', 'slots', 'start')

    def __init__(self, name, description, slots, start):
        self.name, self.description = name, description
        self.slots, self.start = slots, start


def _parameters(loop, args0):
    """The FMU parameters of a compiled loop, one per element of each
    param.  A name several blocks share is one parameter that writes every
    block's copy while the copies hold the same value (python-control
    merges a loop's params so); where ``params`` set one block's copy
    apart (a name qualified by the block's, ``'g2.k'``), each copy is a
    parameter of its own under that qualified name."""
    by_name = {}
    for leaf, pname, off, shape, doc in _param_slots(loop):
        by_name.setdefault(pname, []).append((leaf, off, shape, doc))
    out = []
    for pname, entries in by_name.items():
        size = int(np.prod(entries[0][2])) if entries[0][2] else 1
        first = args0[entries[0][1]:entries[0][1] + size]
        same = all(np.array_equal(args0[off:off + size], first)
                   for _, off, _, _ in entries)
        groups = ([(pname, entries)] if same else
                  [(f'{e[0]}.{pname}', [e]) for e in entries])
        for gname, members in groups:
            shape, doc = members[0][2], members[0][3] or ''
            for k, index in enumerate(np.ndindex(*shape) if shape else [()]):
                label = gname + (f"[{','.join(map(str, index))}]"
                                 if shape else '')
                slots = [off + k for _, off, _, _ in members]
                out.append(_Param(label, doc, slots, float(args0[slots[0]])))
    return out


def _param_slots(loop):
    """``(block name, param name, offset in args, shape, description)`` of
    every param of a compiled loop, in its blocks' order."""
    out = []
    for sp in loop._specs:
        specs = getattr(sp.leaf.sys, 'param_specs', {})
        for pname, off, shape in sp.offsets:
            doc = getattr(specs.get(pname), 'doc', None)
            out.append((sp.leaf.name, pname, off, tuple(shape), doc))
    return out


def _entry(loop, na):
    """The C-callable ``nfb_eval(which, t, x, u, a, out)`` of a compiled
    loop: ``which`` 0 writes the derivatives, 1 the outputs."""
    import numba
    from numba import carray, types

    from ..engine.compiled import _quiet_ssa_check

    rhs_impl, out_impl = loop.module.rhs_impl, loop.module.out_impl
    nx, nu, ny = loop.nstates, loop.ninputs, loop.noutputs
    dbl = types.CPointer(types.double)
    sig = types.void(types.intc, types.double, dbl, dbl, dbl, dbl)

    def nfb_eval(which, t, x, u, a, out):
        if which == 0:
            rhs_impl(carray(out, nx), t, carray(x, nx), carray(a, na),
                     carray(u, nu))
        else:
            out_impl(t, carray(x, nx), carray(u, nu), carray(a, na),
                     carray(out, ny))
    with _quiet_ssa_check():
        return numba.cfunc(sig, nopython=True, error_model='numpy')(nfb_eval)


def _object_code(loop, na):
    """Position-independent object code of the loop's entry, its symbols
    hidden but ``nfb_eval``."""
    import llvmlite.binding as llvm

    entry = _entry(loop, na)
    mod = llvm.parse_assembly(entry.inspect_llvm())
    mod.get_function(entry.native_name).name = 'nfb_eval'
    for value in list(mod.functions) + list(mod.global_variables):
        if not value.is_declaration and value.linkage.name not in (
                'internal', 'private'):
            value.visibility = 'hidden'
    mod.verify()
    machine = llvm.Target.from_triple(mod.triple).create_target_machine(
        cpu='', features='', opt=2, reloc='pic', codemodel='default')
    return machine.emit_object(mod)


def _toolchain():
    """``(platform folder, library suffix, compiler command, FMI header
    folder)``, checked before anything is compiled."""
    try:
        plat, ext = _platform()
        if plat.startswith('win'):
            raise ExportError("export: building the binary with the system "
                              "C compiler is supported on Linux and macOS")
        return plat, ext, _compiler(), _fmi_headers_dir()
    except BuildError as exc:
        raise ExportError(f"export: {exc}") from None


def _link(folder, lib, version, cc, headers):
    """Compile the C layer with the loop's header and link it with the
    loop's object into ``lib``; undefined symbols are an error."""
    cmd = cc + ['-std=gnu99', '-O2', '-fPIC', '-fvisibility=hidden',
                 '-I', str(headers), '-I', str(folder), '-I', str(_C_DIR)]
    if sys.platform == 'darwin':
        cmd += ['-dynamiclib', '-Wl,-undefined,error']
    else:
        cmd += ['-shared', '-Wl,--no-undefined']
    cmd += [str(_C_DIR / _C_LAYER[version]), str(folder / 'nfb_model.o'),
            '-o', str(lib), '-lm']
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise ExportError(f"export: could not run the C compiler "
                          f"{cmd[0]!r}: {exc}") from None
    if proc.returncode != 0:
        raise ExportError(
            f"export: building the FMU's binary failed (exit "
            f"{proc.returncode}); an 'undefined reference' names a runtime "
            f"symbol of the compiled code the C layer does not define:\n"
            f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}")


def _c_double(v):
    if np.isnan(v):
        return 'NAN'
    if np.isinf(v):
        return 'INFINITY' if v > 0 else '-INFINITY'
    return repr(float(v))


def _c_array(ctype, name, values):
    values = list(values) or ['0']
    body = ',\n    '.join(', '.join(values[i:i + 6])
                          for i in range(0, len(values), 6))
    return f"static const {ctype} {name}[{len(values)}] = {{\n    {body}\n}};"


def _header(loop, args0, plist, x0, guid, kind, step):
    """``nfb_model.h``: the sizes, defaults and parameter slots the C layer
    reads."""
    first, slots = [0], []
    for p in plist:
        slots.extend(p.slots)
        first.append(len(slots))
    return '\n'.join([
        '/* Generated by nfblocks.fmu.export (do not edit). */',
        f'#define NFB_GUID "{guid}"',
        f'#define NFB_NX {loop.nstates}',
        f'#define NFB_NU {loop.ninputs}',
        f'#define NFB_NY {loop.noutputs}',
        f'#define NFB_NA {args0.size}',
        f'#define NFB_NP {len(plist)}',
        f'#define NFB_ME {int(kind in ("both", "me"))}',
        f'#define NFB_CS {int(kind in ("both", "cs"))}',
        f'#define NFB_STEP {step!r}',
        _c_array('double', 'nfb_args0', [_c_double(v) for v in args0]),
        _c_array('double', 'nfb_x0', [_c_double(v) for v in x0]),
        _c_array('int', 'nfb_param_first', [str(k) for k in first]),
        _c_array('int', 'nfb_param_slots', [str(k) for k in slots]),
        ''])


def _legal(labels, what):
    """FMI names (structured naming) for ``labels``: each as it is where it
    is legal, else with every other character replaced by ``_``; the
    original goes into the description."""
    out, seen = [], set()
    for label in labels:
        new = label if _NAME.match(label) else re.sub(
            r'[^A-Za-z0-9_\[\],.]', '_', label)
        if not _NAME.match(new):
            new = f'{what}_{len(out)}'
        base, k = new, 1
        while new in seen:
            new, k = f'{base}_{k}', k + 1
        seen.add(new)
        out.append(new)
    return out


def _variables(system, loop, plist):
    """``[(name, description)]`` of the Real variables in value-reference
    order: states, derivatives, inputs, outputs, parameters, solver
    settings."""
    states = _legal(system.state_labels, 'x')
    inputs = _legal(system.input_labels, 'u')
    outputs = _legal(system.output_labels, 'y')
    taken = set(states) | set(inputs) | set(outputs)
    params = _legal([p.name for p in plist], 'p')
    clash = taken.intersection(params)
    if clash:
        raise ExportError(f"export: the names {sorted(clash)} are both "
                          f"signals and params of {system.name!r}")

    def said(new, old, what):
        return what if new == old else f"{what} ({old})"
    return ([(n, said(n, o, 'state')) for n, o in
             zip(states, system.state_labels)] +
            [(f'der({n})', f'derivative of {n}') for n in states] +
            [(n, said(n, o, 'input')) for n, o in
             zip(inputs, system.input_labels)] +
            [(n, said(n, o, 'output')) for n, o in
             zip(outputs, system.output_labels)] +
            [(n, p.description) for n, p in zip(params, plist)] +
            list(SOLVER_VARIABLES))


class _Scalar:
    """One FMU variable, whatever the FMI version: its name, description,
    value reference (Float64 order), causality, variability, initial,
    start, and for a derivative the index of its state."""

    __slots__ = ('name', 'description', 'vr', 'causality', 'variability',
                 'initial', 'start', 'state')

    def __init__(self, name, description, vr, causality, variability,
                 initial=None, start=None, state=None):
        self.name, self.description, self.vr = name, description, vr
        self.causality, self.variability = causality, variability
        self.initial, self.start, self.state = initial, start, state

    def attributes(self):
        """The XML attributes both FMI versions write alike."""
        attrs = {'name': self.name, 'valueReference': str(self.vr),
                 'description': self.description,
                 'causality': self.causality,
                 'variability': self.variability}
        if self.initial:
            attrs['initial'] = self.initial
        return attrs


def _scalars(system, variables, x0, plist, step):
    """The Float64 variables, in value-reference order (see
    :func:`_variables`)."""
    nx, nu, ny = system.nstates, system.ninputs, system.noutputs
    vr_p = 2 * nx + nu + ny
    vr_s = vr_p + len(plist)
    solver_starts = (step, 1e-6, 1e-8)
    out = []
    for vr, (name, text) in enumerate(variables):
        if vr < nx:
            v = _Scalar(name, text, vr, 'local', 'continuous', 'exact',
                        float(x0[vr]))
        elif vr < 2 * nx:
            v = _Scalar(name, text, vr, 'local', 'continuous', 'calculated',
                        state=vr - nx)
        elif vr < 2 * nx + nu:
            v = _Scalar(name, text, vr, 'input', 'continuous', None, 0.0)
        elif vr < vr_p:
            v = _Scalar(name, text, vr, 'output', 'continuous', 'calculated')
        elif vr < vr_s:
            v = _Scalar(name, text, vr, 'parameter', 'tunable', 'exact',
                        plist[vr - vr_p].start)
        else:
            v = _Scalar(name, text, vr, 'parameter', 'fixed', 'exact',
                        solver_starts[vr - vr_s])
        out.append(v)
    return out


_METHOD_TEXT = ('Co-Simulation integrator: 0 RK4 at solver.step, 1 '
                'Dormand-Prince 5(4) at solver.rtol, solver.atol')


def _root(version, model, guid, text):
    return ET.Element('fmiModelDescription', {
        'fmiVersion': version, 'modelName': model,
        ('guid' if version == '2.0' else 'instantiationToken'): guid,
        'description': text, 'generationTool': f'nfblocks {__version__}',
        'variableNamingConvention': 'structured'})


def _interfaces(root, version, model, kind, step):
    """The ModelExchange and CoSimulation elements (FMI 3.0 spells
    ``FMUState`` and ``Derivatives``; only FMI 2.0 interpolates inputs),
    and the default experiment."""
    state = 'FMUstate' if version == '2.0' else 'FMUState'
    common = {'modelIdentifier': model, f'canGetAndSet{state}': 'true',
              f'canSerialize{state}': 'true',
              ('providesDirectionalDerivative' if version == '2.0' else
               'providesDirectionalDerivatives'): 'false'}
    if kind in ('both', 'me'):
        ET.SubElement(root, 'ModelExchange', common)
    if kind in ('both', 'cs'):
        cs = dict(common, canHandleVariableCommunicationStepSize='true')
        if version == '2.0':
            cs.update(canInterpolateInputs='true', maxOutputDerivativeOrder='0')
        ET.SubElement(root, 'CoSimulation', cs)
    ET.SubElement(root, 'DefaultExperiment', {
        'startTime': '0.0', 'stepSize': repr(step)})


def _text(root):
    ET.indent(root)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' +
            ET.tostring(root, encoding='unicode') + '\n')


def _model_description2(model, guid, kind, text, scalars, step):
    """The FMI 2.0 ``modelDescription.xml`` text."""
    root = _root('2.0', model, guid, text)
    root.set('numberOfEventIndicators', '0')
    _interfaces(root, '2.0', model, kind, step)
    mv = ET.SubElement(root, 'ModelVariables')
    for v in scalars:
        el = ET.SubElement(mv, 'ScalarVariable', v.attributes())
        real = {} if v.start is None else {'start': repr(v.start)}
        if v.state is not None:
            real['derivative'] = str(v.state + 1)      # 1-based index
        ET.SubElement(el, 'Real', real)
    el = ET.SubElement(mv, 'ScalarVariable', {
        'name': 'solver.method', 'valueReference': '0',
        'description': _METHOD_TEXT, 'causality': 'parameter',
        'variability': 'fixed', 'initial': 'exact'})
    ET.SubElement(el, 'Integer', {'start': '0', 'min': '0', 'max': '1'})
    ms = ET.SubElement(root, 'ModelStructure')
    index = {v.vr: k + 1 for k, v in enumerate(scalars)}
    outputs = [v for v in scalars if v.causality == 'output']
    ders = [v for v in scalars if v.state is not None]
    for tag, group in (('Outputs', outputs), ('Derivatives', ders),
                       ('InitialUnknowns', sorted(
                           ders + outputs, key=lambda v: v.vr))):
        if group:
            el = ET.SubElement(ms, tag)
            for v in group:
                ET.SubElement(el, 'Unknown', {'index': str(index[v.vr])})
    return _text(root)


def _model_description3(model, guid, kind, text, scalars, step):
    """The FMI 3.0 ``modelDescription.xml`` text (value references are
    unique across types: ``solver.method`` and ``time`` follow the Float64
    variables)."""
    root = _root('3.0', model, guid, text)
    _interfaces(root, '3.0', model, kind, step)
    mv = ET.SubElement(root, 'ModelVariables')
    end = len(scalars)
    ET.SubElement(mv, 'Float64', {
        'name': 'time', 'valueReference': str(end + 1),
        'causality': 'independent', 'variability': 'continuous',
        'description': 'time'})
    for v in scalars:
        attrs = v.attributes()
        if v.start is not None:
            attrs['start'] = repr(v.start)
        if v.state is not None:
            attrs['derivative'] = str(v.state)     # the state's reference
        ET.SubElement(mv, 'Float64', attrs)
    ET.SubElement(mv, 'Int32', {
        'name': 'solver.method', 'valueReference': str(end),
        'description': _METHOD_TEXT, 'causality': 'parameter',
        'variability': 'fixed', 'initial': 'exact', 'start': '0',
        'min': '0', 'max': '1'})
    ms = ET.SubElement(root, 'ModelStructure')
    outputs = [v for v in scalars if v.causality == 'output']
    ders = [v for v in scalars if v.state is not None]
    for tag, group in (('Output', outputs),
                       ('ContinuousStateDerivative', ders),
                       ('InitialUnknown', sorted(ders + outputs,
                                                 key=lambda v: v.vr))):
        for v in group:
            ET.SubElement(ms, tag, {'valueReference': str(v.vr)})
    return _text(root)
