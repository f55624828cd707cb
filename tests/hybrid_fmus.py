"""Hand-written FMI 2.0 test FMUs with events (ME and CS in one binary), as
C sources and model descriptions for the ``build_c_fmu`` fixture of
conftest.py, plus fmpy's own simulation of them as a reference:

``BALL_C``, ``BALL_XML``
    bouncing ball (modelIdentifier ``ball``): state events.
``STAIR_C``, ``STAIR_XML``
    stair (modelIdentifier ``stair``): time events, a discrete Real input,
    Integer and Boolean outputs.
``COUNTER_C``, ``COUNTER_XML``
    counter (modelIdentifier ``counter``): no continuous states at all,
    time events at t = 1, 2, 3, ..., a discrete Real output ``y = gain *
    count`` and an Integer output ``count`` (like the Modelica Reference
    FMU ``Stair``).
``fmpy_reference(path, stop_time, **kw)``
    fmpy's ModelExchange run (CVode, rtol 1e-10) of a built FMU.
``fmpy_event_times(result, name)``
    the times at which an Integer output of a result increases.
``ball_analytic(t, ...)``, ``ball_impact_times(...)``, ``stair_analytic(t, ...)``
    the exact solutions below, vectorised over ``t``.

Bouncing ball, analytic solution (h0 = 1, g = 9.81, e = 0.7, v(0) = 0)::

    first impact     t1 = sqrt(2 h0 / g) = 0.451523...,  impact speed v1 = g t1
    rebound k        speed after the k-th impact  w_k = e**k v1   (k = 1, 2, ...)
    impact k + 1     t_{k+1} = t_k + 2 w_k / g = t_k + 2 e**k t1, so
                     t_k = t1 (1 + 2 e (1 - e**(k-1)) / (1 - e))
                     t1 = 0.4515236, t2 = 1.0836567, t3 = 1.5261499
    between impacts  h = w_k s - g s**2 / 2,  v = w_k - g s,  s = t - t_k
    Zeno cut         a rebound slower than 1e-3 m/s ends the bouncing: the ball
                     then rests at h = v = 0.  With the defaults that is the
                     24th impact, at t_24 = 2.5580...; ``bounces`` counts every
                     impact, the last one included (24 from then on).

Stair, analytic solution (t0 = 0, constant gain)::

    y(t) = count(t) = floor(t)   (time events at t = 1, 2, 3, ...; right-continuous)
    odd(t) = count(t) is odd
    x(t) = gain (k (k - 1) / 2 + k (t - k)),  k = floor(t)
           piecewise *linear* (der(x) = gain y is piecewise constant), continuous,
           x(k) = gain k (k - 1) / 2 at the integers: x(1) = 0, x(2) = 1, x(3) = 3.
    A piecewise-constant gain (changed at event instants) makes x the integral
    of gain(t) floor(t).

Conventions shared by both FMUs: value references start at 0 per type, every
fmi2 function is defined (FMU state and directional derivatives are the
stubs conftest appends), fmi2Reset restores the start values, Co-Simulation
accepts any communication step.
"""

import numpy as np

__all__ = ['BALL_C', 'BALL_XML', 'STAIR_C', 'STAIR_XML', 'COUNTER_C',
           'COUNTER_XML', 'fmpy_reference',
           'fmpy_event_times', 'ball_analytic', 'ball_impact_times',
           'stair_analytic']

COUNTER_GUID = '{5b0e7a3c-2d4f-4e61-9a8b-0c0a17e00003}'
BALL_GUID = '{5b0e7a3c-2d4f-4e61-9a8b-0ba11f000001}'
STAIR_GUID = '{5b0e7a3c-2d4f-4e61-9a8b-057a1e000002}'

# Functions that both FMUs define identically (after their model specific part).
_COMMON_C = r'''
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String s[])
{ (void)c; (void)l; (void)n; (void)s; return fmi2OK; }
void fmi2FreeInstance(fmi2Component c) { M *m = (M *)c; if (m) m->cb->freeMemory(m); }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *e, fmi2Boolean *t)
{ (void)c; (void)a; *e = fmi2False; *t = fmi2False; return fmi2OK; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((M *)c)->t = t; return fmi2OK; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[])
{ (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { (void)c; (void)k; (void)v; return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { (void)c; (void)k; (void)v; return fmi2Error; }
'''

BALL_C = r'''
#include <math.h>
#include <string.h>
#include "fmi2Functions.h"
/* Bouncing ball.  Real vr: 0 h, 1 der(h), 2 v, 3 der(v), 4 g, 5 e, 6 h_out, 7 v_out;
   Integer vr: 0 bounces.  Event indicator z = h (while bouncing).
   Zeno: an impact whose rebound speed e |v| is below VMIN ends the bouncing for good.
   The ball then rests: h = v = 0, der(h) = der(v) = 0, no more events, and the event
   indicator is held at 1 instead of h (an indicator sitting on 0 for ever would invite
   spurious crossings; with it at 1 none can occur).  Assumes h0 > 0 and g > 0. */
#define VMIN 1e-3      /* rebound speed below which the ball comes to rest */
#define SUBSTEP 1e-4   /* Co-Simulation: internal sub-step */
typedef struct { double h, v, g, e, t; int bounces, resting; const fmi2CallbackFunctions *cb; } M;
static void start(M *m) { m->h = 1.0; m->v = 0.0; m->g = 9.81; m->e = 0.7; m->t = 0.0;
                          m->bounces = 0; m->resting = 0; }
/* one impact (the ball is at h <= 0 moving down): rebound, or rest (Zeno cut) */
static void bounce(M *m) {
    m->h = 0.0; m->v = -m->e * m->v; m->bounces++;
    if (fabs(m->v) < VMIN) { m->v = 0.0; m->resting = 1; } }
static double dh(const M *m) { return m->resting ? 0.0 : m->v; }
static double dv(const M *m) { return m->resting ? 0.0 : -m->g; }
/* time to the next impact in free flight: the first root s >= 0 of h + v s - g s^2 / 2,
   in the cancellation-free form for either sign of v; HUGE_VAL if none */
static double impact_in(const M *m) {
    double d;
    if (m->h <= 0.0 && m->v < 0.0) return 0.0;
    d = m->v * m->v + 2.0 * m->g * m->h;
    if (d < 0.0) return HUGE_VAL;
    d = sqrt(d);
    if (m->v < 0.0) return 2.0 * m->h / (d - m->v);
    return m->g > 0.0 ? (m->v + d) / m->g : HUGE_VAL; }
/* Co-Simulation: exact free flight over dt (the motion is quadratic), every impact
   inside dt located by impact_in and handled at its time */
static void fly(M *m, double dt) {
    while (dt > 0.0 && !m->resting) {
        double s = impact_in(m);
        if (s > dt) { m->h += dt * (m->v - 0.5 * m->g * dt); m->v -= m->g * dt; return; }
        m->v -= m->g * s; dt -= s; bounce(m); } }
static double *ref(M *m, fmi2ValueReference r) {
    switch (r) { case 0: return &m->h; case 2: return &m->v; case 4: return &m->g; case 5: return &m->e; }
    return NULL; }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m; (void)name; (void)type; (void)loc; (void)vis; (void)log;
    if (!guid || strcmp(guid, "GUID") != 0) return NULL;
    m = (M *)cb->allocateMemory(1, sizeof(M));
    if (!m) return NULL;
    start(m); m->cb = cb;
    return m; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e)
{ (void)a; (void)b; (void)d; (void)e; ((M *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { start((M *)c); return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) {
        double *p = ref(m, vr[i]);
        if (p) val[i] = *p;
        else if (vr[i] == 1) val[i] = dh(m);
        else if (vr[i] == 3) val[i] = dv(m);
        else if (vr[i] == 6) val[i] = m->h;
        else if (vr[i] == 7) val[i] = m->v;
        else return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) { double *p = ref(m, vr[i]); if (!p) return fmi2Error; *p = val[i]; }
    return fmi2OK; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    size_t i;
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((M *)c)->bounces; }
    return fmi2OK; }
#define NOPE(name, T) fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
NOPE(fmi2GetBoolean, fmi2Boolean) NOPE(fmi2GetString, fmi2String)
NOPE(fmi2SetInteger, const fmi2Integer) NOPE(fmi2SetBoolean, const fmi2Boolean) NOPE(fmi2SetString, const fmi2String)
/* state event: the ball reached the floor moving down.  No tolerance: the importer must
   stop on or after the crossing it located (where z = h <= 0), as CVode does */
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    M *m = (M *)c;
    memset(e, 0, sizeof(*e));
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) {
        bounce(m); e->valuesOfContinuousStatesChanged = fmi2True; }
    return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ M *m = (M *)c; if (n != 2) return fmi2Error; m->h = x[0]; m->v = x[1]; return fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{ M *m = (M *)c; if (n != 2) return fmi2Error; dx[0] = dh(m); dx[1] = dv(m); return fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{ M *m = (M *)c; if (n != 1) return fmi2Error; z[0] = m->resting ? 1.0 : m->h; return fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ M *m = (M *)c; if (n != 2) return fmi2Error; x[0] = m->h; x[1] = m->v; return fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; if (n != 2) return fmi2Error; x[0] = x[1] = 1.0; return fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean nsp) {
    /* fixed sub-steps of at most SUBSTEP, each flown exactly with its impacts */
    M *m = (M *)c; int i, n; double dt; (void)t; (void)nsp;
    if (H < 0.0) return fmi2Error;
    n = (int)ceil(H / SUBSTEP - 1e-9); if (n < 1) n = 1;
    dt = H / n;
    for (i = 0; i < n; i++) fly(m, dt);
    m->t += H; return fmi2OK; }
'''.replace('"GUID"', '"' + BALL_GUID + '"') + _COMMON_C

BALL_XML = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BouncingBall" guid="{BALL_GUID}"
  generationTool="nfblocks tests (hand-written)" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="ball" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="ball" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="local" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real derivative="3"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="9.81"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="0.7" min="0" max="1"/></ScalarVariable>
    <ScalarVariable name="h_out" valueReference="6" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="v_out" valueReference="7" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="0" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="7" dependencies="1"/><Unknown index="8" dependencies="3"/><Unknown index="9" dependencies=""/></Outputs>
    <Derivatives><Unknown index="2" dependencies="3"/><Unknown index="4" dependencies=""/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="4"/><Unknown index="7"/><Unknown index="8"/><Unknown index="9"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''

# What the two time-event FMUs (Stair, Counter) share: a model ``M`` with
# fields ``t``, ``next``, ``count``, ``cb`` and a ``start(m, t0)``; the count
# steps at t = 1, 2, 3, ... and is Integer vr 0.
_TIME_EVENTS_C = r'''
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m; (void)name; (void)type; (void)loc; (void)vis; (void)log;
    if (!guid || strcmp(guid, "GUID") != 0) return NULL;
    m = (M *)cb->allocateMemory(1, sizeof(M));
    if (!m) return NULL;
    start(m, 0.0); m->cb = cb;
    return m; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e)
{ M *m = (M *)c; (void)a; (void)b; (void)d; (void)e; m->t = t0; m->next = floor(t0 + TTOL) + 1.0; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { start((M *)c, 0.0); return fmi2OK; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    size_t i;
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((M *)c)->count; }
    return fmi2OK; }
/* time events: every integer time reached (within TTOL) steps y; the next one is announced */
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    M *m = (M *)c;
    memset(e, 0, sizeof(*e));
    while (m->t >= m->next - TTOL) { m->count++; m->next += 1.0; }
    e->nextEventTimeDefined = fmi2True; e->nextEventTime = m->next;
    return fmi2OK; }
'''

STAIR_C = (r'''
#include <math.h>
#include <string.h>
#include "fmi2Functions.h"
/* Stair.  Real vr: 0 x, 1 der(x), 2 y, 3 x_out, 4 gain (discrete input);
   Integer vr: 0 count; Boolean vr: 0 odd.
   y = count steps by +1 at each time event t = 1, 2, 3, ... (y = 0 on [t0, 1) for t0 = 0),
   der(x) = gain * y.  No event indicators: the events are announced by nextEventTime. */
#define TTOL 1e-12     /* a time event fires at t >= next - TTOL */
typedef struct { double x, gain, t, next; int count; const fmi2CallbackFunctions *cb; } M;
static void start(M *m, double t0) { m->x = 0.0; m->gain = 1.0; m->t = t0; m->count = 0;
                                     m->next = floor(t0 + TTOL) + 1.0; }
''' + _TIME_EVENTS_C + r'''
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: case 3: val[i] = m->x; break;
        case 1: val[i] = m->gain * m->count; break;
        case 2: val[i] = m->count; break;
        case 4: val[i] = m->gain; break;
        default: return fmi2Error; } }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 0) m->x = val[i];
        else if (vr[i] == 4) m->gain = val[i];
        else return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    size_t i;
    for (i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((M *)c)->count % 2 ? fmi2True : fmi2False; }
    return fmi2OK; }
#define NOPE(name, T) fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
NOPE(fmi2GetString, fmi2String)
NOPE(fmi2SetInteger, const fmi2Integer) NOPE(fmi2SetBoolean, const fmi2Boolean) NOPE(fmi2SetString, const fmi2String)
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ if (n != 1) return fmi2Error; ((M *)c)->x = x[0]; return fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{ M *m = (M *)c; if (n != 1) return fmi2Error; dx[0] = m->gain * m->count; return fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)c; (void)z; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ if (n != 1) return fmi2Error; x[0] = ((M *)c)->x; return fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; if (n != 1) return fmi2Error; x[0] = 1.0; return fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean nsp) {
    /* exact: x is linear between events; the events in (t, t + H] (within TTOL) are handled
       at their times, so the outputs at t + H are the values after an event there */
    M *m = (M *)c; double s = m->t, end = m->t + H; (void)t; (void)nsp;
    if (H < 0.0) return fmi2Error;
    while (m->next <= end + TTOL) {
        m->x += m->gain * m->count * (m->next - s); s = m->next; m->count++; m->next += 1.0; }
    m->x += m->gain * m->count * (end - s);
    m->t = end; return fmi2OK; }
''').replace('"GUID"', '"' + STAIR_GUID + '"') + _COMMON_C

STAIR_XML = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stair" guid="{STAIR_GUID}"
  generationTool="nfblocks tests (hand-written)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="stair" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="stair" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="discrete" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="x_out" valueReference="3" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="4" causality="input" variability="discrete"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="0" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="odd" valueReference="0" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3" dependencies=""/><Unknown index="4" dependencies="1"/><Unknown index="6" dependencies=""/><Unknown index="7" dependencies=""/></Outputs>
    <Derivatives><Unknown index="2" dependencies="5"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="3"/><Unknown index="4"/><Unknown index="6"/><Unknown index="7"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


COUNTER_C = (r'''
#include <math.h>
#include <string.h>
#include "fmi2Functions.h"
/* Counter: no continuous states.  Real vr: 0 y, 1 gain (parameter); Integer vr: 0 count.
   count steps by +1 at each time event t = 1, 2, 3, ... (0 on [t0, 1) for t0 = 0);
   y = gain * count.  The events are announced by nextEventTime. */
#define TTOL 1e-12
typedef struct { double gain, t, next; int count; const fmi2CallbackFunctions *cb; } M;
static void start(M *m, double t0) { m->gain = 1.0; m->t = t0; m->count = 0;
                                     m->next = floor(t0 + TTOL) + 1.0; }
''' + _TIME_EVENTS_C + r'''
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 0) val[i] = m->gain * m->count;
        else if (vr[i] == 1) val[i] = m->gain;
        else return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real val[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) { if (vr[i] != 1) return fmi2Error; m->gain = val[i]; }
    return fmi2OK; }
#define NOPE(name, T) fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
    { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
NOPE(fmi2GetBoolean, fmi2Boolean) NOPE(fmi2GetString, fmi2String)
NOPE(fmi2SetInteger, const fmi2Integer) NOPE(fmi2SetBoolean, const fmi2Boolean) NOPE(fmi2SetString, const fmi2String)
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ (void)c; (void)x; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{ (void)c; (void)dx; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)c; (void)z; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; (void)x; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{ (void)c; (void)x; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean nsp) {
    M *m = (M *)c; double end = m->t + H; (void)t; (void)nsp;
    if (H < 0.0) return fmi2Error;
    while (m->next <= end + TTOL) { m->count++; m->next += 1.0; }
    m->t = end; return fmi2OK; }
''').replace('"GUID"', '"' + COUNTER_GUID + '"') + _COMMON_C

COUNTER_XML = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Counter" guid="{COUNTER_GUID}"
  generationTool="nfblocks tests (hand-written)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="counter" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="counter" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="3"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="discrete" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="0" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="3" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="1"/><Unknown index="3"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''

def fmpy_reference(path, stop_time, **kw):
    """fmpy's own ModelExchange simulation of the FMU at ``path`` over
    [0, stop_time]: CVode with relative tolerance 1e-10 (its absolute
    tolerance is that times the state nominals, 1 here), output every 0.01
    s, events recorded (two rows at an event time: before and after the
    event).  ``kw`` goes to ``fmpy.simulate_fmu`` and overrides these
    defaults (``input=`` for the stair's gain: fmpy holds a discrete input
    sample by sample and applies a change as an input event).  Returns the
    structured result array (one field per recorded variable, and
    ``'time'``).

    The ball needs the tight tolerance: fmpy's absolute tolerance is rtol
    times the nominal 1, so at rtol 1e-5 (fmpy's default) or 1e-6 CVode
    cannot resolve the last, micrometre-high bounces and the ball falls
    through the floor after 16 or 19 impacts; from rtol 1e-8 all 24 impacts
    come out, the first three within ~2e-8 s (~2e-10 s at 1e-10)."""
    import fmpy
    kw.setdefault('fmi_type', 'ModelExchange')
    kw.setdefault('solver', 'CVode')
    kw.setdefault('relative_tolerance', 1e-10)
    kw.setdefault('output_interval', 0.01)
    return fmpy.simulate_fmu(str(path), stop_time=stop_time, **kw)


def fmpy_event_times(result, name='bounces'):
    """The times at which the Integer (or Boolean, or discrete Real) output
    ``name`` of an fmpy result increases: the event times themselves for a
    ModelExchange run with recorded events, the first communication point
    after each event for a Co-Simulation run."""
    t = np.asarray(result['time'], dtype=float)
    y = np.asarray(result[name], dtype=float)
    return t[1:][np.diff(y) > 0]


def _ball_impacts(h0, g, e, vmin):
    """Impact times and rebound speeds of the ball from rest at h0 > 0, up
    to the impact whose rebound is slower than vmin (rebound 0 there)."""
    t = [np.sqrt(2.0 * h0 / g)]
    w = [e * g * t[0]]
    while w[-1] >= vmin:
        t.append(t[-1] + 2.0 * w[-1] / g)
        w.append(e * w[-1])
    w[-1] = 0.0
    return np.array(t), np.array(w)


def ball_analytic(t, h0=1.0, g=9.81, e=0.7, vmin=1e-3):
    """Exact (h, v, bounces) of BALL at the times ``t`` (from rest at h0,
    t0 = 0, with the FMU's Zeno cut), right-continuous at the impacts.
    ``ball_impact_times`` gives the impact times."""
    t = np.asarray(t, dtype=float)
    ti, w = _ball_impacts(h0, g, e, vmin)
    k = np.searchsorted(ti, t, side='right')        # impacts at or before t
    s = np.where(k > 0, t - ti[np.maximum(k - 1, 0)], t)
    w0 = np.where(k > 0, w[np.maximum(k - 1, 0)], 0.0)
    h = np.where(k > 0, w0 * s - 0.5 * g * s * s, h0 - 0.5 * g * t * t)
    v = np.where(k > 0, w0 - g * s, -g * t)
    rest = k >= len(ti)
    h = np.where(rest, 0.0, h)
    v = np.where(rest, 0.0, v)
    return h, v, k


def ball_impact_times(h0=1.0, g=9.81, e=0.7, vmin=1e-3):
    """All exact impact times of BALL (the last one brings it to rest)."""
    return _ball_impacts(h0, g, e, vmin)[0]


def stair_analytic(t, gain=1.0):
    """Exact (x, y, count, odd) of STAIR at the times ``t`` (t0 = 0,
    constant gain), right-continuous at the time events."""
    t = np.asarray(t, dtype=float)
    k = np.floor(t + 1e-12)
    x = gain * (k * (k - 1) / 2 + k * (t - k))
    return x, k, k.astype(int), k.astype(int) % 2 == 1
