/*
 * nfblocks_arm2 -- planar two-link elbow arm of Theodoridis et al. (IJRA 2011),
 * section 6 (Lewis, Abdallah & Dawson 1993), as an FMI 2.0 FMU with both the
 * Model Exchange and the Co-Simulation interface in one shared library.
 *
 *   tau = M(q) ddq + Vm(q, dq) dq + G(q) + tau_d       (no friction)
 *   ddq = M(q)^-1 (tau - N(q, dq) - tau_d),   N = Vm dq + G
 *
 *   M11 = (m1+m2) a1^2 + m2 a2^2 + 2 m2 a1 a2 cos q2
 *   M12 = m2 a2^2 + m2 a1 a2 cos q2,   M22 = m2 a2^2
 *   N1  = -m2 a1 a2 (2 dq1 dq2 + dq2^2) sin q2 + (m1+m2) g a1 cos q1 + m2 g a2 cos(q1+q2)
 *   N2  =  m2 a1 a2 dq1^2 sin q2 + m2 g a2 cos(q1+q2)
 *
 * States q1, q2, dq1, dq2 (also the outputs); inputs tau1, tau2, tau_d1, tau_d2;
 * parameters m1, a1, a2, g and h_max (fixed: set before initialization) and
 * the payload m2 (tunable: also settable after initialization, in Event Mode
 * (Model Exchange) or between fmi2DoStep calls (Co-Simulation); it must stay
 * finite and > 0).  Nothing is derived from the parameters ahead of time, so
 * a new m2 acts on the next derivative or step.
 *
 * fmi2GetDirectionalDerivative: analytic partial derivatives of the outputs
 * and the state derivatives with respect to the states and the inputs,
 *   d ddq/dq_k = -M^-1 (dM/dq_k ddq + dN/dq_k),   d ddq/d dq = -M^-1 dN/d dq,
 *   d ddq/d tau = M^-1,   d ddq/d tau_d = -M^-1
 * (the formulas of nfblocks.models.kernels.forward_jacobians, written out for
 * two links in arm_jacobian below).
 *
 * Co-Simulation: fmi2DoStep(t, H) integrates with the classical fixed-step
 * fourth-order Runge-Kutta method, the inputs held constant over the step
 * (zero-order hold; no input derivatives), using n = ceil(H / h_max) equal
 * internal steps of length h = H / n <= min(H, h_max).  h_max is a parameter
 * (default 1e-3 s).  A non-finite input makes doStep return fmi2Error; a state
 * that becomes non-finite makes it return fmi2Discard (the state is left at
 * the start of the step).
 *
 * Model Exchange: no event indicators, no time events, completedIntegratorStep
 * not needed.  Derivatives and outputs are computed from the current time,
 * states, inputs and parameters on every call (no cached results).
 *
 * The value references below must match modelDescription.xml
 * (tests/test_fmu.py checks it).
 */

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_IDENTIFIER_STRING "nfblocks_arm2"
#define MODEL_GUID "{5f0c2a8e-7b1d-4e3a-9c6f-2d8b4a1e0c73}"

/* value references */
enum {
    VR_Q1 = 0, VR_Q2, VR_DQ1, VR_DQ2,            /* states and outputs   */
    VR_DER_Q1, VR_DER_Q2, VR_DER_DQ1, VR_DER_DQ2,/* state derivatives    */
    VR_TAU1, VR_TAU2, VR_TAUD1, VR_TAUD2,        /* inputs               */
    VR_M1, VR_M2, VR_A1, VR_A2, VR_G,            /* parameters           */
    VR_HMAX,                                     /* CS internal step bound */
    N_VR
};

#define N_STATES 4

typedef enum {
    MODE_INSTANTIATED, MODE_INIT, MODE_EVENT, MODE_CONTINUOUS,
    MODE_STEP_COMPLETE, MODE_TERMINATED, MODE_ERROR
} Mode;

typedef struct {
    fmi2Real r[N_VR];   /* values by value reference (derivatives unused) */
    fmi2Real time;
    fmi2Type type;
    Mode mode;
    fmi2Boolean loggingOn;
    fmi2String instanceName;  /* owned copy */
    const fmi2CallbackFunctions *cb;
} Instance;

static const fmi2Real START[N_VR] = {
    0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0,
    1.0, 1.0, 1.0, 1.0, 9.8,
    1e-3
};

static void logmsg(Instance *c, fmi2Status status, const char *category, const char *msg)
{
    if (c == NULL || c->cb == NULL || c->cb->logger == NULL) return;
    if (status == fmi2OK && !c->loggingOn) return;
    c->cb->logger(c->cb->componentEnvironment, c->instanceName, status, category, "%s", msg);
}

static fmi2Status fail(Instance *c, const char *msg)
{
    logmsg(c, fmi2Error, "logStatusError", msg);
    return fmi2Error;
}

static void reset_values(Instance *c)
{
    memcpy(c->r, START, sizeof(START));
    c->time = 0.0;
}

/* The terms of eq. 11 at x = (q1, q2, dq1, dq2), p = value array (params,
 * inputs): M = [[M11, M12], [M12, M22]], b = tau - N - tau_d, det M, and
 * ddq = M^-1 b; written once, for the right-hand side and its Jacobian. */
typedef struct {
    fmi2Real h, c2, s2, M11, M12, M22, b1, b2, det, ddq1, ddq2;
} Terms;

static void arm_terms(const fmi2Real *p, const fmi2Real *x, Terms *T)
{
    const fmi2Real m1 = p[VR_M1], m2 = p[VR_M2], a1 = p[VR_A1], a2 = p[VR_A2], g = p[VR_G];
    const fmi2Real q1 = x[0], q2 = x[1], dq1 = x[2], dq2 = x[3];
    const fmi2Real c1 = cos(q1), c12 = cos(q1 + q2);
    fmi2Real N1, N2;
    T->c2 = cos(q2);
    T->s2 = sin(q2);
    T->h = m2 * a1 * a2;
    T->M11 = (m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2.0 * T->h * T->c2;
    T->M12 = m2 * a2 * a2 + T->h * T->c2;
    T->M22 = m2 * a2 * a2;
    N1 = -T->h * (2.0 * dq1 * dq2 + dq2 * dq2) * T->s2
         + (m1 + m2) * g * a1 * c1 + m2 * g * a2 * c12;
    N2 = T->h * dq1 * dq1 * T->s2 + m2 * g * a2 * c12;
    T->b1 = p[VR_TAU1] - N1 - p[VR_TAUD1];
    T->b2 = p[VR_TAU2] - N2 - p[VR_TAUD2];
    T->det = T->M11 * T->M22 - T->M12 * T->M12;
    T->ddq1 = (T->M22 * T->b1 - T->M12 * T->b2) / T->det;
    T->ddq2 = (T->M11 * T->b2 - T->M12 * T->b1) / T->det;
}

/* right-hand side: x = (q1, q2, dq1, dq2), p = value array (params, inputs) */
static void rhs(const fmi2Real *p, const fmi2Real *x, fmi2Real *dx)
{
    Terms T;
    arm_terms(p, x, &T);
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = T.ddq1;
    dx[3] = T.ddq2;
}

/* Columns of the Jacobian: the knowns of fmi2GetDirectionalDerivative. */
#define N_KNOWNS 8      /* q1, q2, dq1, dq2, tau1, tau2, tau_d1, tau_d2 */

/* The known's column for value reference k, or -1 if k is not a known
 * (the knowns are the states and the inputs). */
static int known_column(fmi2ValueReference k)
{
    if (k <= VR_DQ2) return (int)k;
    if (k >= VR_TAU1 && k <= VR_TAUD2) return (int)(k - VR_TAU1) + N_STATES;
    return -1;
}

/* Analytic Jacobian of the right-hand side:
 *   J[i][j] = d dx_i / d w_j,  dx = (der q1, der q2, der dq1, der dq2),
 *   w = (q1, q2, dq1, dq2, tau1, tau2, tau_d1, tau_d2).
 * With ddq = M^-1 b, b = tau - N - tau_d, N = Vm dq + G (no friction):
 *   d ddq/dq_k  = -M^-1 (dM/dq_k ddq + dN/dq_k)    (dM/dq1 = 0)
 *   d ddq/d dq  = -M^-1 dN/d dq
 *   d ddq/d tau =  M^-1,   d ddq/d tau_d = -M^-1
 * where, with h = m2 a1 a2, s1 = sin q1, s12 = sin(q1 + q2),
 *   dM11/dq2 = -2 h s2,  dM12/dq2 = -h s2,  dM22/dq2 = 0
 *   dN1/dq1 = -(m1+m2) g a1 s1 - m2 g a2 s12
 *   dN1/dq2 = -h (2 dq1 dq2 + dq2^2) c2 - m2 g a2 s12
 *   dN2/dq1 = -m2 g a2 s12,   dN2/dq2 = h dq1^2 c2 - m2 g a2 s12
 *   dN1/d dq1 = -2 h dq2 s2,  dN1/d dq2 = -2 h (dq1 + dq2) s2
 *   dN2/d dq1 =  2 h dq1 s2,  dN2/d dq2 = 0
 * (nfblocks.models.kernels.forward_jacobians for n = 2). */
static void arm_jacobian(const fmi2Real *p, const fmi2Real *x, fmi2Real J[N_STATES][N_KNOWNS])
{
    const fmi2Real m1 = p[VR_M1], m2 = p[VR_M2], a1 = p[VR_A1], a2 = p[VR_A2], g = p[VR_G];
    const fmi2Real q1 = x[0], q2 = x[1], dq1 = x[2], dq2 = x[3];
    const fmi2Real s1 = sin(q1), s12 = sin(q1 + q2);
    const fmi2Real G2s = m2 * g * a2 * s12;                 /* -dG2/dq1 = -dG2/dq2 */
    const fmi2Real G1s = (m1 + m2) * g * a1 * s1 + G2s;     /* -dG1/dq1 */
    fmi2Real h, c2, s2, i11, i12, i22, ddq1, ddq2;
    /* v[k] = dM/dq_k ddq + dN/dq_k (columns k = q1, q2), w[k] = dN/d dq_k */
    fmi2Real v[2][2], w[2][2];
    Terms T;
    int k, j;
    arm_terms(p, x, &T);
    h = T.h;
    c2 = T.c2;
    s2 = T.s2;
    ddq1 = T.ddq1;
    ddq2 = T.ddq2;
    /* M^-1 = [[i11, i12], [i12, i22]] */
    i11 = T.M22 / T.det;
    i12 = -T.M12 / T.det;
    i22 = T.M11 / T.det;
    v[0][0] = -G1s;
    v[0][1] = -G2s;
    v[1][0] = -2.0 * h * s2 * ddq1 - h * s2 * ddq2
              - h * (2.0 * dq1 * dq2 + dq2 * dq2) * c2 - G2s;
    v[1][1] = -h * s2 * ddq1 + h * dq1 * dq1 * c2 - G2s;
    w[0][0] = -2.0 * h * dq2 * s2;
    w[0][1] = 2.0 * h * dq1 * s2;
    w[1][0] = -2.0 * h * (dq1 + dq2) * s2;
    w[1][1] = 0.0;
    for (j = 0; j < N_STATES; j++)
        for (k = 0; k < N_KNOWNS; k++) J[j][k] = 0.0;
    J[0][2] = 1.0;                                  /* der(q1) = dq1 */
    J[1][3] = 1.0;                                  /* der(q2) = dq2 */
    for (k = 0; k < 2; k++) {
        J[2][k]     = -(i11 * v[k][0] + i12 * v[k][1]);
        J[3][k]     = -(i12 * v[k][0] + i22 * v[k][1]);
        J[2][2 + k] = -(i11 * w[k][0] + i12 * w[k][1]);
        J[3][2 + k] = -(i12 * w[k][0] + i22 * w[k][1]);
    }
    J[2][4] = i11;  J[2][5] = i12;  J[2][6] = -i11;  J[2][7] = -i12;
    J[3][4] = i12;  J[3][5] = i22;  J[3][6] = -i12;  J[3][7] = -i22;
}

static fmi2Status check_parameters(Instance *c)
{
    const fmi2Real *p = c->r;
    if (!(p[VR_M1] > 0.0) || !isfinite(p[VR_M1])) return fail(c, "parameter m1 must be finite and > 0");
    if (!(p[VR_M2] > 0.0) || !isfinite(p[VR_M2])) return fail(c, "parameter m2 must be finite and > 0");
    if (!(p[VR_A1] > 0.0) || !isfinite(p[VR_A1])) return fail(c, "parameter a1 must be finite and > 0");
    if (!(p[VR_A2] > 0.0) || !isfinite(p[VR_A2])) return fail(c, "parameter a2 must be finite and > 0");
    if (!isfinite(p[VR_G])) return fail(c, "parameter g must be finite");
    if (!(p[VR_HMAX] > 0.0) || !isfinite(p[VR_HMAX])) return fail(c, "parameter h_max must be > 0");
    return fmi2OK;
}

/* ---------------------------------------------------------------- common */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn,
                               size_t nCategories, const fmi2String categories[])
{
    Instance *c = (Instance *)comp;
    (void)nCategories; (void)categories;
    if (c == NULL) return fmi2Error;
    c->loggingOn = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *c;
    size_t len;
    char *name;
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    if (instanceName == NULL) instanceName = "";
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "GUID mismatch: expected %s", MODEL_GUID);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) return NULL;
    c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (c == NULL) return NULL;
    len = strlen(instanceName);
    name = (char *)functions->allocateMemory(len + 1, 1);
    if (name == NULL) { functions->freeMemory(c); return NULL; }
    memcpy(name, instanceName, len + 1);
    c->instanceName = name;
    c->cb = functions;
    c->type = fmuType;
    c->loggingOn = loggingOn;
    c->mode = MODE_INSTANTIATED;
    reset_values(c);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return;
    c->cb->freeMemory((void *)c->instanceName);
    c->cb->freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = (Instance *)comp;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (c == NULL) return fmi2Error;
    if (c->mode != MODE_INSTANTIATED) return fail(c, "fmi2SetupExperiment: not in instantiated mode");
    c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (c->mode != MODE_INSTANTIATED) return fail(c, "fmi2EnterInitializationMode: not in instantiated mode");
    c->mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    fmi2Status s;
    if (c == NULL) return fmi2Error;
    if (c->mode != MODE_INIT) return fail(c, "fmi2ExitInitializationMode: not in initialization mode");
    s = check_parameters(c);
    if (s != fmi2OK) { c->mode = MODE_ERROR; return s; }
    c->mode = (c->type == fmi2ModelExchange) ? MODE_EVENT : MODE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    reset_values(c);
    c->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *c = (Instance *)comp;
    fmi2Real dx[N_STATES];
    int have_dx = 0;
    size_t i;
    if (c == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(c, "fmi2GetReal: NULL argument");
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference k = vr[i];
        if (k >= N_VR) return fail(c, "fmi2GetReal: unknown value reference");
        if (k >= VR_DER_Q1 && k <= VR_DER_DQ2) {
            if (!have_dx) { rhs(c->r, c->r, dx); have_dx = 1; }
            value[i] = dx[k - VR_DER_Q1];
        } else {
            value[i] = c->r[k];
        }
    }
    return fmi2OK;
}

static const char *const PARAM_NAME[] = { "m1", "m2", "a1", "a2", "g", "h_max" };

/* Why the value reference k cannot be set to v now (NULL if it can). */
static const char *set_real_refusal(const Instance *c, fmi2ValueReference k, fmi2Real v)
{
    const int before_init = (c->mode == MODE_INSTANTIATED || c->mode == MODE_INIT);
    if (k >= N_VR) return "unknown value reference";
    if (k >= VR_DER_Q1 && k <= VR_DER_DQ2) return "state derivatives cannot be set";
    if (k <= VR_DQ2 && !before_init)
        return "states can only be set before initialization "
               "(Model Exchange: use fmi2SetContinuousStates)";
    if (k >= VR_M1 && !before_init) {
        if (k != VR_M2) return "fixed";
        if (c->mode == MODE_TERMINATED || c->mode == MODE_ERROR)
            return "parameters cannot be set after fmi2Terminate or an error";
        if (c->type == fmi2ModelExchange && c->mode != MODE_EVENT)
            return "the tunable parameter m2 can only be set in Event Mode after "
                   "initialization (Model Exchange: call fmi2EnterEventMode first)";
        if (c->type == fmi2CoSimulation && c->mode != MODE_STEP_COMPLETE)
            return "the tunable parameter m2 can only be set between fmi2DoStep calls";
        if (!(v > 0.0) || !isfinite(v)) return "parameter m2 must be finite and > 0";
    }
    return NULL;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *c = (Instance *)comp;
    char msg[200];
    size_t i;
    if (c == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(c, "fmi2SetReal: NULL argument");
    /* all or nothing: check every value reference before setting any */
    for (i = 0; i < nvr; i++) {
        const char *why = set_real_refusal(c, vr[i], value[i]);
        if (why == NULL) continue;
        if (strcmp(why, "fixed") == 0)
            snprintf(msg, sizeof msg, "fmi2SetReal: parameter %s (value reference %u) is fixed: "
                     "it can only be set before fmi2ExitInitializationMode",
                     PARAM_NAME[vr[i] - VR_M1], (unsigned)vr[i]);
        else
            snprintf(msg, sizeof msg, "fmi2SetReal: value reference %u: %s", (unsigned)vr[i], why);
        return fail(c, msg);
    }
    for (i = 0; i < nvr; i++) c->r[vr[i]] = value[i];
    return fmi2OK;
}

static fmi2Status no_such(Instance *c, size_t nvr, const char *what)
{
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, what);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2GetInteger: the model has no Integer variables"); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2GetBoolean: the model has no Boolean variables"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2GetString: the model has no String variables"); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2SetInteger: the model has no Integer variables"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2SetBoolean: the model has no Boolean variables"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; return no_such((Instance *)c, nvr, "fmi2SetString: the model has no String variables"); }

/* FMU state: a copy of the instance values (canGetAndSetFMUstate="true") */
typedef struct { fmi2Real r[N_VR]; fmi2Real time; Mode mode; } Snapshot;

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    Instance *c = (Instance *)comp;
    Snapshot *s;
    if (c == NULL || state == NULL) return fmi2Error;
    s = (Snapshot *)*state;
    if (s == NULL) {
        s = (Snapshot *)c->cb->allocateMemory(1, sizeof(Snapshot));
        if (s == NULL) return fail(c, "fmi2GetFMUstate: out of memory");
        *state = (fmi2FMUstate)s;
    }
    memcpy(s->r, c->r, sizeof(c->r));
    s->time = c->time;
    s->mode = c->mode;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state)
{
    Instance *c = (Instance *)comp;
    const Snapshot *s = (const Snapshot *)state;
    if (c == NULL) return fmi2Error;
    if (s == NULL) return fail(c, "fmi2SetFMUstate: NULL state");
    memcpy(c->r, s->r, sizeof(c->r));
    c->time = s->time;
    c->mode = s->mode;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    Instance *c = (Instance *)comp;
    if (c == NULL || state == NULL) return fmi2Error;
    if (*state != NULL) c->cb->freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{ (void)s; (void)size; return fail((Instance *)c, "fmi2SerializedFMUstateSize: not supported"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return fail((Instance *)c, "fmi2SerializeFMUstate: not supported"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; return fail((Instance *)c, "fmi2DeSerializeFMUstate: not supported"); }

/* dv_unknown = sum_j (d unknown / d known_j) dv_known_j.  Unknowns: the
 * outputs q1, q2, dq1, dq2 (= the states) and the state derivatives; knowns:
 * the states and the inputs (a value reference repeated among the knowns
 * adds its seeds).  Any other value reference is an error. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[])
{
    Instance *c = (Instance *)comp;
    fmi2Real J[N_STATES][N_KNOWNS], seed[N_KNOWNS];
    char msg[200];
    size_t i;
    int j;
    if (c == NULL) return fmi2Error;
    if ((nu > 0 && (vu == NULL || dvu == NULL)) || (nk > 0 && (vk == NULL || dvk == NULL)))
        return fail(c, "fmi2GetDirectionalDerivative: NULL argument");
    if (c->mode == MODE_INSTANTIATED)
        return fail(c, "fmi2GetDirectionalDerivative: not allowed before fmi2EnterInitializationMode");
    for (j = 0; j < N_KNOWNS; j++) seed[j] = 0.0;
    for (i = 0; i < nk; i++) {
        const int col = known_column(vk[i]);
        if (col < 0) {
            snprintf(msg, sizeof msg, "fmi2GetDirectionalDerivative: value reference %u is not a "
                     "known (the knowns are the states, value references 0-3, and the inputs, 8-11)",
                     (unsigned)vk[i]);
            return fail(c, msg);
        }
        seed[col] += dvk[i];
    }
    for (i = 0; i < nu; i++) {
        if (vu[i] > VR_DER_DQ2) {
            snprintf(msg, sizeof msg, "fmi2GetDirectionalDerivative: value reference %u is not an "
                     "unknown (the unknowns are the outputs, value references 0-3, and the state "
                     "derivatives, 4-7)", (unsigned)vu[i]);
            return fail(c, msg);
        }
    }
    arm_jacobian(c->r, &c->r[VR_Q1], J);
    for (i = 0; i < nu; i++) {
        const fmi2ValueReference k = vu[i];
        fmi2Real acc = 0.0;
        if (k <= VR_DQ2) {
            acc = seed[k];                          /* output = state */
        } else {
            for (j = 0; j < N_KNOWNS; j++) acc += J[k - VR_DER_Q1][j] * seed[j];
        }
        dvu[i] = acc;
    }
    for (i = 0; i < nu; i++) {
        if (!isfinite(dvu[i])) {
            logmsg(c, fmi2Discard, "logStatusDiscard",
                   "fmi2GetDirectionalDerivative: a result is not finite (non-finite state, input or seed)");
            return fmi2Discard;
        }
    }
    return fmi2OK;
}

/* --------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (c->type != fmi2ModelExchange) return fail(c, "fmi2EnterEventMode: not a Model Exchange instance");
    if (c->mode != MODE_EVENT && c->mode != MODE_CONTINUOUS)
        return fail(c, "fmi2EnterEventMode: not after initialization");
    c->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (info == NULL) return fail(c, "fmi2NewDiscreteStates: NULL argument");
    if (c->type != fmi2ModelExchange) return fail(c, "fmi2NewDiscreteStates: not a Model Exchange instance");
    if (c->mode != MODE_EVENT) return fail(c, "fmi2NewDiscreteStates: not in Event Mode");
    /* no discrete states and no events: nothing changes, even after a new m2 */
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (c->type != fmi2ModelExchange) return fail(c, "fmi2EnterContinuousTimeMode: not a Model Exchange instance");
    if (c->mode != MODE_EVENT && c->mode != MODE_CONTINUOUS)
        return fail(c, "fmi2EnterContinuousTimeMode: not in event mode (call fmi2ExitInitializationMode first)");
    c->mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetPrior,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetPrior;
    if (comp == NULL) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    c->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (nx != N_STATES || x == NULL) return fail(c, "fmi2SetContinuousStates: expected 4 states");
    memcpy(&c->r[VR_Q1], x, N_STATES * sizeof(fmi2Real));
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (nx != N_STATES || dx == NULL) return fail(c, "fmi2GetDerivatives: expected 4 states");
    rhs(c->r, &c->r[VR_Q1], dx);
    for (size_t j = 0; j < N_STATES; j++) {
        if (!isfinite(dx[j])) {
            logmsg(c, fmi2Discard, "logStatusDiscard",
                   "fmi2GetDerivatives: a derivative is not finite (non-finite state or input)");
            return fmi2Discard;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni)
{
    (void)z;
    if (comp == NULL) return fmi2Error;
    if (ni != 0) return fail((Instance *)comp, "fmi2GetEventIndicators: the model has no event indicators");
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (nx != N_STATES || x == NULL) return fail(c, "fmi2GetContinuousStates: expected 4 states");
    memcpy(x, &c->r[VR_Q1], N_STATES * sizeof(fmi2Real));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx)
{
    size_t i;
    if (comp == NULL) return fmi2Error;
    if (nx != N_STATES || x_nominal == NULL)
        return fail((Instance *)comp, "fmi2GetNominalsOfContinuousStates: expected 4 states");
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return no_such((Instance *)c, nvr, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return no_such((Instance *)c, nvr, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real H, fmi2Boolean noSetPrior)
{
    Instance *c = (Instance *)comp;
    fmi2Real x[N_STATES], k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], y[N_STATES];
    fmi2Real h, ratio;
    long n, s;
    int j;
    (void)noSetPrior;
    if (c == NULL) return fmi2Error;
    if (c->type != fmi2CoSimulation) return fail(c, "fmi2DoStep: instance is not a Co-Simulation instance");
    if (c->mode != MODE_STEP_COMPLETE) return fail(c, "fmi2DoStep: not in step-complete mode");
    if (!(H > 0.0) || !isfinite(H)) return fail(c, "fmi2DoStep: communication step size must be > 0");
    if (fabs(t - c->time) > 1e-9 * (1.0 + fabs(t)))
        return fail(c, "fmi2DoStep: currentCommunicationPoint differs from the FMU time");
    for (j = VR_TAU1; j <= VR_TAUD2; j++)
        if (!isfinite(c->r[j])) return fail(c, "fmi2DoStep: an input is not finite");
    ratio = H / c->r[VR_HMAX];
    /* bounded work, and no overflow of the cast below */
    if (!(ratio <= 1e7)) return fail(c, "fmi2DoStep: H / h_max exceeds 1e7 internal steps");
    n = (long)ceil(ratio * (1.0 - 1e-12));
    if (n < 1) n = 1;
    h = H / (fmi2Real)n;
    memcpy(x, &c->r[VR_Q1], sizeof(x));
    for (s = 0; s < n; s++) {
        rhs(c->r, x, k1);
        for (j = 0; j < N_STATES; j++) y[j] = x[j] + 0.5 * h * k1[j];
        rhs(c->r, y, k2);
        for (j = 0; j < N_STATES; j++) y[j] = x[j] + 0.5 * h * k2[j];
        rhs(c->r, y, k3);
        for (j = 0; j < N_STATES; j++) y[j] = x[j] + h * k3[j];
        rhs(c->r, y, k4);
        for (j = 0; j < N_STATES; j++)
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    for (j = 0; j < N_STATES; j++) {
        if (!isfinite(x[j])) {
            logmsg(c, fmi2Discard, "logStatusDiscard", "fmi2DoStep: the state became non-finite");
            return fmi2Discard;
        }
    }
    memcpy(&c->r[VR_Q1], x, sizeof(x));
    c->time = t + H;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{ return fail((Instance *)c, "fmi2CancelStep: doStep never returns fmi2Pending"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ (void)s; (void)value; return fail((Instance *)c, "fmi2GetStatus: not supported"); }

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *c = (Instance *)comp;
    if (c == NULL || value == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = c->time; return fmi2OK; }
    return fail(c, "fmi2GetRealStatus: not supported for this kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ (void)s; (void)value; return fail((Instance *)c, "fmi2GetIntegerStatus: not supported"); }

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ (void)s; (void)value; return fail((Instance *)c, "fmi2GetBooleanStatus: not supported"); }

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ (void)s; (void)value; return fail((Instance *)c, "fmi2GetStringStatus: not supported"); }
