/* FMI 2.0 Model Exchange and Co-Simulation layer of an FMU exported by
 * nfblocks.fmu.export, over the model core of nfb_core.h. */
#include "fmi2Functions.h"
#include "nfb_core.h"

typedef struct {
    State s;
    fmi2CallbackFunctions cb;
    char *name;
    int cs;
    int logging;
} Instance;

static fmi2Status fail(Instance *m, const char *msg) {
    if (m->cb.logger)
        m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error,
                     "logStatusError", "%s", msg);
    return fmi2Error;
}

#define CHECK(call) do { char msg_[MSG]; if (call) return fail(m, msg_); } while (0)
#define M ((Instance *)c)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String cats[]) {
    (void)n; (void)cats;
    M->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    Instance *m;
    (void)location; (void)visible;
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    if (!guid || strcmp(guid, NFB_GUID) != 0) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                       "wrong GUID %s, expected %s", guid ? guid : "(null)", NFB_GUID);
        return NULL;
    }
    if ((type == fmi2ModelExchange && !NFB_ME) || (type == fmi2CoSimulation && !NFB_CS))
        return NULL;
    m = (Instance *)cb->allocateMemory(1, sizeof(Instance));
    if (!m) return NULL;
    m->cb = *cb;
    m->name = (char *)cb->allocateMemory(strlen(name ? name : "") + 1, 1);
    if (m->name) strcpy(m->name, name ? name : "");
    m->logging = logging;
    m->cs = type == fmi2CoSimulation;
    core_reset(&m->s);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    if (M->name) M->cb.freeMemory(M->name);
    M->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)stopDefined; (void)stop;
    M->s.time = start;
    if (tolDefined && tol > 0) M->s.rtol = tol;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    M->s.h_next = 0.0;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    core_reset(&M->s);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Instance *m = M;
    CHECK(core_get(&m->s, vr, n, value, msg_));
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Instance *m = M;
    CHECK(core_set(&m->s, vr, n, value, msg_));
    return fmi2OK;
}

/* the one Integer, solver.method, has value reference 0 */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return fail(M, "the only Integer variable is solver.method (0)");
        value[i] = M->s.method;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    Instance *m = M;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return fail(m, "the only Integer variable is solver.method (0)");
        CHECK(core_set_method(&m->s, value[i], msg_));
    }
    return fmi2OK;
}

#define NONE(fn, T) \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) { \
        (void)vr; (void)value; \
        return n ? fail(M, "the FMU has no Boolean or String variables") : fmi2OK; }
NONE(fmi2GetBoolean, fmi2Boolean)
NONE(fmi2SetBoolean, const fmi2Boolean)
NONE(fmi2GetString, fmi2String)
NONE(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    State *s = *state ? (State *)*state : (State *)M->cb.allocateMemory(1, sizeof(State));
    if (!s) return fail(M, "out of memory");
    *s = M->s;
    *state = s;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    if (!state) return fail(M, "no FMU state given");
    M->s = *(State *)state;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (state && *state) { M->cb.freeMemory(*state); *state = NULL; }
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(State);
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    if (size != sizeof(State)) return fail(M, "wrong serialized FMU state size");
    memcpy(bytes, state, sizeof(State));
    return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    if (size != sizeof(State)) return fail(M, "wrong serialized FMU state size");
    if (!*state) *state = M->cb.allocateMemory(1, sizeof(State));
    if (!*state) return fail(M, "out of memory");
    memcpy(*state, bytes, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fail(M, "directional derivatives are not provided");
}

/* ---- Model Exchange ------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)c;
    memset(info, 0, sizeof *info);             /* no events: all false */
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)c; (void)noSet;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    M->s.time = time;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *m = M;
    CHECK(core_states(&m->s, (fmi2Real *)x, nx, 1, msg_));
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Instance *m = M;
    CHECK(core_derivatives(&m->s, dx, nx, msg_));
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    (void)z;
    return nz == 0 ? fmi2OK : fail(M, "the FMU has no event indicators");
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *m = M;
    CHECK(core_states(&m->s, x, nx, 0, msg_));
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance *m = M;
    CHECK(core_set_slopes(&m->s, vr, n, order, value, msg_));
    return fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return n ? fail(M, "output derivatives are not provided") : fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *m = M;
    (void)noSetPrior;
    CHECK(core_do_step(&m->s, t, h, msg_));
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = M->s.time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c;
    if (k != fmi2Terminated) return fmi2Discard;
    *v = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v; return fmi2Discard; }
