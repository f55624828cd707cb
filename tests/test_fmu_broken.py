"""Broken FMUs and bad inputs: every loading failure is an FMULoadError
naming the file and the problem and leaves no extracted folder behind;
archive members outside the extraction folder are refused; values given for
the FMU are checked; non-finite results stop a run; an FMU that asks to
terminate ends a co-simulation cleanly; FMU blocks copy and pickle."""

import copy
import ctypes
import gc
import os
import pickle
import shutil
import signal
import subprocess
import tempfile
import warnings
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')
CC = shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')
if CC is None:
    pytest.skip('no C compiler', allow_module_level=True)

import control as ct                                      # noqa: E402

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402
from nfblocks.engine.simulation import SimulationDiverged  # noqa: E402

ARM_INPUTS = ['tau[0]', 'tau[1]', 'tau_d[0]', 'tau_d[1]']

# --------------------------------------------------------------- test FMU
# A one-state FMU with knobs: der(x) = a x + u + ud; y = 2 x.  Parameters:
# nan_after (from that time on the derivative is NaN, returned with fmi2OK),
# t_stop (fmi2DoStep stops there and asks to terminate; at or before the
# start time fmi2NewDiscreteStates asks to terminate), u_max (fmi2SetReal of
# a larger |u| fails and leaves the instance in its error state, where every
# later call fails).  ud is a discrete Real input (fmi2SetReal refuses it in
# continuous-time mode: it may change in initialization and event mode), ni
# an Integer input, nout = 2 ni an Integer output, bi a Boolean input.
KNOBS_GUID = '{7b3f0c1e-5a2d-4c11-9e7a-0000000b0b0b}'

KNOBS_C = r'''
#include <math.h>
#include <string.h>
#include "fmi2Functions.h"
enum { VR_X, VR_DERX, VR_U, VR_UD, VR_Y, VR_A, VR_NAN_AFTER, VR_T_STOP, VR_U_MAX, N_R };
typedef struct {
    double r[N_R]; int ni, bi; double t; int cs, initialized, terminated, broken, event_mode;
    const fmi2CallbackFunctions *cb; char name[64];
} M;
static fmi2Status fail(M *m, const char *msg) {
    m->broken = 1;
    m->cb->logger(m->cb->componentEnvironment, m->name, fmi2Error, "logStatusError", msg);
    return fmi2Error; }
#define ALIVE(m) if ((m)->broken) return fmi2Error
static double der(const M *m) {
    if (m->t >= m->r[VR_NAN_AFTER]) return NAN;
    return m->r[VR_A] * m->r[VR_X] + m->r[VR_U] + m->r[VR_UD]; }
static void defaults(M *m) {
    m->r[VR_X] = 1.0; m->r[VR_A] = -1.0; m->r[VR_NAN_AFTER] = 1e300; m->r[VR_T_STOP] = 1e300;
    m->r[VR_U_MAX] = 1e6; }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String s[])
{ (void)c; (void)l; (void)n; (void)s; return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m; (void)loc; (void)vis; (void)log;
    if (strcmp(guid, "GUID") != 0) return NULL;
    m = (M *)cb->allocateMemory(1, sizeof(M));
    m->cb = cb; strncpy(m->name, name, 63); m->cs = type == fmi2CoSimulation; defaults(m);
    return m; }
void fmi2FreeInstance(fmi2Component c) { M *m = (M *)c; m->cb->freeMemory(m); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e)
{ M *m = (M *)c; (void)a; (void)b; (void)d; (void)e; ALIVE(m); m->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ALIVE((M *)c); return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { M *m = (M *)c; ALIVE(m); m->initialized = 1; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    M *m = (M *)c; const fmi2CallbackFunctions *cb = m->cb; char name[64]; int cs = m->cs;
    memcpy(name, m->name, 64); memset(m, 0, sizeof(M));
    m->cb = cb; m->cs = cs; memcpy(m->name, name, 64); defaults(m);
    return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real val[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) {
        if (vr[i] >= N_R) return fail(m, "fmi2GetReal: bad value reference");
        val[i] = vr[i] == VR_DERX ? der(m) : vr[i] == VR_Y ? 2.0 * m->r[VR_X] : m->r[vr[i]]; }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real val[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) {
        if (vr[i] >= N_R || vr[i] == VR_DERX || vr[i] == VR_Y) return fail(m, "fmi2SetReal: bad value reference");
        if (vr[i] == VR_UD && m->initialized && !m->cs && !m->event_mode)
            return fail(m, "fmi2SetReal: the discrete input ud cannot be set in continuous-time mode");
        if (vr[i] == VR_U && fabs(val[i]) > m->r[VR_U_MAX]) return fail(m, "fmi2SetReal: u is out of range");
        m->r[vr[i]] = val[i]; }
    return fmi2OK; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) { if (vr[i] > 1) return fail(m, "bad vr"); v[i] = vr[i] ? 2 * m->ni : m->ni; }
    return fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fail(m, "bad vr"); m->ni = v[i]; }
    return fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fail(m, "bad vr"); v[i] = m->bi; }
    return fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    M *m = (M *)c; size_t i; ALIVE(m);
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fail(m, "bad vr"); m->bi = v[i]; }
    return fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { ALIVE((M *)c); ((M *)c)->event_mode = 1; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    M *m = (M *)c; ALIVE(m); memset(e, 0, sizeof(*e));
    if (m->t >= m->r[VR_T_STOP]) e->terminateSimulation = fmi2True;
    return fmi2OK; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ALIVE((M *)c); ((M *)c)->event_mode = 0; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *e, fmi2Boolean *t)
{ M *m = (M *)c; (void)a; ALIVE(m); *e = fmi2False; *t = m->t >= m->r[VR_T_STOP]; return fmi2OK; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { M *m = (M *)c; ALIVE(m); m->t = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ M *m = (M *)c; (void)n; ALIVE(m); m->r[VR_X] = x[0]; return fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{ M *m = (M *)c; (void)n; ALIVE(m); dx[0] = der(m); return fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)c; (void)z; (void)n; return fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ M *m = (M *)c; (void)n; ALIVE(m); x[0] = m->r[VR_X]; return fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; x[0] = 1.0; (void)n; return fmi2OK; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean nsp) {
    /* explicit Euler, sub-steps of at most 1e-4 s; stops at t_stop and asks to terminate */
    M *m = (M *)c; double end = t + H, h; int i, n; (void)nsp; ALIVE(m);
    if (end > m->r[VR_T_STOP] + 1e-12) end = m->r[VR_T_STOP];
    n = (int)ceil((end - t) / 1e-4 - 1e-9); if (n < 1) n = 1; h = (end - t) / n;
    for (i = 0; i < n; i++) { double d = der(m); m->r[VR_X] += h * d; m->t = t + (i + 1) * h; }
    if (end < t + H) {
        m->terminated = 1;
        m->cb->logger(m->cb->componentEnvironment, m->name, fmi2Discard, "logStatusDiscard",
                      "t_stop reached: the simulation should end");
        return fmi2Discard; }
    return fmi2OK; }
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ M *m = (M *)c; if (k != fmi2LastSuccessfulTime) return fmi2Error; *v = m->t; return fmi2OK; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ M *m = (M *)c; if (k != fmi2Terminated) return fmi2Error; *v = m->terminated; return fmi2OK; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { (void)c; (void)k; (void)v; return fmi2Error; }
'''.replace('"GUID"', '"' + KNOBS_GUID + '"')

KNOBS_MD = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Knobs" guid="{KNOBS_GUID}"
  generationTool="nfblocks tests" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="knobs" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="knobs" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="local" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="ud" valueReference="3" causality="input" variability="discrete"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="a" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="-1"/></ScalarVariable>
    <ScalarVariable name="nan_after" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="t_stop" valueReference="7" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="u_max" valueReference="8" causality="parameter" variability="fixed" initial="exact"><Real start="1e6"/></ScalarVariable>
    <ScalarVariable name="ni" valueReference="0" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="nout" valueReference="1" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="bi" valueReference="0" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="5" dependencies="1"/><Unknown index="11" dependencies="10"/></Outputs>
    <Derivatives><Unknown index="2" dependencies="1 3 4"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="5"/><Unknown index="11"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


@pytest.fixture(scope='module')
def knobs_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('knobs'), 'knobs', KNOBS_C,
                       KNOBS_MD)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """A temporary folder of this test's own, where the FMUs are extracted
    (so that the check for leftovers sees nothing of other processes)."""
    d = tmp_path / 'tmp'
    d.mkdir()
    monkeypatch.setattr(tempfile, 'tempdir', str(d))
    return d


def _leftovers(folder):
    gc.collect()
    return sorted(os.listdir(folder))


def _mapped(name):
    """How many memory mappings of this process name ``name`` (0 off Linux)."""
    try:
        with open('/proc/self/maps') as f:
            return sum(name in line for line in f)
    except OSError:      # pragma: no cover - not Linux
        return 0


def _copy_fmu(src, dst):
    """A copy under another name: loaded afresh (not shared with other tests)."""
    shutil.copyfile(src, dst)
    return dst


def _edited(src, dst, replace=None, drop=None, add=None):
    """A copy of the FMU ``src`` with text replaced in modelDescription.xml,
    members dropped (``drop(name) -> bool``) and members added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, 'w') as zout:
        for item in zin.infolist():
            if drop is not None and drop(item.filename):
                continue
            data = zin.read(item.filename)
            if item.filename == 'modelDescription.xml' and replace:
                text = data.decode()
                for old, new in replace.items():
                    assert old in text, old
                    text = text.replace(old, new)
                data = text.encode()
            zout.writestr(item, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


def _md_of(fmu):
    with zipfile.ZipFile(fmu) as zf:
        return zf.read('modelDescription.xml').decode()


def _element(text, tag):
    start = text.index(f'<{tag}')
    end = text.index(f'</{tag}>') + len(f'</{tag}>')
    return text[start:end]


def _rest():
    """A static PD law on the arm's signals (the rest of a co-simulated loop)."""
    def out(t, x, u, params=None):
        return -50.0 * u[:2] - 10.0 * u[2:]
    return ct.NonlinearIOSystem(None, out, inputs=['q[0]', 'q[1]', 'dq[0]', 'dq[1]'],
                                outputs=['tau[0]', 'tau[1]'], name='ctrl')


def _knobs_rest(gain=-0.5):
    return ct.NonlinearIOSystem(None, lambda t, x, u, p: gain * u, inputs=['y'],
                                outputs=['u'], name='ctrl')


# ------------------------------------------------------ broken FMU files
def _write(path, data):
    path.write_bytes(data)
    return path


def _zip(path, members):
    with zipfile.ZipFile(path, 'w') as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _case_missing(arm, tmp):
    return tmp / 'nope' / 'arm.fmu', 'does not exist'


def _case_not_zip(arm, tmp):
    return _write(tmp / 'text.fmu', b'this is not a zip file\n'), 'not a zip archive'


def _case_empty(arm, tmp):
    return _write(tmp / 'empty.fmu', b''), 'not a zip archive'


def _case_no_md(arm, tmp):
    return _zip(tmp / 'nomd.fmu', {'binaries/readme.txt': 'x'}), 'no modelDescription.xml'


def _case_md_in_folder(arm, tmp):
    return (_zip(tmp / 'nested.fmu', {'arm/modelDescription.xml': _md_of(arm)}),
            'zip the contents of that folder')


def _case_broken_xml(arm, tmp):
    return (_zip(tmp / 'badxml.fmu', {'modelDescription.xml': '<?xml version="1.0"?>\n'
                                      '<fmiModelDescription fmiVersion="2.0" '}),
            'not well-formed XML')


def _case_invalid_md(arm, tmp):
    return (_zip(tmp / 'invalid.fmu', {'modelDescription.xml':
                                       '<?xml version="1.0"?><fmiModelDescription '
                                       'fmiVersion="2.0"><Foo/></fmiModelDescription>'}),
            "invalid modelDescription.xml")


def _case_fmi1(arm, tmp):
    md = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="1.0" modelName="m" '
          'modelIdentifier="m" guid="{0}" numberOfContinuousStates="0" '
          'numberOfEventIndicators="0"><ModelVariables/></fmiModelDescription>')
    return _zip(tmp / 'fmi1.fmu', {'modelDescription.xml': md}), 'FMI 1.0'


def _case_zip_slip_parent(arm, tmp):
    return (_edited(arm, tmp / 'slip.fmu', add={'../evil.txt': 'gotcha'}),
            "'../evil.txt', which points outside")


def _case_zip_slip_deep(arm, tmp):
    return (_edited(arm, tmp / 'slip2.fmu', add={'resources/../../evil.txt': 'gotcha'}),
            'points outside')


def _case_zip_slip_absolute(arm, tmp):
    return (_edited(arm, tmp / 'slip3.fmu', add={str(tmp / 'evil.txt'): 'gotcha'}),
            'points outside')


def _case_zip_slip_backslash(arm, tmp):
    return (_edited(arm, tmp / 'slip4.fmu', add={'..\\evil.txt': 'gotcha'}),
            'backslash')


def _case_no_binary(arm, tmp):
    return (_edited(arm, tmp / 'nobin.fmu', drop=lambda n: n.startswith('binaries/')),
            'no binary for this platform')


def _case_other_platform(arm, tmp):
    other = 'aarch64-darwin' if fmpy.platform != 'aarch64-darwin' else 'x86_64-linux'
    ext = fmpy.sharedLibraryExtension
    return (_edited(arm, tmp / 'otherbin.fmu', drop=lambda n: n.startswith('binaries/'),
                    add={f'binaries/{other}/nfblocks_arm2{ext}': b'\0'}),
            f"binaries for ['{other}']")


def _case_garbage_binary(arm, tmp):
    ext = fmpy.sharedLibraryExtension
    lib = f'binaries/{fmpy.platform}/nfblocks_arm2{ext}'
    return (_edited(arm, tmp / 'garbage.fmu', drop=lambda n: n == lib,
                    add={lib: b'not a shared library'}),
            'cannot be loaded')


def _case_bad_identifier(arm, tmp):
    return (_edited(arm, tmp / 'ident.fmu', replace={
        'modelIdentifier="nfblocks_arm2"': 'modelIdentifier="../../nfblocks_arm2"'}),
        'invalid modelIdentifier')


def _case_folder_without_md(arm, tmp):
    d = tmp / 'folder'
    d.mkdir()
    (d / 'readme.txt').write_text('x')
    return d, 'folder without modelDescription.xml'


LOAD_CASES = [_case_missing, _case_not_zip, _case_empty, _case_no_md, _case_md_in_folder,
              _case_broken_xml, _case_invalid_md, _case_fmi1, _case_zip_slip_parent,
              _case_zip_slip_deep, _case_zip_slip_absolute, _case_zip_slip_backslash,
              _case_no_binary, _case_other_platform, _case_garbage_binary,
              _case_bad_identifier, _case_folder_without_md]


@pytest.mark.parametrize('case', LOAD_CASES, ids=lambda c: c.__name__[6:])
@pytest.mark.parametrize('entry', ['fmu_plant', 'cosimulate'])
def test_loading_failure(arm_fmu, tmp_path, private_tmp, case, entry):
    path, phrase = case(arm_fmu, tmp_path)
    with pytest.raises(nfmu.FMULoadError) as info:
        if entry == 'fmu_plant':
            nfmu.fmu_plant(path)
        else:
            nfmu.cosimulate(path, _rest(), 0.1, 0.01)
    err = info.value
    assert isinstance(err, nfmu.FMUError) and isinstance(err, ValueError)
    assert phrase in str(err)
    assert str(path) in str(err) and err.path == str(path)
    assert _leftovers(private_tmp) == []
    # nothing was written outside the extraction folder
    assert not (tmp_path / 'evil.txt').exists()
    assert not (private_tmp / 'evil.txt').exists()


@pytest.mark.parametrize('what', [3, None, ['a.fmu']])
def test_path_of_the_wrong_type(what):
    with pytest.raises(nfmu.FMULoadError, match='must be a str or path-like'):
        nfmu.fmu_plant(what)


def test_missing_export(arm_fmu, tmp_path, private_tmp):
    """A binary that loads but lacks the FMI functions."""
    src = tmp_path / 'empty.c'
    src.write_text('int nothing_here = 1;\n')
    so = tmp_path / f'empty{fmpy.sharedLibraryExtension}'
    subprocess.run([CC, '-shared', '-fPIC', str(src), '-o', str(so)], check=True)
    lib = f'binaries/{fmpy.platform}/nfblocks_arm2{fmpy.sharedLibraryExtension}'
    path = _edited(arm_fmu, tmp_path / 'noexport.fmu', drop=lambda n: n == lib,
                   add={lib: so.read_bytes()})
    with pytest.raises(nfmu.FMULoadError, match=r'does not export fmi2\w+') as info:
        nfmu.fmu_plant(path)
    assert str(path) in str(info.value)
    assert _leftovers(private_tmp) == []


def test_missing_interface(arm_fmu, tmp_path, private_tmp):
    text = _md_of(arm_fmu)
    cs_only = _edited(arm_fmu, tmp_path / 'cs.fmu', replace={_element(text, 'ModelExchange'): ''})
    me_only = _edited(arm_fmu, tmp_path / 'me.fmu', replace={_element(text, 'CoSimulation'): ''})
    with pytest.raises(nfmu.FMULoadError, match='no Model Exchange interface') as info:
        nfmu.fmu_plant(cs_only)
    assert str(cs_only) in str(info.value)
    with pytest.raises(nfmu.FMULoadError, match='no Co-Simulation interface') as info:
        nfmu.cosimulate(me_only, _rest(), 0.1, 0.01)
    assert str(me_only) in str(info.value)
    # each works with the interface it has
    assert nfmu.fmu_plant(me_only).nstates == 4
    resp = nfmu.cosimulate(cs_only, _rest(), 0.1, 0.01)
    assert resp.success
    assert _leftovers(private_tmp) == []


def test_failing_event_indicators_leave_nothing(arm_fmu, tmp_path, private_tmp):
    """An FMU whose fmi2GetEventIndicators fails: the run stops naming the
    call, and the block, once gone, leaves no extraction folder."""
    path = _edited(arm_fmu, tmp_path / 'ev.fmu', replace={
        'numberOfEventIndicators="0"': 'numberOfEventIndicators="2"'})
    plant = nfmu.fmu_plant(path)
    with pytest.raises(nfmu.FMUCallError, match='fmi2GetEventIndicators'):
        nfb.simulate(plant, 0.1, inputs=np.zeros(plant.ninputs))
    del plant
    gc.collect()
    assert _leftovers(private_tmp) == []


def test_failed_initialization_leaves_nothing(arm_fmu, tmp_path, private_tmp):
    path = _copy_fmu(arm_fmu, tmp_path / 'arm.fmu')
    with pytest.raises(nfmu.FMUCallError) as info:
        nfmu.fmu_plant(path, parameters={'m2': -1.0})
    assert info.value.function == 'fmi2ExitInitializationMode'
    assert str(path) in str(info.value)
    assert _leftovers(private_tmp) == []


def _guid_of(fmu):
    return _md_of(fmu).split('guid="')[1].split('"')[0]


OTHER_GUID = '{00000000-0000-0000-0000-0000000000ff}'


def test_instantiation_refused(arm_fmu, tmp_path, private_tmp):
    """The binary refuses another guid: fmi2Instantiate returns NULL."""
    path = _edited(arm_fmu, tmp_path / 'guid.fmu',
                   replace={f'guid="{_guid_of(arm_fmu)}"': f'guid="{OTHER_GUID}"'})
    for call in (lambda: nfmu.fmu_plant(path), lambda: nfmu.cosimulate(path, _rest(), 0.1, 0.01,
                                                       mapping=nfmu.BUNDLED_MAPPING)):
        with pytest.raises(nfmu.FMUCallError) as info:
            call()
        err = info.value
        assert err.function == 'fmi2Instantiate'
        assert str(err).startswith('fmi2Instantiate returned NULL')
        assert 'GUID mismatch' in str(err) and str(path) in str(err)
    assert _leftovers(private_tmp) == []


def test_extracted_folder_lives_as_long_as_its_blocks(arm_fmu, tmp_path, private_tmp):
    path = _copy_fmu(arm_fmu, tmp_path / 'arm.fmu')
    a = nfmu.fmu_plant(path)
    b = nfmu.fmu_plant(path, name='b')
    folders = _leftovers(private_tmp)
    assert len(folders) == 1 and folders[0].startswith('nfblocks-fmu-')   # shared
    a.fmu.free()
    assert _leftovers(private_tmp) == folders          # b still uses it
    x = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(b._rhs(0.0, x, np.zeros(4))[2:],
                               nfb.TwoLinkArm().forward_dynamics(x[:2], x[2:], np.zeros(2)),
                               rtol=1e-12)
    assert _mapped(folders[0]) > 0
    del b
    assert _leftovers(private_tmp) == []               # garbage-collected: removed
    assert _mapped(folders[0]) == 0                    # and its binary unloaded
    # a co-simulation gives the file back when it ends
    nfmu.cosimulate(path, _rest(), 0.05, 0.01)
    assert _leftovers(private_tmp) == []
    master = nfmu.Cosimulation(path, _rest(), step=0.01)
    assert len(_leftovers(private_tmp)) == 1
    master.close()
    assert _leftovers(private_tmp) == []
    with pytest.raises(RuntimeError, match='closed'):
        master.run(0.05)


# ------------------------------------------------------------- values
@pytest.mark.parametrize('value, phrase', [
    (float('nan'), 'must be finite'), (float('inf'), 'must be finite'),
    (True, 'must be a real number'), ('0.8', 'must be a real number'),
    (None, 'must be a real number'), ([0.8], 'must be a real number')])
def test_bad_parameter_values_are_refused(arm_fmu, tmp_path, private_tmp, value, phrase):
    path = _copy_fmu(arm_fmu, tmp_path / 'arm.fmu')
    for call in (lambda: nfmu.fmu_plant(path, parameters={'m2': value}),
                 lambda: nfmu.fmu_plant(path, start_values={'q[0]': value}),
                 lambda: nfmu.cosimulate(path, _rest(), 0.1, 0.01, parameters={'m2': value})):
        with pytest.raises(nfmu.FMUValueError, match=phrase) as info:
            call()
        assert isinstance(info.value, ValueError)
        assert "'m2'" in str(info.value) or "'q[0]'" in str(info.value)
    assert _leftovers(private_tmp) == []


def test_typed_values_are_checked(knobs_fmu):
    with pytest.raises(nfmu.FMUValueError, match=r"'ni'.*Integer.*integer"):
        nfmu.fmu_plant(knobs_fmu, start_values={'ni': 1.5})
    with pytest.raises(nfmu.FMUValueError, match=r"'ni'.*Integer"):
        nfmu.fmu_plant(knobs_fmu, start_values={'ni': True})
    with pytest.raises(nfmu.FMUValueError, match=r"'bi'.*Boolean"):
        nfmu.fmu_plant(knobs_fmu, start_values={'bi': 'false'})
    with pytest.raises(nfmu.FMUValueError, match=r"'ni'.*32-bit"):
        nfmu.fmu_plant(knobs_fmu, start_values={'ni': 2 ** 40})
    # accepted values reach the FMU: nout = 2 ni
    plant = nfmu.fmu_plant(knobs_fmu, start_values={'ni': 3.0, 'bi': 1})
    out, vr = (ctypes.c_int * 1)(), (ctypes.c_uint * 1)(1)
    assert plant.fmu.f['fmi2GetInteger'](plant.fmu.c, vr, 1, out) == 0
    assert out[0] == 2 * 3


def test_nan_parameter_no_longer_spins(knobs_fmu):
    """A NaN parameter used to make simulate spin for ever and cosimulate
    report success with all-NaN results: refused before the FMU sees it."""
    with pytest.raises(nfmu.FMUValueError, match=r"'a'.*must be finite, got nan"):
        nfmu.fmu_plant(knobs_fmu, parameters={'a': float('nan')})
    with pytest.raises(nfmu.FMUValueError, match=r"'a'.*must be finite, got nan"):
        nfmu.cosimulate(knobs_fmu, _knobs_rest(), 1.0, 0.01, parameters={'a': float('nan')})


# -------------------------------------------------- non-finite results
class _Deadline:
    """Fail instead of hanging: SIGALRM after ``seconds``."""

    def __init__(self, seconds):
        self.seconds = seconds

    def __enter__(self):
        if not hasattr(signal, 'SIGALRM'):       # pragma: no cover - Windows
            return self

        def boom(signum, frame):
            raise TimeoutError(f'still running after {self.seconds} s')
        self.old = signal.signal(signal.SIGALRM, boom)
        signal.alarm(self.seconds)
        return self

    def __exit__(self, *exc):
        if hasattr(signal, 'SIGALRM'):
            signal.alarm(0)
            signal.signal(signal.SIGALRM, self.old)


@pytest.mark.parametrize('nan_after', [0.0, 0.3])
def test_non_finite_derivatives_stop_a_model_exchange_run(knobs_fmu, nan_after):
    """From t = 0 the solver used to spin for ever; later it failed with a
    step-size message: now the block stops the run, naming the state."""
    plant = nfmu.fmu_plant(knobs_fmu, parameters={'nan_after': nan_after})
    loop = ct.interconnect([plant, _knobs_rest()], inputs=[], outputs=['y'])
    with _Deadline(60), warnings.catch_warnings():
        warnings.simplefilter('ignore', nfb.BackendNotice)
        with pytest.raises(SimulationDiverged, match='non-finite derivatives') as info:
            nfb.simulate(loop, 1.0, X0=plant.x0)
    err = info.value
    assert err.signals == ['x']
    assert err.time >= nan_after and err.time < 1.0
    assert str(knobs_fmu) in str(err)


def test_non_finite_outputs_stop_a_co_simulation(knobs_fmu, private_tmp):
    nan_after, step = 0.3, 0.01
    with pytest.raises(SimulationDiverged, match=r"non-finite outputs.*\['y'\]") as info:
        nfmu.cosimulate(knobs_fmu, _knobs_rest(), 1.0, step,
                        parameters={'nan_after': nan_after})
    err = info.value
    assert err.signals == ['y']
    resp = err.response
    assert resp is err.result and not resp.success
    assert resp.time.size and resp.time[-1] < err.time
    assert np.all(np.isfinite(resp.outputs))
    # the first output time it could not reach is the first after nan_after
    assert resp.time[-1] >= nan_after - step - 1e-12
    assert err.time > nan_after
    assert _leftovers(private_tmp) == []


def test_non_finite_state_of_the_rest_stops_a_co_simulation(arm_fmu):
    """The rest of the loop blows up (an integrator of 1/(0.25 - t))."""
    blow = ct.NonlinearIOSystem(lambda t, x, u, p: [np.inf if t >= 0.25 else 0.0],
                                lambda t, x, u, p: [0.0, 0.0],
                                inputs=['q[0]'], outputs=['tau[0]', 'tau[1]'], states=['z'],
                                name='blow')
    with pytest.raises(SimulationDiverged, match='non-finite') as info:
        nfmu.cosimulate(arm_fmu, blow, 1.0, 0.01)
    assert len(info.value.signals) == 1 and 'z' in info.value.signals[0]
    assert info.value.response.time[-1] < 0.25 + 0.01


# ---------------------------------------------------------- termination
def test_terminate_request_ends_a_co_simulation_cleanly(knobs_fmu, private_tmp):
    step, t_stop = 0.01, 0.305
    with pytest.warns(nfmu.FMUTerminated, match='asked to terminate') as rec:
        resp = nfmu.cosimulate(knobs_fmu, _knobs_rest(), 1.0, step,
                               parameters={'t_stop': t_stop})
    msg = [str(w.message) for w in rec if issubclass(w.category, nfmu.FMUTerminated)][0]
    assert 't = 0.305' in msg        # fmi2LastSuccessfulTime
    assert resp.success and resp.terminated
    assert 'asked to terminate' in resp.message
    # the last communication point before the step that crossed t_stop
    last = np.floor(t_stop / step) * step
    assert resp.time[-1] == pytest.approx(last)
    assert np.all(np.isfinite(resp.outputs))
    # the same run as one that was asked to stop there
    ref = nfmu.cosimulate(knobs_fmu, _knobs_rest(), resp.time[-1], step,
                          parameters={'t_stop': t_stop})
    assert not ref.terminated
    np.testing.assert_allclose(resp.time, ref.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(resp.outputs, ref.outputs, rtol=1e-12, atol=0)
    assert _leftovers(private_tmp) == []


def test_terminate_at_initialization_is_refused(knobs_fmu, tmp_path, private_tmp):
    path = _copy_fmu(knobs_fmu, tmp_path / 'knobs.fmu')
    with pytest.raises(nfmu.FMUError, match='asks to terminate at initialization'):
        nfmu.fmu_plant(path, parameters={'t_stop': 0.0})
    assert _leftovers(private_tmp) == []


def test_discard_without_terminate_is_still_an_error(arm_fmu):
    """fmi2Discard without the fmi2Terminated status (the arm FMU cannot
    say): the step failed."""
    def big(t, x, u, params=None):
        return np.full(2, 1e305 if t >= 0.25 else 1.0)
    bad = ct.NonlinearIOSystem(None, big, inputs=['q[0]'], outputs=['tau[0]', 'tau[1]'],
                               name='bad')
    with pytest.raises(nfmu.FMUCallError) as info:
        nfmu.cosimulate(arm_fmu, bad, 1.0, 0.01)
    assert info.value.status == 'Discard' and info.value.function == 'fmi2DoStep'
    assert 'GetBooleanStatus' not in str(info.value)    # the log as it was at the failure
    assert info.value.response is info.value.result


# -------------------------------------------- discrete and non-Real inputs
def _knob_driver(t, x, u, p, dx):
    dx[:] = 0.0


def _knob_switch(t, x, u, p, info):
    return nfb.EventResult(x=[2.0, p.ni_after, 1.0])


def test_discrete_and_non_real_variables_are_block_signals(knobs_fmu):
    """ud (discrete Real), ni (Integer) and bi (Boolean) are block inputs
    set only in event mode (this FMU's fmi2SetReal refuses ud in
    continuous-time mode), nout = 2 ni an Integer output.  A Python block
    switches ud to 2, ni to 3 and bi on at its time event t = 0.5; the FMU
    gets its event there, so x = e^-t, then 2 + (e^-0.5 - 2) e^-(t - 0.5)."""
    plant = nfmu.fmu_plant(knobs_fmu)
    assert plant.input_labels == ['u', 'ud', 'ni', 'bi']
    assert plant.output_labels == ['y', 'nout']
    assert plant.signal_types == {'u': 'Real', 'ud': 'Real', 'ni': 'Integer', 'bi': 'Boolean',
                                  'y': 'Real', 'nout': 'Integer'}
    assert plant.discrete_inputs == ['ud', 'ni', 'bi'] and plant.unexposed == {}
    driver = nfb.Block(_knob_driver, None, inputs=[], outputs=['ud', 'ni', 'bi'],
                       states=['ud', 'ni', 'bi'], params={'ni_after': 3.0}, name='driver',
                       events=nfb.Events(times=[0.5], update=_knob_switch))
    zero = ct.nlsys(None, lambda t, x, u, params: np.zeros(1), inputs=0, outputs=['u'],
                    name='zero')
    loop = ct.interconnect([zero, driver, plant], inputs=[], outputs=['y', 'nout'])
    t = np.linspace(0, 1, 101)
    resp = nfb.simulate(loop, t, rtol=1e-10, atol=1e-12)
    assert [(e.time, e.block, e.kind) for e in resp.block_events] == [
        (0.5, 'driver', 'time'), (0.5, 'plant', 'step')]
    x = np.where(t < 0.5, np.exp(-t), 2 + (np.exp(-0.5) - 2) * np.exp(-(t - 0.5)))
    np.testing.assert_allclose(resp.outputs[0], 2 * x, atol=1e-8)
    np.testing.assert_array_equal(resp.outputs[1], np.where(t < 0.5, 0.0, 6.0))
    # a start value given for a discrete input is where it starts
    p2 = nfmu.fmu_plant(knobs_fmu, start_values={'ud': 2.0})
    np.testing.assert_array_equal(p2._rhs(0.0, np.array([1.0]), np.array([0.0, 2.0, 0, 0])),
                                  [1.0])
    # a non-integer Integer input is refused, naming it
    with pytest.raises(nfmu.FMUValueError, match=r"Integer input 'ni'.*whole number"):
        nfb.simulate(loop, t, params={'ni_after': 2.5})
    with pytest.raises(nfmu.FMUValueError, match='list of variable names'):
        nfmu.fmu_plant(knobs_fmu, inputs='u')


def test_the_failing_function_is_named(knobs_fmu):
    """fmi2SetReal fails and leaves the FMU in its error state, where the
    later calls fail too: the error names fmi2SetReal (it used to name
    fmi2SetTime, the first call of a repeat)."""
    plant = nfmu.fmu_plant(knobs_fmu, parameters={'u_max': 10.0})
    np.testing.assert_array_equal(plant._rhs(0.0, np.array([1.0]), np.array([5.0])), [4.0])
    with pytest.raises(nfmu.FMUCallError) as info:
        plant._rhs(0.0, np.array([1.0]), np.array([100.0]))
    err = info.value
    assert err.function == 'fmi2SetReal' and err.status == 'Error'
    assert str(err).startswith('fmi2SetReal returned fmi2Error')
    assert 'u is out of range' in str(err)
    with pytest.raises(nfmu.FMUCallError) as info:     # the FMU is broken now
        plant._rhs(0.0, np.array([1.0]), np.array([0.0]))
    assert info.value.function == 'fmi2SetTime'


def test_errors_pickle(arm_fmu, tmp_path):
    with pytest.raises(nfmu.FMUCallError) as info:
        nfmu.fmu_plant(arm_fmu, parameters={'m2': -1.0})
    with pytest.raises(nfmu.FMULoadError) as info2:
        nfmu.fmu_plant(tmp_path / 'none.fmu')
    for err in (info.value, info2.value):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert back.function == err.function and back.path == err.path


# ------------------------------------------------------- copy and pickle
def test_copy_deepcopy_pickle(arm_fmu, tmp_path, rng):
    path = _copy_fmu(arm_fmu, tmp_path / 'arm.fmu')
    plant = nfmu.fmu_plant(path, name='arm', parameters={'m2': 0.8},
                           start_values={'q[1]': 0.2})
    for make in (copy.copy, copy.deepcopy, lambda p: pickle.loads(pickle.dumps(p))):
        new = make(plant)
        assert isinstance(new, type(plant)) and new is not plant
        assert new.fmu is not plant.fmu and new.fmu.c != plant.fmu.c
        assert new.name == 'arm'
        assert new.input_labels == plant.input_labels
        assert new.state_labels == plant.state_labels
        np.testing.assert_array_equal(new.x0, plant.x0)
        for _ in range(5):
            x, u = rng.normal(size=4), rng.normal(size=4) * 10
            np.testing.assert_array_equal(new._rhs(0.1, x, u), plant._rhs(0.1, x, u))
    # a copy keeps renamed signals and works after the original is freed
    renamed = copy.deepcopy(plant)
    renamed.set_inputs(['b_' + s for s in ARM_INPUTS])
    again = pickle.loads(pickle.dumps(renamed))
    assert again.input_labels == ['b_' + s for s in ARM_INPUTS]
    plant.fmu.free()
    x = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(
        again._rhs(0.0, x, np.zeros(4))[2:],
        nfb.TwoLinkArm(m2=0.8).forward_dynamics(x[:2], x[2:], np.zeros(2)), rtol=1e-12)
    # the file must still be there, unchanged
    blob = pickle.dumps(again)
    os.remove(path)
    with pytest.raises(nfmu.FMULoadError, match='does not exist'):
        pickle.loads(blob)
    _edited(arm_fmu, path, replace={f'guid="{_guid_of(arm_fmu)}"': f'guid="{OTHER_GUID}"'})
    with pytest.raises(nfmu.FMULoadError, match='has changed'):
        pickle.loads(blob)


def test_pickled_loop_simulates_the_same(arm_fmu):
    loop = nfb.closed_loop(nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.3}),
                           nfb.ctpd_controller(nfb.TwoLinkArm()))
    back = pickle.loads(pickle.dumps(loop))
    deep = copy.deepcopy(loop)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nfb.BackendNotice)
        r = nfb.simulate(loop, 0.5)
        for other in (back, deep):
            np.testing.assert_array_equal(nfb.simulate(other, 0.5).states, r.states)


def test_one_block_twice_in_one_interconnect(arm_fmu):
    """control.interconnect copies a system listed twice (a deepcopy, which
    used to fail on the FMU's ctypes pointers); both copies run as one does."""
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.2})
    t = np.linspace(0, 1, 101)
    U = np.vstack([5 * np.sin(3 * t), np.cos(2 * t), 0 * t, 0 * t])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')      # python-control: duplicate object, unused outputs
        two = ct.interconnect([plant, plant], inputs=ARM_INPUTS, outputs=['q[0]'],
                              check_unused=False)
        one = ct.interconnect([plant], inputs=ARM_INPUTS, outputs=['q[0]'],
                              check_unused=False)
        kw = dict(rtol=1e-11, atol=1e-12)
        r2, r1 = nfb.simulate(two, t, U, **kw), nfb.simulate(one, t, U, **kw)
    assert r2.states.shape == (8, t.size)
    np.testing.assert_array_equal(r2.states[:4], r2.states[4:])
    # the runs take different solver steps: they agree to the tolerance
    np.testing.assert_allclose(r2.states[:4], r1.states, atol=1e-6)


def _pd(prefix, q0, name):
    def out(t, x, u, params=None):
        return 50.0 * (np.asarray(q0) - u[:2]) - 10.0 * u[2:]
    return ct.NonlinearIOSystem(
        None, out, inputs=[f'{prefix}q[0]', f'{prefix}q[1]', f'{prefix}dq[0]', f'{prefix}dq[1]'],
        outputs=[f'{prefix}tau[0]', f'{prefix}tau[1]'], name=name)


def test_two_copies_with_other_names_in_one_loop(arm_fmu):
    """A deep copy renamed (block and signals) runs beside the original in
    one loop; each half equals its loop alone."""
    mapping = {k: 'a_' + v for k, v in nfmu.BUNDLED_MAPPING.items()}
    pa = nfmu.fmu_plant(arm_fmu, name='pa', mapping=mapping)
    pb = copy.deepcopy(pa)
    pb.name = 'pb'
    pb.set_inputs([s.replace('a_', 'b_') for s in pa.input_labels])
    pb.set_outputs([s.replace('a_', 'b_') for s in pa.output_labels])
    pb.set_states([s.replace('a_', 'b_') for s in pa.state_labels])
    targets = {'a_': [1.0, 0.5], 'b_': [-0.5, 1.0]}
    ext = [p + s for p in ('a_', 'b_') for s in ('tau_d[0]', 'tau_d[1]')]
    outs = [p + s for p in ('a_', 'b_') for s in ('q[0]', 'q[1]')]
    both = ct.interconnect([pa, pb, _pd('a_', targets['a_'], 'ca'),
                            _pd('b_', targets['b_'], 'cb')], inputs=ext, outputs=outs)
    kw = dict(rtol=1e-11, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nfb.BackendNotice)
        r = nfb.simulate(both, 1.0, **kw)
        for k, prefix in enumerate(('a_', 'b_')):
            alone = ct.interconnect(
                [nfmu.fmu_plant(arm_fmu, name='p', mapping={
                    kk: prefix + v for kk, v in nfmu.BUNDLED_MAPPING.items()}),
                 _pd(prefix, targets[prefix], 'c')],
                inputs=[prefix + 'tau_d[0]', prefix + 'tau_d[1]'],
                outputs=[prefix + 'q[0]', prefix + 'q[1]'])
            rs = nfb.simulate(alone, 1.0, **kw)
            np.testing.assert_allclose(r.outputs[2 * k:2 * k + 2], rs.outputs, atol=1e-6)
    assert not np.allclose(r.outputs[0], r.outputs[2])    # the halves are independent


# ------------------------------------------------- cosimulate arguments
@pytest.mark.parametrize('kwargs, exc, phrase', [
    (dict(T=1.0, step=2.0), ValueError, r'step = 2 is longer than the horizon T - t0 = 1'),
    (dict(T=1.0, step=0.0), ValueError, r'step .* must be > 0, got 0'),
    (dict(T=1.0, step=-1e-3), ValueError, r'step .* > 0, got -0.001'),
    (dict(T=1.0, step=float('nan')), ValueError, r'step .* got nan'),
    (dict(T=1.0, step=True), TypeError, r'step .* real number'),
    (dict(T=float('inf'), step=0.01), ValueError, r'T \(the stop time, s\) must be finite, got inf'),
    (dict(T='1', step=0.01), TypeError, r'T \(the stop time, s\) must be a real number'),
    (dict(T=1.0, step=0.01, t0=float('nan')), ValueError, r't0 .* finite'),
    (dict(T=1.0, step=0.01, t0=2.0), ValueError, r'T must be a stop time > t0 = 2'),
    (dict(T=1.0, step=0.01, X0=[np.nan, 0, 0, 0]), ValueError, r'X0 must be finite'),
    (dict(T=1.0, step=0.01, timepts=[0, np.nan]), ValueError, r'timepts must be finite'),
    (dict(T=1.0, step=0.01, substeps=0), ValueError, r'substeps must be a positive int'),
    (dict(T=1.0, step=0.01, substeps=True), ValueError, r'substeps must be a positive int'),
    (dict(T=1.0, step=0.01, method='ode45'), ValueError, r"method must be 'RK4' or"),
    (dict(T=1.0, step=0.01, solve_ivp_kwargs=3), TypeError, r'solve_ivp_kwargs must be a dict'),
    (dict(T=1.0, step=0.01, interpolate='yes'), TypeError, r'interpolate must be True or'),
    (dict(T=1.0, step=0.01, hold='zoh'), ValueError, r"hold must be 'sample' or"),
])
def test_cosimulate_arguments_are_checked(arm_fmu, private_tmp, kwargs, exc, phrase):
    plant = nfb.arm_plant(nfb.TwoLinkArm())
    loop = nfb.closed_loop(plant, nfb.ctpd_controller(nfb.TwoLinkArm()))
    kwargs = dict(kwargs)
    T, step = kwargs.pop('T'), kwargs.pop('step')
    if 'X0' in kwargs:
        kwargs['X0'] = np.r_[kwargs['X0'], np.zeros(loop.nstates - 4)]
    with pytest.raises(exc, match=phrase):
        nfmu.cosimulate(arm_fmu, loop, T, step, **kwargs)
    assert _leftovers(private_tmp) == []


def test_fmu_spec_without_path(arm_fmu):
    with pytest.raises(ValueError, match=r"fmu\['pa'\] has no 'path'"):
        nfmu.cosimulate({'pa': {'mapping': None}}, _rest(), 0.1, 0.01)
