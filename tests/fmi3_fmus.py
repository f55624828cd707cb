"""Hand-written FMI 3.0 test FMUs (Model Exchange and Co-Simulation in one
binary), as C sources and model descriptions, and the helper that builds
them; the FMI 3.0 twins of the FMI 2.0 test FMUs:

``BALL3_C``, ``BALL3_XML``
    bouncing ball (modelIdentifier ``ball3``): the model of
    ``hybrid_fmus.BALL_C`` (same numbers, same Zeno cut, same exact
    Co-Simulation flight), one event indicator (the local ``z``, listed as
    a ModelStructure ``EventIndicator`` as FMI 3.0 does), the Int32 output
    ``bounces``.  Compiled with ``-DNO_DERIVATIVES`` it lacks
    ``fmi3GetContinuousStateDerivatives`` (a broken binary).
``MSD3_C``, ``MSD3_XML``
    mass-spring-damper (modelIdentifier ``msd3``): the model of the FMI 2.0
    FMU of test_fmu_foreign.py (same defaults, the same explicit-Euler
    Co-Simulation with 1e-5 s sub-steps), with an input ``F``, a
    state-only output ``pos`` and the direct-feedthrough output ``acc``;
    plus FMI 3.0 types that FMI 2.0 has not: an Int8 parameter ``gear``
    (``acc = (gear F - k x - c v) / mass``), a Boolean parameter ``damped``
    (False: ``c`` is ignored), a Float32 output ``pos32``; a Float64
    parameter ``t_stop`` (``fmi3DoStep`` sets ``terminateSimulation`` when a
    step would pass it); exact directional derivatives; and
    ``fmi3ExitInitializationMode`` refuses ``mass <= 0`` with a log message.
``MSD3_ARRAY_XML``
    ``MSD3_XML`` with a variable with dimensions (refused by nfblocks.fmu).
``build_fmi3_fmu(folder, name, c_source, model_description, ...)``
    compile with ``cc -shared -fPIC -O2 -I <fmpy c-code>`` and zip with the
    binary in ``binaries/<fmpy.platform_tuple>/`` (``x86_64-linux``: FMI 3.0
    names the folder by architecture and OS), checked by fmpy's validator.
``compiler()``
    the C compiler, or None.
``fmpy_me(path, stop_time, **kw)``, ``fmpy_cs(path, stop_time, step, **kw)``
    fmpy's own simulation of a built FMU.

Value references are unique over all variables (FMI 3.0), 0 is ``time``.
Every fmi3 function is exported (fmpy binds them all); the unsupported ones
(FMU state, clocks, configuration mode, ...) return fmi3Error.
"""

import os
import shutil
import subprocess
import zipfile

__all__ = ['BALL3_C', 'BALL3_XML', 'MSD3_C', 'MSD3_XML', 'MSD3_ARRAY_XML', 'BALL3_TOKEN',
           'MSD3_TOKEN', 'build_fmi3_fmu', 'compiler', 'fmpy_me', 'fmpy_cs']

BALL3_TOKEN = '{5b0e7a3c-2d4f-4e61-9a8b-0ba11f000003}'
MSD3_TOKEN = '{0d9e1c52-0000-4000-8000-00000000m5d3}'

_PREFIX = r'''
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#define COMMON_FIELDS double t; int cs; fmi3InstanceEnvironment env; fmi3LogMessageCallback log;
static void logmsg(fmi3InstanceEnvironment env, fmi3LogMessageCallback cb, fmi3Status s,
                   const char *fmt, ...) {
    char buf[512]; va_list ap;
    if (!cb) return;
    va_start(ap, fmt); vsnprintf(buf, sizeof buf, fmt, ap); va_end(ap);
    cb(env, s, s == fmi3OK ? "logEvents" : "logStatusError", buf); }
#define LOG(m, s, ...) logmsg((m)->env, (m)->log, (s), __VA_ARGS__)
#define NOGET(T) fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t n, \
    fmi3##T v[], size_t nv) { (void)c; (void)vr; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; }
#define NOSET(T) fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t n, \
    const fmi3##T v[], size_t nv) { (void)c; (void)vr; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; }
'''

# Functions that both FMUs define identically (after their model specific
# part, which defines M, TOKEN, NX, NZ, start() and check_init()).
_SUFFIX = r'''
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[])
{ (void)c; (void)on; (void)n; (void)cats; return fmi3OK; }
static fmi3Instance instantiate(fmi3String token, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback log, int cs) {
    M *m;
    if (!token || strcmp(token, TOKEN) != 0) {
        logmsg(env, log, fmi3Error, "wrong instantiationToken %s", token ? token : "(null)");
        return NULL; }
    m = (M *)calloc(1, sizeof(M));
    if (!m) return NULL;
    start(m); m->cs = cs; m->env = env; m->log = log;
    return m; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean vis, fmi3Boolean lon, fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{ (void)name; (void)res; (void)vis; (void)lon; return instantiate(token, env, log, 0); }
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean vis, fmi3Boolean lon, fmi3Boolean evm, fmi3Boolean era,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback iu)
{ (void)name; (void)res; (void)vis; (void)lon; (void)evm; (void)era; (void)req; (void)nreq; (void)iu;
  return instantiate(token, env, log, 1); }
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean vis, fmi3Boolean lon, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp, fmi3UnlockPreemptionCallback up)
{ (void)name; (void)token; (void)res; (void)vis; (void)lon; (void)env; (void)log; (void)cu;
  (void)lp; (void)up; return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol,
    fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 stop)
{ (void)td; (void)tol; (void)sd; (void)stop; ((M *)c)->t = t0; return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return check_init((M *)c); }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { start((M *)c); return fmi3OK; }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean nsp, fmi3Boolean *e, fmi3Boolean *t)
{ (void)c; (void)nsp; *e = fmi3False; *t = fmi3False; return fmi3OK; }
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((M *)c)->t = t; return fmi3OK; }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ size_t i; (void)c; if (n != NX) return fmi3Error; for (i = 0; i < n; i++) x[i] = 1.0; return fmi3OK; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = NZ; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = NX; return fmi3OK; }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
/* unsupported */
fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sz[],
    fmi3Binary v[], size_t nv) { (void)c; (void)vr; (void)sz; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sz[],
    const fmi3Binary v[], size_t nv) { (void)c; (void)vr; (void)sz; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Clock v[])
{ (void)c; (void)vr; (void)v; return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Clock v[])
{ (void)c; (void)vr; (void)v; return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{ (void)c; (void)vr; (void)n; return fmi3Error; }
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t ei[],
    fmi3ValueReference ind[], size_t eii[], fmi3DependencyKind k[], size_t n)
{ (void)c; (void)dep; (void)ei; (void)ind; (void)eii; (void)k; (void)n; return fmi3Error; }
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) { (void)c; (void)s; return fmi3Error; }
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) { (void)c; (void)s; return fmi3Error; }
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) { (void)c; (void)s; return fmi3Error; }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *n)
{ (void)c; (void)s; (void)n; return fmi3Error; }
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t n)
{ (void)c; (void)s; (void)b; (void)n; return fmi3Error; }
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState *s)
{ (void)c; (void)b; (void)n; (void)s; return fmi3Error; }
#ifndef HAVE_DIRECTIONAL_DERIVATIVE
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
    fmi3Float64 sens[], size_t nsens)
{ (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
  return fmi3Error; }
#endif
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
    fmi3Float64 sens[], size_t nsens)
{ (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
  return fmi3Error; }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Float64 iv[], fmi3IntervalQualifier q[])
{ (void)c; (void)vr; (void)n; (void)iv; (void)q; return fmi3Error; }
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3UInt64 cnt[], fmi3UInt64 res[], fmi3IntervalQualifier q[])
{ (void)c; (void)vr; (void)n; (void)cnt; (void)res; (void)q; return fmi3Error; }
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
{ (void)c; (void)vr; (void)n; (void)s; return fmi3Error; }
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3UInt64 cnt[], fmi3UInt64 res[])
{ (void)c; (void)vr; (void)n; (void)cnt; (void)res; return fmi3Error; }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 iv[]) { (void)c; (void)vr; (void)n; (void)iv; return fmi3Error; }
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3UInt64 cnt[], const fmi3UInt64 res[])
{ (void)c; (void)vr; (void)n; (void)cnt; (void)res; return fmi3Error; }
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 s[]) { (void)c; (void)vr; (void)n; (void)s; return fmi3Error; }
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3UInt64 cnt[], const fmi3UInt64 res[])
{ (void)c; (void)vr; (void)n; (void)cnt; (void)res; return fmi3Error; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Int32 o[], fmi3Float64 v[], size_t nv)
{ (void)c; (void)vr; (void)n; (void)o; (void)v; (void)nv; return fmi3Error; }
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference cr, fmi3Float64 t)
{ (void)c; (void)cr; (void)t; return fmi3Error; }
'''

BALL3_C = _PREFIX + r'''
/* Bouncing ball, the model of hybrid_fmus.BALL_C.  vr: 0 time, 1 h, 2 der(h), 3 v, 4 der(v),
   5 g, 6 e, 7 h_out, 8 v_out, 9 bounces (Int32), 10 z (the event indicator: h while
   bouncing, 1 at rest). */
#define TOKEN "BALL3_TOKEN"
#define NX 2
#define NZ 1
#define VMIN 1e-3      /* rebound speed below which the ball comes to rest */
#define SUBSTEP 1e-4   /* Co-Simulation: internal sub-step */
typedef struct { double h, v, g, e; int bounces, resting; COMMON_FIELDS } M;
static void start(M *m) { m->h = 1.0; m->v = 0.0; m->g = 9.81; m->e = 0.7; m->t = 0.0;
                          m->bounces = 0; m->resting = 0; }
static fmi3Status check_init(M *m) {
    if (!(m->g > 0.0)) { LOG(m, fmi3Error, "g = %g must be > 0", m->g); return fmi3Error; }
    return fmi3OK; }
static void bounce(M *m) {
    m->h = 0.0; m->v = -m->e * m->v; m->bounces++;
    if (fabs(m->v) < VMIN) { m->v = 0.0; m->resting = 1; } }
static double dh(const M *m) { return m->resting ? 0.0 : m->v; }
static double dv(const M *m) { return m->resting ? 0.0 : -m->g; }
static double impact_in(const M *m) {
    double d;
    if (m->h <= 0.0 && m->v < 0.0) return 0.0;
    d = m->v * m->v + 2.0 * m->g * m->h;
    if (d < 0.0) return HUGE_VAL;
    d = sqrt(d);
    if (m->v < 0.0) return 2.0 * m->h / (d - m->v);
    return m->g > 0.0 ? (m->v + d) / m->g : HUGE_VAL; }
static void fly(M *m, double dt) {
    while (dt > 0.0 && !m->resting) {
        double s = impact_in(m);
        if (s > dt) { m->h += dt * (m->v - 0.5 * m->g * dt); m->v -= m->g * dt; return; }
        m->v -= m->g * s; dt -= s; bounce(m); } }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 val[], size_t nv) {
    M *m = (M *)c; size_t i; (void)nv;
    for (i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: val[i] = m->t; break;
        case 1: case 7: val[i] = m->h; break;
        case 2: val[i] = dh(m); break;
        case 3: case 8: val[i] = m->v; break;
        case 4: val[i] = dv(m); break;
        case 5: val[i] = m->g; break;
        case 6: val[i] = m->e; break;
        case 10: val[i] = m->resting ? 1.0 : m->h; break;
        default: LOG(m, fmi3Error, "fmi3GetFloat64: no Float64 variable has the value reference %u", vr[i]);
                 return fmi3Error; } }
    return fmi3OK; }
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 val[], size_t nv) {
    M *m = (M *)c; size_t i; (void)nv;
    for (i = 0; i < n; i++) {
        switch (vr[i]) {
        case 1: m->h = val[i]; break;
        case 3: m->v = val[i]; break;
        case 5: m->g = val[i]; break;
        case 6: m->e = val[i]; break;
        default: LOG(m, fmi3Error, "fmi3SetFloat64: the value reference %u cannot be set", vr[i]);
                 return fmi3Error; } }
    return fmi3OK; }
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                        fmi3Int32 val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 9) return fmi3Error; val[i] = ((M *)c)->bounces; }
    return fmi3OK; }
NOGET(Float32) NOSET(Float32) NOGET(Int8) NOSET(Int8) NOGET(UInt8) NOSET(UInt8)
NOGET(Int16) NOSET(Int16) NOGET(UInt16) NOSET(UInt16) NOSET(Int32) NOGET(UInt32) NOSET(UInt32)
NOGET(Int64) NOSET(Int64) NOGET(UInt64) NOSET(UInt64) NOGET(Boolean) NOSET(Boolean)
NOGET(String) NOSET(String)
/* state event: the ball reached the floor moving down */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *update, fmi3Boolean *term,
    fmi3Boolean *nominals, fmi3Boolean *values, fmi3Boolean *next_defined, fmi3Float64 *next) {
    M *m = (M *)c;
    *update = *term = *nominals = *values = *next_defined = fmi3False; *next = 0.0;
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) { bounce(m); *values = fmi3True; }
    return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; m->h = x[0]; m->v = x[1]; return fmi3OK; }
#ifndef NO_DERIVATIVES
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; dx[0] = dh(m); dx[1] = dv(m); return fmi3OK; }
#endif
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n)
{ M *m = (M *)c; if (n != NZ) return fmi3Error; z[0] = m->resting ? 1.0 : m->h; return fmi3OK; }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; x[0] = m->h; x[1] = m->v; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 H, fmi3Boolean nsp,
    fmi3Boolean *event, fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    M *m = (M *)c; int i, n; double dt; (void)t; (void)nsp;
    *event = *term = *early = fmi3False;
    if (H < 0.0) { LOG(m, fmi3Error, "fmi3DoStep: negative step %g", H); return fmi3Error; }
    n = (int)ceil(H / SUBSTEP - 1e-9); if (n < 1) n = 1;
    dt = H / n;
    for (i = 0; i < n; i++) fly(m, dt);
    m->t += H; *last = m->t; return fmi3OK; }
'''.replace('"BALL3_TOKEN"', '"' + BALL3_TOKEN + '"') + _SUFFIX

BALL3_XML = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="BouncingBall3" instantiationToken="{BALL3_TOKEN}"
  generationTool="nfblocks tests (hand-written)">
  <ModelExchange modelIdentifier="ball3" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="ball3" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="h" valueReference="1" causality="local" variability="continuous" initial="exact" start="1"/>
    <Float64 name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="v" valueReference="3" causality="local" variability="continuous" initial="exact" start="0"/>
    <Float64 name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="3"/>
    <Float64 name="g" valueReference="5" causality="parameter" variability="fixed" start="9.81"/>
    <Float64 name="e" valueReference="6" causality="parameter" variability="fixed" start="0.7"/>
    <Float64 name="h_out" valueReference="7" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="v_out" valueReference="8" causality="output" variability="continuous" initial="calculated"/>
    <Int32 name="bounces" valueReference="9" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="z" valueReference="10" causality="local" variability="continuous" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="7" dependencies="1"/>
    <Output valueReference="8" dependencies="3"/>
    <Output valueReference="9" dependencies=""/>
    <ContinuousStateDerivative valueReference="2" dependencies="3"/>
    <ContinuousStateDerivative valueReference="4" dependencies=""/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="7"/>
    <InitialUnknown valueReference="8"/>
    <InitialUnknown valueReference="9"/>
    <EventIndicator valueReference="10" dependencies="1"/>
  </ModelStructure>
</fmiModelDescription>
'''

MSD3_C = _PREFIX + r'''
/* Mass-spring-damper, the model of test_fmu_foreign.py's FMI 2.0 FMU.  vr: 0 time, 1 x, 2 v,
   3 der(x), 4 der(v), 5 F (input), 6 pos, 7 acc (outputs), 8 mass, 9 k, 10 c, 11 t_stop,
   12 pos32 (Float32 output), 13 gear (Int8 parameter), 14 damped (Boolean parameter) */
#define TOKEN "MSD3_TOKEN"
#define NX 2
#define NZ 0
#define HAVE_DIRECTIONAL_DERIVATIVE
typedef struct { double x, v, F, mass, k, c, t_stop; fmi3Int8 gear; fmi3Boolean damped;
                 COMMON_FIELDS } M;
static void start(M *m) { m->x = 0.1; m->v = 0.0; m->F = 0.0; m->mass = 2.0; m->k = 8.0;
                          m->c = 0.4; m->t_stop = 1e30; m->gear = 1; m->damped = fmi3True;
                          m->t = 0.0; }
static fmi3Status check_init(M *m) {
    if (!(m->mass > 0.0)) { LOG(m, fmi3Error, "mass = %g must be > 0", m->mass); return fmi3Error; }
    return fmi3OK; }
static double damping(const M *m) { return m->damped ? m->c : 0.0; }
static double acc(const M *m, double x, double v)
{ return (m->gear * m->F - m->k * x - damping(m) * v) / m->mass; }
static double *ref(M *m, fmi3ValueReference r) {
    switch (r) { case 1: return &m->x; case 2: return &m->v; case 5: return &m->F;
                 case 8: return &m->mass; case 9: return &m->k; case 10: return &m->c;
                 case 11: return &m->t_stop; }
    return NULL; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 val[], size_t nv) {
    M *m = (M *)c; size_t i; (void)nv;
    for (i = 0; i < n; i++) {
        double *p = ref(m, vr[i]);
        if (p) val[i] = *p;
        else if (vr[i] == 0) val[i] = m->t;
        else if (vr[i] == 3) val[i] = m->v;
        else if (vr[i] == 6) val[i] = m->x;
        else if (vr[i] == 4 || vr[i] == 7) val[i] = acc(m, m->x, m->v);
        else { LOG(m, fmi3Error, "fmi3GetFloat64: no Float64 variable has the value reference %u", vr[i]);
               return fmi3Error; } }
    return fmi3OK; }
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 val[], size_t nv) {
    M *m = (M *)c; size_t i; (void)nv;
    for (i = 0; i < n; i++) {
        double *p = ref(m, vr[i]);
        if (!p) { LOG(m, fmi3Error, "fmi3SetFloat64: the value reference %u cannot be set", vr[i]);
                  return fmi3Error; }
        *p = val[i]; }
    return fmi3OK; }
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float32 val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 12) return fmi3Error; val[i] = (float)((M *)c)->x; }
    return fmi3OK; }
fmi3Status fmi3GetInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                       fmi3Int8 val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 13) return fmi3Error; val[i] = ((M *)c)->gear; }
    return fmi3OK; }
fmi3Status fmi3SetInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                       const fmi3Int8 val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 13) return fmi3Error; ((M *)c)->gear = val[i]; }
    return fmi3OK; }
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Boolean val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 14) return fmi3Error; val[i] = ((M *)c)->damped; }
    return fmi3OK; }
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Boolean val[], size_t nv) {
    size_t i; (void)nv;
    for (i = 0; i < n; i++) { if (vr[i] != 14) return fmi3Error; ((M *)c)->damped = val[i]; }
    return fmi3OK; }
NOSET(Float32) NOGET(UInt8) NOSET(UInt8) NOGET(Int16) NOSET(Int16) NOGET(UInt16) NOSET(UInt16)
NOGET(Int32) NOSET(Int32) NOGET(UInt32) NOSET(UInt32) NOGET(Int64) NOSET(Int64)
NOGET(UInt64) NOSET(UInt64) NOGET(String) NOSET(String)
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *update, fmi3Boolean *term,
    fmi3Boolean *nominals, fmi3Boolean *values, fmi3Boolean *next_defined, fmi3Float64 *next) {
    (void)c; *update = *term = *nominals = *values = *next_defined = fmi3False; *next = 0.0;
    return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; m->x = x[0]; m->v = x[1]; return fmi3OK; }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; dx[0] = m->v; dx[1] = acc(m, m->x, m->v); return fmi3OK; }
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n)
{ (void)c; (void)z; return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ M *m = (M *)c; if (n != NX) return fmi3Error; x[0] = m->x; x[1] = m->v; return fmi3OK; }
/* d unknown / d known of the linear model; 0 when the unknown has no partial derivatives */
static int partial(const M *m, fmi3ValueReference u, fmi3ValueReference k, double *d) {
    switch (u) {
    case 3: *d = k == 2 ? 1.0 : 0.0; return 1;
    case 4: case 7: *d = k == 1 ? -m->k / m->mass : k == 2 ? -damping(m) / m->mass
                         : k == 5 ? m->gear / m->mass : 0.0; return 1;
    case 6: case 12: *d = k == 1 ? 1.0 : 0.0; return 1; }
    return 0; }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
    fmi3Float64 sens[], size_t nsens) {
    M *m = (M *)c; size_t i, j; (void)ns; (void)nsens;
    for (i = 0; i < nu; i++) {
        sens[i] = 0.0;
        for (j = 0; j < nk; j++) {
            double d;
            if (!partial(m, u[i], k[j], &d)) {
                LOG(m, fmi3Error, "fmi3GetDirectionalDerivative: value reference %u is not an unknown", u[i]);
                return fmi3Error; }
            sens[i] += d * seed[j]; } }
    return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 H, fmi3Boolean nsp,
    fmi3Boolean *event, fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    /* explicit Euler with 1e-5 s sub-steps; a step that would pass t_stop ends there and
       asks to terminate */
    M *m = (M *)c; int i, n; double h, end; (void)t; (void)nsp;
    *event = *term = *early = fmi3False;
    if (H < 0.0) { LOG(m, fmi3Error, "fmi3DoStep: negative step %g", H); return fmi3Error; }
    end = m->t + H;
    if (end > m->t_stop + 1e-12) {
        H = m->t_stop > m->t ? m->t_stop - m->t : 0.0; end = m->t + H; *term = fmi3True;
        LOG(m, fmi3OK, "t_stop = %g reached: terminating", m->t_stop); }
    n = (int)ceil(H / 1e-5 - 1e-9);
    if (n >= 1) {
        h = H / n;
        for (i = 0; i < n; i++) { double a = acc(m, m->x, m->v); m->x += h * m->v; m->v += h * a; } }
    m->t = end; *last = end; return fmi3OK; }
'''.replace('"MSD3_TOKEN"', '"' + MSD3_TOKEN + '"') + _SUFFIX

_MSD3_VARIABLES = '''
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="local" variability="continuous" initial="exact" start="0.1"/>
    <Float64 name="v" valueReference="2" causality="local" variability="continuous" initial="exact" start="0"/>
    <Float64 name="der(x)" valueReference="3" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="2"/>
    <Float64 name="F" valueReference="5" causality="input" variability="continuous" start="0"/>
    <Float64 name="pos" valueReference="6" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="acc" valueReference="7" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="mass" valueReference="8" causality="parameter" variability="fixed" start="2"/>
    <Float64 name="k" valueReference="9" causality="parameter" variability="fixed" start="8"/>
    <Float64 name="c" valueReference="10" causality="parameter" variability="fixed" start="0.4"/>
    <Float64 name="t_stop" valueReference="11" causality="parameter" variability="fixed" start="1e30"/>
    <Float32 name="pos32" valueReference="12" causality="output" variability="continuous" initial="calculated"/>
    <Int8 name="gear" valueReference="13" causality="parameter" variability="fixed" start="1"/>
    <Boolean name="damped" valueReference="14" causality="parameter" variability="fixed" start="true"/>'''

_MSD3_MD = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="MSD3" instantiationToken="{MSD3_TOKEN}"
  generationTool="nfblocks tests (hand-written)">
  <ModelExchange modelIdentifier="msd3" needsCompletedIntegratorStep="true"
    providesDirectionalDerivatives="true"/>
  <CoSimulation modelIdentifier="msd3" canHandleVariableCommunicationStepSize="true"
    providesDirectionalDerivatives="true"/>
  <ModelVariables>{{variables}}
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies="1"/>
    <Output valueReference="7" dependencies="1 2 5"/>
    <Output valueReference="12" dependencies="1"/>
    <ContinuousStateDerivative valueReference="3" dependencies="2"/>
    <ContinuousStateDerivative valueReference="4" dependencies="1 2 5"/>
    <InitialUnknown valueReference="3"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="6"/>
    <InitialUnknown valueReference="7"/>
    <InitialUnknown valueReference="12"/>
  </ModelStructure>
</fmiModelDescription>
'''

MSD3_XML = _MSD3_MD.replace('{variables}', _MSD3_VARIABLES)
MSD3_ARRAY_XML = _MSD3_MD.replace('{variables}', _MSD3_VARIABLES + '''
    <Float64 name="xs" valueReference="20" causality="local" variability="continuous" initial="calculated">
      <Dimension start="2"/>
    </Float64>''')


def compiler():
    """The C compiler ($CC, cc or gcc), or None."""
    return shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')


def build_fmi3_fmu(folder, name, c_source, model_description, *, cflags=(), validate=True,
                   fmu_name=None):
    """Compile ``c_source`` (modelIdentifier ``name``) against fmpy's FMI
    headers, zip it with ``model_description`` as ``folder/<fmu_name or
    name>.fmu`` with the binary in ``binaries/<fmpy.platform_tuple>/`` (the
    FMI 3.0 folder naming), check it with fmpy's validator (unless
    ``validate`` is False) and return its path.  ``cflags`` go to the
    compiler (e.g. ``['-DNO_DERIVATIVES']``)."""
    import fmpy
    from fmpy.validation import validate_fmu
    cc = compiler()
    if cc is None:
        raise RuntimeError('no C compiler')
    headers = os.path.join(os.path.dirname(fmpy.__file__), 'c-code')
    folder.mkdir(parents=True, exist_ok=True)
    src = folder / f'{name}.c'
    src.write_text(c_source)
    lib = folder / f'{name}{fmpy.sharedLibraryExtension}'
    subprocess.run([cc, '-shared', '-fPIC', '-O2', '-Wall', *cflags, '-I', headers, str(src),
                    '-o', str(lib), '-lm'], check=True)
    path = folder / f'{fmu_name or name}.fmu'
    with zipfile.ZipFile(path, 'w') as zf:
        zf.writestr('modelDescription.xml', model_description)
        zf.write(lib, f'binaries/{fmpy.platform_tuple}/{lib.name}')
    if validate:
        problems = validate_fmu(str(path))
        assert problems == [], problems
    return path


def fmpy_me(path, stop_time, **kw):
    """fmpy's Model Exchange run of the FMU at ``path``: CVode, relative
    tolerance 1e-10, output every 0.01 s, events recorded (``kw``
    overrides)."""
    import fmpy
    kw.setdefault('fmi_type', 'ModelExchange')
    kw.setdefault('solver', 'CVode')
    kw.setdefault('relative_tolerance', 1e-10)
    kw.setdefault('output_interval', 0.01)
    return fmpy.simulate_fmu(str(path), stop_time=stop_time, **kw)


def fmpy_cs(path, stop_time, step, **kw):
    """fmpy's Co-Simulation run of the FMU at ``path`` with communication
    step ``step`` (``kw`` overrides)."""
    import fmpy
    kw.setdefault('fmi_type', 'CoSimulation')
    return fmpy.simulate_fmu(str(path), stop_time=stop_time, output_interval=step, **kw)
