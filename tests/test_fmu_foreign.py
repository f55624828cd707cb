"""Any FMU, not only the bundled one: a mass-spring-damper FMU written with
other conventions (flat names, scattered value references, an output that is
not a state, direct feedthrough, explicit-Euler Co-Simulation, no
completedIntegratorStepNotNeeded flag, no FMU-state support) runs in a
python-control loop through fmu_plant() and cosimulate() with nothing but a
name mapping."""

import os
import shutil

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')
CC = shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')
if CC is None:
    pytest.skip('no C compiler', allow_module_level=True)

import control as ct                                      # noqa: E402
from scipy.integrate import solve_ivp                     # noqa: E402

from nfblocks import fmu as nfmu                          # noqa: E402
import nfblocks as nfb                                    # noqa: E402

GUID = '{0d9e1c52-msd0-4000-8000-000000000001}'

C_SOURCE = r'''
#include <math.h>
#include <string.h>
#include "fmi2Functions.h"
/* vr: 100 x, 101 v, 102 der(x), 103 der(v), 200 F (input), 300 pos, 301 acc (outputs),
   400 mass, 401 k, 402 c */
typedef struct { double x, v, F, mass, k, c, t; int cs; const fmi2CallbackFunctions *cb; } M;
static double acc(const M *m, double x, double v) { return (m->F - m->k * x - m->c * v) / m->mass; }
static double *ref(M *m, fmi2ValueReference r) {
    switch (r) { case 100: return &m->x; case 101: return &m->v; case 200: return &m->F;
                 case 400: return &m->mass; case 401: return &m->k; case 402: return &m->c; }
    return NULL; }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String s[])
{ (void)c; (void)l; (void)n; (void)s; return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m; (void)name; (void)loc; (void)vis; (void)log;
    if (strcmp(guid, "GUID") != 0) return NULL;
    m = (M *)cb->allocateMemory(1, sizeof(M));
    m->mass = 2.0; m->k = 8.0; m->c = 0.4; m->x = 0.1; m->cs = type == fmi2CoSimulation; m->cb = cb;
    return m; }
void fmi2FreeInstance(fmi2Component c) { M *m = (M *)c; m->cb->freeMemory(m); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e)
{ (void)a; (void)b; (void)d; (void)e; ((M *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) {
        double *p = ref(m, vr[i]);
        if (p) val[i] = *p;
        else if (vr[i] == 102 || vr[i] == 300) val[i] = vr[i] == 102 ? m->v : m->x;
        else if (vr[i] == 103 || vr[i] == 301) val[i] = acc(m, m->x, m->v);
        else return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) { double *p = ref(m, vr[i]); if (!p) return fmi2Error; *p = val[i]; }
    return fmi2OK; }
#define NOPE(name, T) fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
NOPE(fmi2GetInteger, fmi2Integer) NOPE(fmi2GetBoolean, fmi2Boolean) NOPE(fmi2GetString, fmi2String)
NOPE(fmi2SetInteger, const fmi2Integer) NOPE(fmi2SetBoolean, const fmi2Boolean) NOPE(fmi2SetString, const fmi2String)
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
/* test hook: a negative damping c schedules a time event at t = 1 */
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    memset(e, 0, sizeof(*e));
    if (((M *)c)->c < 0) { e->nextEventTimeDefined = fmi2True; e->nextEventTime = 1.0; }
    return fmi2OK; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *e, fmi2Boolean *t)
{ (void)c; (void)a; *e = fmi2False; *t = fmi2False; return fmi2OK; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((M *)c)->t = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ M *m = (M *)c; (void)n; m->x = x[0]; m->v = x[1]; return fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{ M *m = (M *)c; (void)n; dx[0] = m->v; dx[1] = acc(m, m->x, m->v); return fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)c; (void)z; (void)n; return fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ M *m = (M *)c; (void)n; x[0] = m->x; x[1] = m->v; return fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; x[0] = x[1] = 1.0; (void)n; return fmi2OK; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean nsp) {
    /* explicit Euler with 1e-5 s sub-steps */
    M *m = (M *)c; int i, n = (int)ceil(H / 1e-5 - 1e-9); double h = H / n; (void)nsp; (void)t;
    for (i = 0; i < n; i++) { double a = acc(m, m->x, m->v); m->x += h * m->v; m->v += h * a; }
    m->t += H; return fmi2OK; }
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { (void)c; (void)k; (void)v; return fmi2Error; }
'''.replace('"GUID"', '"' + GUID + '"')

MODEL_DESCRIPTION = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="MSD" guid="{GUID}" generationTool="some other tool"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="msd"/>
  <CoSimulation modelIdentifier="msd" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="100" causality="local" variability="continuous" initial="exact"><Real start="0.1"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="101" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="102" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="103" causality="local" variability="continuous" initial="calculated"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="F" valueReference="200" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="pos" valueReference="300" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="acc" valueReference="301" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="mass" valueReference="400" causality="parameter" variability="fixed" initial="exact"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="401" causality="parameter" variability="fixed" initial="exact"><Real start="8"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="402" causality="parameter" variability="fixed" initial="exact"><Real start="0.4"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="6" dependencies="1"/><Unknown index="7" dependencies="1 2 5"/></Outputs>
    <Derivatives><Unknown index="3" dependencies="2"/><Unknown index="4" dependencies="1 2 5"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="4"/><Unknown index="6"/><Unknown index="7"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


@pytest.fixture(scope='module')
def msd_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('msd'), 'msd', C_SOURCE,
                       MODEL_DESCRIPTION)


MAPPING = {'F': 'u', 'pos': 'y', 'x': 'x', 'v': 'v'}


def _controller():
    """PI-free P law u = 20 (1 - y) as a python-control block."""
    return ct.NonlinearIOSystem(None, lambda t, x, u, p: 20.0 * (1.0 - u), inputs=['y'],
                                outputs=['u'], name='ctrl')


def _exact(T, mass=2.0, k=8.0, c=0.4):
    sol = solve_ivp(lambda t, z: [z[1], (20.0 * (1 - z[0]) - k * z[0] - c * z[1]) / mass],
                    (0, T), [0.1, 0.0], rtol=1e-11, atol=1e-12, dense_output=True)
    return sol.sol


def test_model_exchange_in_a_loop(msd_fmu):
    plant = nfmu.fmu_plant(msd_fmu, mapping=MAPPING, parameters={'c': 0.6})
    assert plant.input_labels == ['u'] and plant.output_labels == ['y', 'acc']
    assert plant.state_labels == ['x', 'v']
    # feedthrough read from ModelStructure: acc depends on the input, pos does not
    np.testing.assert_array_equal(plant.feedthrough, [[False], [True]])
    np.testing.assert_array_equal(plant.x0, [0.1, 0.0])
    loop = ct.interconnect([plant, _controller()], inputs=[], outputs=['y', 'u', 'acc'])
    resp = nfb.simulate(loop, 5.0, X0=plant.x0, rtol=1e-10, atol=1e-12)
    assert resp.backend == 'scheduled'       # no algebraic loop: y does not feed through
    exact = _exact(5.0, c=0.6)(resp.time)
    np.testing.assert_allclose(resp.outputs[0], exact[0], atol=1e-7)
    # the feedthrough output: acc = (u - k x - c v) / m
    out = plant._out(0.0, np.array([0.2, 0.5]), np.array([3.0]))
    np.testing.assert_allclose(out, [0.2, (3.0 - 8 * 0.2 - 0.6 * 0.5) / 2.0])


def test_co_simulation_in_a_loop(msd_fmu):
    resp = nfmu.cosimulate(msd_fmu, _controller(), 5.0, 1e-3, mapping=MAPPING,
                           timepts=np.linspace(0, 5, 51))
    assert set(resp.output_labels) == {'y', 'acc', 'u'}
    d = ct.config.defaults['iosys.state_name_delim']
    assert resp.state_labels == [f'plant{d}x', f'plant{d}v']
    exact = _exact(5.0)(resp.time)
    y = resp.outputs[resp.output_labels.index('y')]
    assert np.abs(y - exact[0]).max() < 2e-3


def test_rerun_without_fmi2reset(msd_fmu):
    """This FMU's fmi2Reset fails: the master re-instantiates it, reruns agree."""
    with nfmu.Cosimulation(msd_fmu, _controller(), step=1e-2, mapping=MAPPING) as master:
        r1 = master.run(0.5)
        r2 = master.run(0.5)
    np.testing.assert_array_equal(r1.outputs, r2.outputs)


def test_time_event_runs_and_a_rerun_without_fmi2reset_is_refused(msd_fmu):
    """With c < 0 this FMU schedules a time event at t = 1: the block has
    it; a second run would need fmi2Reset, which this FMU lacks."""
    plant = nfmu.fmu_plant(msd_fmu, mapping=MAPPING, parameters={'c': -0.1})
    assert plant.events is not None and plant.events.n == 0
    resp = nfb.simulate(plant, 1.5, inputs=np.zeros(plant.ninputs))
    assert [(e.time, e.kind) for e in resp.block_events] == [(1.0, 'time')]
    with pytest.raises(nfmu.FMUError, match=r'fmi2Reset failed.*fmu_plant\(\) for each run'):
        nfb.simulate(plant, 1.5, inputs=np.zeros(plant.ninputs))
