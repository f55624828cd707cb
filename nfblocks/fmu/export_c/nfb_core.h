/* The model core of an FMU exported by nfblocks.fmu.export, shared by its
 * FMI 2.0 layer (nfb_fmi2.c) and its FMI 3.0 layer (nfb_fmi3.c); one of
 * them includes this file, so everything here is static or hidden.
 *
 * The model is one function, nfb_eval(which, t, x, u, a, out), compiled
 * from the exported loop by numba and linked in as object code:
 * which = 0 writes the state derivatives into out, which = 1 the outputs.
 * ``a`` is the loop's parameter-and-workspace vector; the parameters are
 * slots in it (nfb_model.h lists which).  Co-Simulation integrates the
 * states with a fixed-step classical RK4 (solver.method = 0) or an
 * error-controlled Dormand-Prince 5(4) (solver.method = 1), the inputs held
 * over the communication step or moved along the slopes the importer set.
 * Nothing here needs Python at run time: the few runtime symbols the
 * compiled code names (numba's memory manager, its error reporting) are
 * defined below, and an error raised in the compiled code is reported to
 * the layer, which returns an FMI error.
 *
 * Value references (Float64 / Real): states, derivatives, inputs, outputs,
 * parameters, then solver.step, solver.rtol, solver.atol; solver.method is
 * the Integer (FMI 2.0, value reference 0) or the Int32 after them (FMI
 * 3.0, whose value references are unique across types), then FMI 3.0's
 * independent variable, time.
 */
#ifndef NFB_CORE_H
#define NFB_CORE_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nfb_model.h"

#define HIDDEN __attribute__((visibility("hidden")))
#define ALLOC(n) ((n) > 0 ? (n) : 1)

HIDDEN void nfb_eval(int which, double t, double *x, double *u, double *a,
                     double *out);

/* ---- runtime symbols of the compiled code ------------------------------ */

static __thread int nfb_raised = 0;   /* set when the compiled code raised */

typedef struct {                      /* numba's NRT_MemInfo, as it lays it out */
    size_t refct;
    void (*dtor)(void *, size_t, void *);
    void *dtor_info;
    void *data;
    size_t size;
    void *external_allocator;
} NRT_MemInfo;

HIDDEN NRT_MemInfo *NRT_MemInfo_alloc_aligned(size_t size, unsigned align) {
    size_t head = sizeof(NRT_MemInfo) + (align > 0 ? align : 1);
    char *base = (char *)malloc(head + size);
    if (!base) { nfb_raised = 1; return NULL; }
    NRT_MemInfo *mi = (NRT_MemInfo *)base;
    size_t start = (size_t)(base + sizeof(NRT_MemInfo));
    if (align > 1 && start % align) start += align - start % align;
    mi->refct = 1; mi->dtor = NULL; mi->dtor_info = NULL;
    mi->data = (void *)start; mi->size = size; mi->external_allocator = NULL;
    return mi;
}
HIDDEN void NRT_MemInfo_call_dtor(NRT_MemInfo *mi) {
    if (mi->dtor) mi->dtor(mi->data, mi->size, mi->dtor_info);
    free(mi);
}
HIDDEN void NRT_Free(void *p) { free(p); }
HIDDEN void *NRT_Allocate(size_t size) { return malloc(size); }
HIDDEN void numba_gil_ensure(void *state) { (void)state; }
HIDDEN void numba_gil_release(void *state) { (void)state; }
HIDDEN int numba_do_raise(void *exc) { (void)exc; nfb_raised = 1; return 0; }
HIDDEN void *numba_runtime_build_excinfo_struct(void *a, void *b) {
    (void)a; (void)b; nfb_raised = 1; return NULL; }
HIDDEN void *numba_unpickle(const char *d, int n, const char *h) {
    (void)d; (void)n; (void)h; nfb_raised = 1; return NULL; }
HIDDEN void *PyBytes_FromStringAndSize(const char *s, long n) {
    (void)s; (void)n; return NULL; }
HIDDEN void *PyUnicode_FromString(const char *s) { (void)s; return NULL; }
HIDDEN void PyErr_WriteUnraisable(void *o) { (void)o; nfb_raised = 1; }
HIDDEN void PyErr_SetString(void *e, const char *s) { (void)e; (void)s; nfb_raised = 1; }
HIDDEN void PyErr_SetNone(void *e) { (void)e; nfb_raised = 1; }
HIDDEN void PyErr_Clear(void) {}
HIDDEN void Py_DecRef(void *o) { (void)o; }
HIDDEN void Py_IncRef(void *o) { (void)o; }
HIDDEN void *PyExc_RuntimeError = NULL;
HIDDEN void *PyExc_StopIteration = NULL;
HIDDEN void *PyExc_SystemError = NULL;
HIDDEN void *PyExc_ZeroDivisionError = NULL;
HIDDEN void *PyExc_ValueError = NULL;
HIDDEN void *PyExc_IndexError = NULL;

/* ---- the model's state ------------------------------------------------- */

typedef struct {
    double time;
    double x[ALLOC(NFB_NX)];
    double u[ALLOC(NFB_NU)];
    double du[ALLOC(NFB_NU)];   /* Co-Simulation: the inputs' slopes over a step */
    double u0[ALLOC(NFB_NU)];   /* the inputs at the step's start, at t0 */
    double t0;
    int stepping;               /* inside a communication step */
    double a[ALLOC(NFB_NA)];
    double step, rtol, atol;
    int method;
    double h_next;              /* Dormand-Prince: the next trial step */
} State;

#define VR_X 0
#define VR_DX (VR_X + NFB_NX)
#define VR_U (VR_DX + NFB_NX)
#define VR_Y (VR_U + NFB_NU)
#define VR_P (VR_Y + NFB_NY)
#define VR_STEP (VR_P + NFB_NP)
#define VR_RTOL (VR_STEP + 1)
#define VR_ATOL (VR_STEP + 2)
#define VR_METHOD (VR_STEP + 3)
#define VR_TIME (VR_STEP + 4)       /* FMI 3.0's independent variable */

#define MSG 256

static int eval(State *s, int which, double t, const double *x, double *out) {
    nfb_raised = 0;
    if (s->stepping)
        for (int i = 0; i < NFB_NU; i++) s->u[i] = s->u0[i] + s->du[i] * (t - s->t0);
    nfb_eval(which, t, (double *)x, s->u, s->a, out);
    return nfb_raised;
}

static void core_reset(State *s) {
    memset(s, 0, sizeof *s);
    memcpy(s->x, nfb_x0, sizeof s->x);
    memcpy(s->a, nfb_args0, sizeof s->a);
    s->step = NFB_STEP;
    s->rtol = 1e-6;
    s->atol = 1e-8;
}

static double param_get(const State *s, int k) {
    return s->a[nfb_param_slots[nfb_param_first[k]]];
}

static void param_set(State *s, int k, double v) {
    for (int j = nfb_param_first[k]; j < nfb_param_first[k + 1]; j++)
        s->a[nfb_param_slots[j]] = v;
}

/* Float64 values by value reference; 1 and a message on an error. */
static int core_get(State *s, const unsigned vr[], size_t n, double value[],
                    char msg[MSG]) {
    double dx[ALLOC(NFB_NX)], y[ALLOC(NFB_NY)];
    int have_dx = 0, have_y = 0;
    for (size_t i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (r < VR_DX) value[i] = s->x[r - VR_X];
        else if (r < VR_U) {
            if (!have_dx && eval(s, 0, s->time, s->x, dx)) {
                snprintf(msg, MSG, "the model raised an error at t = %g", s->time);
                return 1;
            }
            have_dx = 1;
            value[i] = dx[r - VR_DX];
        } else if (r < VR_Y) value[i] = s->u[r - VR_U];
        else if (r < VR_P) {
            if (!have_y && eval(s, 1, s->time, s->x, y)) {
                snprintf(msg, MSG, "the model raised an error at t = %g", s->time);
                return 1;
            }
            have_y = 1;
            value[i] = y[r - VR_Y];
        } else if (r < VR_STEP) value[i] = param_get(s, (int)(r - VR_P));
        else if (r == VR_STEP) value[i] = s->step;
        else if (r == VR_RTOL) value[i] = s->rtol;
        else if (r == VR_ATOL) value[i] = s->atol;
        else if (r == VR_TIME) value[i] = s->time;
        else {
            snprintf(msg, MSG, "no Float64 variable with value reference %u", r);
            return 1;
        }
    }
    return 0;
}

static int core_set(State *s, const unsigned vr[], size_t n, const double value[],
                    char msg[MSG]) {
    for (size_t i = 0; i < n; i++) {
        unsigned r = vr[i];
        if (r < VR_DX) s->x[r - VR_X] = value[i];
        else if (r >= VR_U && r < VR_Y) {
            s->u[r - VR_U] = value[i];
            s->du[r - VR_U] = 0.0;      /* a new input value: no slope until set */
        } else if (r >= VR_P && r < VR_STEP) param_set(s, (int)(r - VR_P), value[i]);
        else if (r == VR_STEP || r == VR_RTOL || r == VR_ATOL) {
            if (!(value[i] > 0)) {
                snprintf(msg, MSG, "solver settings must be > 0, got %g", value[i]);
                return 1;
            }
            if (r == VR_STEP) s->step = value[i];
            else if (r == VR_RTOL) s->rtol = value[i];
            else s->atol = value[i];
        } else {
            snprintf(msg, MSG, "the Float64 variable with value reference %u "
                     "cannot be set", r);
            return 1;
        }
    }
    return 0;
}

static int core_set_method(State *s, long value, char msg[MSG]) {
    if (value < 0 || value > 1) {
        snprintf(msg, MSG, "solver.method is 0 (RK4) or 1 (Dormand-Prince), "
                 "got %ld", value);
        return 1;
    }
    s->method = (int)value;
    s->h_next = 0.0;
    return 0;
}

static int core_set_slopes(State *s, const unsigned vr[], size_t n, const int order[],
                           const double value[], char msg[MSG]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < VR_U || vr[i] >= VR_Y || order[i] != 1) {
            snprintf(msg, MSG, "input derivatives: value reference %u is not an "
                     "input, or order %d is not 1", vr[i], order[i]);
            return 1;
        }
        s->du[vr[i] - VR_U] = value[i];
    }
    return 0;
}

static int core_derivatives(State *s, double dx[], size_t nx, char msg[MSG]) {
    double d[ALLOC(NFB_NX)];
    if (nx != NFB_NX) {
        snprintf(msg, MSG, "the FMU has %d continuous states, not %zu", NFB_NX, nx);
        return 1;
    }
    if (eval(s, 0, s->time, s->x, d)) {
        snprintf(msg, MSG, "the model raised an error at t = %g", s->time);
        return 1;
    }
    memcpy(dx, d, sizeof(double) * nx);
    return 0;
}

/* The continuous states in (set = 1) or out of ``x``. */
static int core_states(State *s, double x[], size_t nx, int set, char msg[MSG]) {
    if (nx != NFB_NX) {
        snprintf(msg, MSG, "the FMU has %d continuous states, not %zu", NFB_NX, nx);
        return 1;
    }
    if (set) memcpy(s->x, x, sizeof(double) * nx);
    else memcpy(x, s->x, sizeof(double) * nx);
    return 0;
}

/* ---- integrators (Co-Simulation) ---------------------------------------- */

static int rk4(State *s, double t, double h) {
    double k1[ALLOC(NFB_NX)], k2[ALLOC(NFB_NX)], k3[ALLOC(NFB_NX)],
        k4[ALLOC(NFB_NX)], y[ALLOC(NFB_NX)];
    int i;
    if (eval(s, 0, t, s->x, k1)) return 1;
    for (i = 0; i < NFB_NX; i++) y[i] = s->x[i] + 0.5 * h * k1[i];
    if (eval(s, 0, t + 0.5 * h, y, k2)) return 1;
    for (i = 0; i < NFB_NX; i++) y[i] = s->x[i] + 0.5 * h * k2[i];
    if (eval(s, 0, t + 0.5 * h, y, k3)) return 1;
    for (i = 0; i < NFB_NX; i++) y[i] = s->x[i] + h * k3[i];
    if (eval(s, 0, t + h, y, k4)) return 1;
    for (i = 0; i < NFB_NX; i++)
        s->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return 0;
}

/* Dormand-Prince 5(4) (the tableau of Dormand & Prince 1980), error per
 * state scaled by atol + rtol max(|x|, |x_new|), RMS norm, step factor
 * 0.9 err^(-1/5) within [0.2, 10]. */
static int dopri5(State *s, double t0, double t1) {
    static const double c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9;
    static const double a21 = 1.0 / 5;
    static const double a31 = 3.0 / 40, a32 = 9.0 / 40;
    static const double a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9;
    static const double a51 = 19372.0 / 6561, a52 = -25360.0 / 2187,
        a53 = 64448.0 / 6561, a54 = -212.0 / 729;
    static const double a61 = 9017.0 / 3168, a62 = -355.0 / 33,
        a63 = 46732.0 / 5247, a64 = 49.0 / 176, a65 = -5103.0 / 18656;
    static const double b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192,
        b5 = -2187.0 / 6784, b6 = 11.0 / 84;
    static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695,
        e4 = 71.0 / 1920, e5 = -17253.0 / 339200, e6 = 22.0 / 525,
        e7 = -1.0 / 40;
    double k1[ALLOC(NFB_NX)], k2[ALLOC(NFB_NX)], k3[ALLOC(NFB_NX)],
        k4[ALLOC(NFB_NX)], k5[ALLOC(NFB_NX)], k6[ALLOC(NFB_NX)],
        k7[ALLOC(NFB_NX)], y[ALLOC(NFB_NX)], yn[ALLOC(NFB_NX)];
    double t = t0, h = s->h_next > 0 ? s->h_next : (t1 - t0);
    int i, tries = 0;
    if (NFB_NX == 0) return 0;
    if (eval(s, 0, t, s->x, k1)) return 1;
    while (t < t1) {
        double err = 0.0, fac;
        int last = 0;
        if (t + 1.01 * h >= t1) { h = t1 - t; last = 1; }
        for (i = 0; i < NFB_NX; i++) y[i] = s->x[i] + h * a21 * k1[i];
        if (eval(s, 0, t + c2 * h, y, k2)) return 1;
        for (i = 0; i < NFB_NX; i++) y[i] = s->x[i] + h * (a31 * k1[i] + a32 * k2[i]);
        if (eval(s, 0, t + c3 * h, y, k3)) return 1;
        for (i = 0; i < NFB_NX; i++)
            y[i] = s->x[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
        if (eval(s, 0, t + c4 * h, y, k4)) return 1;
        for (i = 0; i < NFB_NX; i++)
            y[i] = s->x[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
        if (eval(s, 0, t + c5 * h, y, k5)) return 1;
        for (i = 0; i < NFB_NX; i++)
            y[i] = s->x[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i]
                                  + a64 * k4[i] + a65 * k5[i]);
        if (eval(s, 0, t + h, y, k6)) return 1;
        for (i = 0; i < NFB_NX; i++)
            yn[i] = s->x[i] + h * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i]
                                   + b5 * k5[i] + b6 * k6[i]);
        if (eval(s, 0, t + h, yn, k7)) return 1;
        for (i = 0; i < NFB_NX; i++) {
            double ei = h * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i]
                             + e6 * k6[i] + e7 * k7[i]);
            double sc = s->atol + s->rtol * fmax(fabs(s->x[i]), fabs(yn[i]));
            err += (ei / sc) * (ei / sc);
        }
        err = sqrt(err / NFB_NX);
        if (!(err == err)) return 1;                     /* NaN */
        fac = err > 0 ? 0.9 * pow(err, -0.2) : 10.0;
        fac = fac < 0.2 ? 0.2 : (fac > 10.0 ? 10.0 : fac);
        if (err <= 1.0) {
            t = last ? t1 : t + h;
            memcpy(s->x, yn, sizeof(double) * NFB_NX);
            memcpy(k1, k7, sizeof(double) * NFB_NX);     /* first same as last */
            if (!last) s->h_next = h * fac;
            h *= fac;
            tries = 0;
        } else {
            h *= fac < 1.0 ? fac : 0.5;
            if (++tries > 100 || h < 1e-14 * fmax(1.0, fabs(t))) return 1;
        }
    }
    return 0;
}

/* One communication step [t, t + h]: the inputs move along their slopes
 * (zero unless set), and end at their values at t + h. */
static int core_do_step(State *s, double t, double h, char msg[MSG]) {
    int failed = 0;
    if (!(h > 0)) {
        snprintf(msg, MSG, "the communication step must be > 0, got %g", h);
        return 1;
    }
    memcpy(s->u0, s->u, sizeof s->u);
    s->t0 = t;
    s->stepping = 1;
    if (s->method == 0) {
        int k = (int)ceil(h / s->step - 1e-9);
        double sub;
        if (k < 1) k = 1;
        sub = h / k;
        for (int j = 0; j < k && !failed; j++)
            if (rk4(s, t + j * sub, sub)) {
                snprintf(msg, MSG, "the model raised an error near t = %g", t + j * sub);
                failed = 1;
            }
    } else if (dopri5(s, t, t + h)) {
        snprintf(msg, MSG, "the Dormand-Prince step failed in [%g, %g]", t, t + h);
        failed = 1;
    }
    s->stepping = 0;
    for (int i = 0; i < NFB_NU; i++) s->u[i] = s->u0[i] + s->du[i] * h;
    if (!failed) s->time = t + h;
    return failed;
}

#endif
