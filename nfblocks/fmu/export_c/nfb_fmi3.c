/* FMI 3.0 Model Exchange and Co-Simulation layer of an FMU exported by
 * nfblocks.fmu.export, over the model core of nfb_core.h.  Co-Simulation
 * holds the inputs over a communication step (FMI 3.0 has no input
 * derivatives), and Float64 is the only type the model has besides the
 * Int32 solver.method. */
#include "fmi3Functions.h"
#include "nfb_core.h"

typedef struct {
    State s;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char *name;
    int cs;
    int logging;
} Instance;

static fmi3Status fail(Instance *m, const char *msg) {
    if (m->log) m->log(m->env, fmi3Error, "logStatusError", msg);
    return fmi3Error;
}

#define CHECK(call) do { char msg_[MSG]; if (call) return fail(m, msg_); } while (0)
#define M ((Instance *)instance)

static Instance *instantiate(fmi3String name, fmi3String token, fmi3Boolean logging,
                             fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                             int cs) {
    Instance *m;
    if (!token || strcmp(token, NFB_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    if ((cs && !NFB_CS) || (!cs && !NFB_ME)) return NULL;
    m = (Instance *)calloc(1, sizeof(Instance));
    if (!m) return NULL;
    m->name = strdup(name ? name : "");
    m->env = env;
    m->log = log;
    m->logging = logging;
    m->cs = cs;
    core_reset(&m->s);
    return m;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String cats[]) {
    (void)n; (void)cats;
    M->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                          fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging,
                                          fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) {
    (void)resources; (void)visible;
    return instantiate(name, token, logging, env, log, 0);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    (void)resources; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)required; (void)nRequired; (void)update;
    return instantiate(name, token, logging, env, log, 1);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging;
    (void)clockUpdate; (void)lock; (void)unlock;
    if (log) log(env, fmi3Error, "logStatusError", "no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    free(M->name);
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolDefined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop) {
    (void)stopDefined; (void)stop;
    M->s.time = start;
    if (tolDefined && tol > 0) M->s.rtol = tol;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    M->s.h_next = 0.0;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) {
    core_reset(&M->s);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 values[], size_t nValues) {
    Instance *m = M;
    if (nValues != n) return fail(m, "the FMU has no array variables");
    CHECK(core_get(&m->s, vr, n, values, msg_));
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *m = M;
    if (nValues != n) return fail(m, "the FMU has no array variables");
    CHECK(core_set(&m->s, vr, n, values, msg_));
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        fmi3Int32 values[], size_t nValues) {
    (void)nValues;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_METHOD) return fail(M, "the only Int32 variable is solver.method");
        values[i] = M->s.method;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *m = M;
    (void)nValues;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_METHOD) return fail(m, "the only Int32 variable is solver.method");
        CHECK(core_set_method(&m->s, values[i], msg_));
    }
    return fmi3OK;
}

/* the types the FMU has no variables of */
#define NONE(fn, T) \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, \
                  T values[], size_t nValues) { \
        (void)vr; (void)values; (void)nValues; \
        return n ? fail(M, "no variable of this type") : fmi3OK; }
NONE(fmi3GetFloat32, fmi3Float32)
NONE(fmi3GetInt8, fmi3Int8)
NONE(fmi3GetUInt8, fmi3UInt8)
NONE(fmi3GetInt16, fmi3Int16)
NONE(fmi3GetUInt16, fmi3UInt16)
NONE(fmi3GetUInt32, fmi3UInt32)
NONE(fmi3GetInt64, fmi3Int64)
NONE(fmi3GetUInt64, fmi3UInt64)
NONE(fmi3GetBoolean, fmi3Boolean)
NONE(fmi3GetString, fmi3String)
NONE(fmi3SetFloat32, const fmi3Float32)
NONE(fmi3SetInt8, const fmi3Int8)
NONE(fmi3SetUInt8, const fmi3UInt8)
NONE(fmi3SetInt16, const fmi3Int16)
NONE(fmi3SetUInt16, const fmi3UInt16)
NONE(fmi3SetUInt32, const fmi3UInt32)
NONE(fmi3SetInt64, const fmi3Int64)
NONE(fmi3SetUInt64, const fmi3UInt64)
NONE(fmi3SetBoolean, const fmi3Boolean)
NONE(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         size_t sizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)sizes; (void)values; (void)nValues;
    return n ? fail(M, "no Binary variables") : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         const size_t sizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)sizes; (void)values; (void)nValues;
    return n ? fail(M, "no Binary variables") : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        fmi3Clock values[]) {
    (void)vr; (void)values;
    return n ? fail(M, "no clocks") : fmi3OK;
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        const fmi3Clock values[]) {
    (void)vr; (void)values;
    return n ? fail(M, "no clocks") : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return fail(M, "variable dependencies are not provided");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dep,
                                       size_t ed[], fmi3ValueReference ind[], size_t ei[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dep; (void)ed; (void)ind; (void)ei; (void)kinds; (void)n;
    return fail(M, "variable dependencies are not provided");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    State *s = *state ? (State *)*state : (State *)malloc(sizeof(State));
    if (!s) return fail(M, "out of memory");
    *s = M->s;
    *state = s;
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    if (!state) return fail(M, "no FMU state given");
    M->s = *(State *)state;
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    (void)instance;
    if (state && *state) { free(*state); *state = NULL; }
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state,
                                      size_t *size) {
    (void)instance; (void)state;
    *size = sizeof(State);
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state,
                                 fmi3Byte bytes[], size_t size) {
    if (size != sizeof(State)) return fail(M, "wrong serialized FMU state size");
    memcpy(bytes, state, sizeof(State));
    return fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[],
                                   size_t size, fmi3FMUState *state) {
    if (size != sizeof(State)) return fail(M, "wrong serialized FMU state size");
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fail(M, "out of memory");
    memcpy(*state, bytes, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 out[], size_t no) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)out; (void)no;
    return fail(M, "directional derivatives are not provided");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance,
                                    const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 out[], size_t no) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)out; (void)no;
    return fail(M, "adjoint derivatives are not provided");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return fail(M, "the FMU has no structural parameters");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return fail(M, "the FMU has no structural parameters");
}

#define NO_CLOCKS(fn, ...) \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, \
                  __VA_ARGS__) { (void)vr; return n ? fail(M, "no clocks") : fmi3OK; }
NO_CLOCKS(fmi3GetIntervalDecimal, fmi3Float64 a[], fmi3IntervalQualifier b[])
NO_CLOCKS(fmi3GetIntervalFraction, fmi3UInt64 a[], fmi3UInt64 b[],
          fmi3IntervalQualifier q[])
NO_CLOCKS(fmi3GetShiftDecimal, fmi3Float64 a[])
NO_CLOCKS(fmi3GetShiftFraction, fmi3UInt64 a[], fmi3UInt64 b[])
NO_CLOCKS(fmi3SetIntervalDecimal, const fmi3Float64 a[])
NO_CLOCKS(fmi3SetIntervalFraction, const fmi3UInt64 a[], const fmi3UInt64 b[])
NO_CLOCKS(fmi3SetShiftDecimal, const fmi3Float64 a[])
NO_CLOCKS(fmi3SetShiftFraction, const fmi3UInt64 a[], const fmi3UInt64 b[])

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    (void)instance;
    return fmi3OK;
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *needUpdate,
                                    fmi3Boolean *terminate, fmi3Boolean *nominals,
                                    fmi3Boolean *values, fmi3Boolean *nextDefined,
                                    fmi3Float64 *next) {
    (void)instance;                            /* no events */
    *needUpdate = *terminate = *nominals = *values = *nextDefined = fmi3False;
    *next = 0.0;
    return fmi3OK;
}

/* ---- Model Exchange ------------------------------------------------------ */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    (void)instance;
    return fmi3OK;
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSet,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminate) {
    (void)instance; (void)noSet;
    *enterEventMode = *terminate = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    M->s.time = time;
    return fmi3OK;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    Instance *m = M;
    CHECK(core_states(&m->s, (fmi3Float64 *)x, nx, 1, msg_));
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[],
                                             size_t nx) {
    Instance *m = M;
    CHECK(core_derivatives(&m->s, dx, nx, msg_));
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    (void)z;
    return nz == 0 ? fmi3OK : fail(M, "the FMU has no event indicators");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    Instance *m = M;
    CHECK(core_states(&m->s, x, nx, 0, msg_));
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[],
                                             size_t nx) {
    (void)instance;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)instance;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    (void)instance;
    *n = NFB_NX;
    return fmi3OK;
}

/* ---- Co-Simulation ------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    (void)instance;
    return fmi3OK;
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t n, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    return n ? fail(M, "output derivatives are not provided") : fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *m = M;
    char msg[MSG];
    (void)noSetPrior;
    *eventHandlingNeeded = *terminate = *earlyReturn = fmi3False;
    if (core_do_step(&m->s, t, h, msg)) {
        *lastSuccessfulTime = m->s.time;
        return fail(m, msg);
    }
    *lastSuccessfulTime = m->s.time;
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock,
                                      fmi3Float64 time) {
    (void)clock; (void)time;
    return fail(M, "no Scheduled Execution interface");
}
