/*
 * FMI 2.0 Model Exchange entry points of a hera FMU (written for hera, BSD-3-Clause).
 *
 * The model is an ODE without events:  xdot, y = f(x, u, q)  with
 *   x  continuous states       (NX)      u  inputs (NU)
 *   q  parameters (NQ: tunable ones first, then fixed ones)
 *   y  named outputs (NY)
 * f and its forward directional derivative come from CasADi's C code generation
 * (hera_fmu_casadi.c, functions HERA_EVAL and HERA_FWD); sizes, value references, start
 * values, names and the GUID are generated per model (hera_fmu_model.h).
 *
 * Every Real variable lives in one array v[] of the instance; its value reference is its
 * position there:  [x | xdot | u | q | y].  Derivatives and outputs are computed on demand
 * (a dirty flag is set by every change of time, states, inputs or parameters).
 *
 * What the FMU is given is checked as hera-sym sim checks it, and a refused call changes
 * nothing (fmi2Error with the reason logged):
 *   - every value is finite and inside the variable's declared min/max (HERA_VR_MIN/MAX);
 *   - the tunable limits that must stay apart (HERA_PAIR_VR, the pairs hera-sym checks in a
 *     controller file: theta_c_max - theta_c_min >= 4 angle_width, descent_rate_max >=
 *     descent_rate_min) and the checks along a run (HERA_CHECK: every table query of the
 *     aircraft data, the fuel on board) hold, at every change of the states, inputs or
 *     parameters once initialization is over, and on leaving initialization mode (the start
 *     values may be set one at a time before, in any order);
 *   - a set of values is checked whole before any of it is taken (fmi2SetReal of several
 *     values, fmi2SetContinuousStates), on a copy of the variables;
 *   - a state handed back (fmi2SetFMUstate, fmi2DeSerializeFMUstate) has a known mode and
 *     passes the same checks.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hera_fmu_casadi.h"
#include "hera_fmu_model.h"

/* kinds of value references (HERA_VR_KIND) */
#define K_STATE 0
#define K_DERIVATIVE 1
#define K_INPUT 2
#define K_TUNABLE 3
#define K_FIXED 4
#define K_COMPUTED 5
#define K_HIDDEN 6

#define OFF_X 0
#define OFF_XDOT (OFF_X + HERA_NX)
#define OFF_U (OFF_XDOT + HERA_NX)
#define OFF_Q (OFF_U + HERA_NU)
#define OFF_Y (OFF_Q + HERA_NQ)
#define NV (OFF_Y + HERA_NY)

/* at least one entry per array, so empty input sets still compile */
#define ATLEAST1(n) ((n) > 0 ? (n) : 1)

typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_EVENT, MODE_CONTINUOUS, MODE_TERMINATED,
    MODE_ERROR
} Mode;

typedef struct {
    double time;
    double v[NV];
    int mode;
} Snapshot;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging;
    int dirty;
    Snapshot s;
    const casadi_real *arg[HERA_SZ_ARG];
    casadi_real *res[HERA_SZ_RES];
    casadi_int iw[ATLEAST1(HERA_SZ_IW)];
    casadi_real w[ATLEAST1(HERA_SZ_W)];
    double seed_x[HERA_NX], seed_u[ATLEAST1(HERA_NU)];
    double sens_xdot[HERA_NX], sens_y[ATLEAST1(HERA_NY)];
    double candidate[NV]; /* the variables a call would leave, checked before they are taken */
    double checks[ATLEAST1(HERA_NC)];
} Instance;

static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "terminated", "error"};

/* -- memory and logging ------------------------------------------------------------------ */
static void *alloc_zero(const fmi2CallbackFunctions *cb, size_t n, size_t size) {
    if (cb != NULL && cb->allocateMemory != NULL) return cb->allocateMemory(n, size);
    return calloc(n, size);
}

static void release(const fmi2CallbackFunctions *cb, void *p) {
    if (p == NULL) return;
    if (cb != NULL && cb->freeMemory != NULL) cb->freeMemory(p);
    else free(p);
}

static void log_message(Instance *c, fmi2Status status, const char *category, const char *msg) {
    char text[512];
    size_t i, n;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging) return;
    /* the logger takes a printf format: keep the text free of conversions */
    n = strlen(msg) < sizeof(text) - 1 ? strlen(msg) : sizeof(text) - 1;
    for (i = 0; i < n; i++) text[i] = msg[i] == '%' ? ' ' : msg[i];
    text[n] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, text);
}

static fmi2Status fail(Instance *c, const char *function, const char *what) {
    char text[400];
    snprintf(text, sizeof(text), "%s: %s", function, what);
    log_message(c, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

static fmi2Status wrong_mode(Instance *c, const char *function) {
    char text[200];
    snprintf(text, sizeof(text), "not allowed in %s mode", MODE_NAMES[c->s.mode]);
    return fail(c, function, text);
}

#define ALLOWED(fn, cond) \
    do { if (c == NULL) return fmi2Error; if (!(cond)) return wrong_mode(c, fn); } while (0)

#define IN_MODE(m) (c->s.mode == (m))

/* -- model evaluation -------------------------------------------------------------------- */
static fmi2Status evaluate(Instance *c, const char *function) {
    int i;
    if (!c->dirty) return fmi2OK;
    c->arg[0] = c->s.v + OFF_X;
    c->arg[1] = c->s.v + OFF_U;
    c->arg[2] = c->s.v + OFF_Q;
    c->res[0] = c->s.v + OFF_XDOT;
    c->res[1] = c->s.v + OFF_Y;
    if (HERA_EVAL(c->arg, c->res, c->iw, c->w, 0) != 0)
        return fail(c, function, "the model function failed");
    for (i = 0; i < HERA_NX; i++) {
        if (!isfinite(c->s.v[OFF_XDOT + i])) {
            char text[200];
            snprintf(text, sizeof(text), "the derivative of %s is not finite at t = %g s",
                     HERA_VR_NAME[OFF_X + i], c->s.time);
            return fail(c, function, text);
        }
    }
    c->dirty = 0;
    return fmi2OK;
}

/* -- checks of what the FMU is given ------------------------------------------------------- */
static int given(int kind) {
    return kind == K_STATE || kind == K_INPUT || kind == K_TUNABLE || kind == K_FIXED;
}

/* every given value of v[] finite and inside its declared range */
static fmi2Status check_ranges(Instance *c, const double *v, const char *function) {
    int i;
    for (i = 0; i < NV; i++) {
        char text[300];
        if (!given(HERA_VR_KIND[i])) continue;
        if (!isfinite(v[i])) {
            snprintf(text, sizeof(text), "%s: the value is not finite", HERA_VR_NAME[i]);
            return fail(c, function, text);
        }
        if (v[i] < HERA_VR_MIN[i] || v[i] > HERA_VR_MAX[i]) {
            snprintf(text, sizeof(text), "%s = %g is outside its range [%g, %g]",
                     HERA_VR_NAME[i], v[i], HERA_VR_MIN[i], HERA_VR_MAX[i]);
            return fail(c, function, text);
        }
    }
    return fmi2OK;
}

/* the checks along a run (table queries, fuel) at the variables v[] */
static fmi2Status check_run(Instance *c, const double *v, const char *function) {
    int i;
    c->arg[0] = v + OFF_X;
    c->arg[1] = v + OFF_U;
    c->arg[2] = v + OFF_Q;
    c->res[0] = c->checks;
    if (HERA_CHECK(c->arg, c->res, c->iw, c->w, 0) != 0)
        return fail(c, function, "the check function failed");
    for (i = 0; i < HERA_NC; i++) {
        if (!(c->checks[i] >= HERA_CHECK_LOW[i] && c->checks[i] <= HERA_CHECK_HIGH[i])) {
            char text[300];
            snprintf(text, sizeof(text), "%s = %.4g is outside [%g, %g] (hera-sym sim stops a "
                     "run there)", HERA_CHECK_NAME[i], c->checks[i], HERA_CHECK_LOW[i],
                     HERA_CHECK_HIGH[i]);
            return fail(c, function, text);
        }
    }
    return fmi2OK;
}

/* the tunable limits that must stay apart at the variables v[]: upper - lower >= 4 width
   (no width: upper >= lower), with hera-sym's message for a controller file */
static fmi2Status check_pairs(Instance *c, const double *v, const char *function) {
    int i;
    for (i = 0; i < HERA_NPAIRS; i++) {
        int lo = HERA_PAIR_VR[i][0], hi = HERA_PAIR_VR[i][1], width = HERA_PAIR_VR[i][2];
        double gap = width >= 0 ? 4.0 * v[width] : 0.0;
        if (!(v[hi] - v[lo] >= gap)) {
            char text[300], need[120] = "";
            if (width >= 0)
                snprintf(need, sizeof(need), " by at least 4 %s = %g %s", HERA_VR_NAME[width],
                         gap, HERA_PAIR_UNIT[i]);
            snprintf(text, sizeof(text), "%s = %g and %s = %g %s: %s must exceed %s%s",
                     HERA_VR_NAME[lo], v[lo], HERA_VR_NAME[hi], v[hi], HERA_PAIR_UNIT[i],
                     HERA_VR_NAME[hi], HERA_VR_NAME[lo], need);
            return fail(c, function, text);
        }
    }
    return fmi2OK;
}

/* what holds once initialization is over: the parameter pairs, then the run checks */
static fmi2Status check_running(Instance *c, const double *v, const char *function) {
    fmi2Status st = check_pairs(c, v, function);
    return st == fmi2OK ? check_run(c, v, function) : st;
}

/* the pair and run checks apply once initialization is over */
static int running(int mode) { return mode == MODE_EVENT || mode == MODE_CONTINUOUS; }

/* check the candidate variables and take them (nothing changes when they are refused) */
static fmi2Status take_candidate(Instance *c, const char *function) {
    fmi2Status st = check_ranges(c, c->candidate, function);
    if (st == fmi2OK && running(c->s.mode)) st = check_running(c, c->candidate, function);
    if (st != fmi2OK) return st;
    memcpy(c->s.v, c->candidate, sizeof(c->s.v));
    c->dirty = 1;
    return fmi2OK;
}

/* a state handed back by the importer: a known mode, finite time, and the same checks */
static fmi2Status check_snapshot(Instance *c, const Snapshot *s, const char *function) {
    fmi2Status st;
    if (s->mode < MODE_INSTANTIATED || s->mode > MODE_ERROR)
        return fail(c, function, "the state's mode is not one of this FMU's");
    if (!isfinite(s->time)) return fail(c, function, "the state's time is not finite");
    st = check_ranges(c, s->v, function);
    if (st == fmi2OK && running(s->mode)) st = check_running(c, s->v, function);
    return st;
}

static void set_start_values(Instance *c) {
    memcpy(c->s.v, HERA_START, sizeof(c->s.v));
    c->s.time = 0.0;
    c->s.mode = MODE_INSTANTIATED;
    c->dirty = 1;
}

/* -- common functions -------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    c->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    const char *name = instanceName != NULL ? instanceName : HERA_MODEL_IDENTIFIER;
    (void)fmuResourceLocation; /* everything is embedded: no resources are read */
    (void)visible;
    if (functions == NULL) return NULL;
    c = (Instance *)alloc_zero(functions, 1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->cb = *functions;
    c->logging = loggingOn ? 1 : 0;
    c->name = (char *)alloc_zero(functions, strlen(name) + 1, 1);
    if (c->name == NULL) {
        release(functions, c);
        return NULL;
    }
    strcpy(c->name, name);
    if (fmuType != fmi2ModelExchange) {
        fail(c, "fmi2Instantiate", "this FMU supports Model Exchange only");
        release(functions, c->name);
        release(functions, c);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, HERA_GUID) != 0) {
        fail(c, "fmi2Instantiate", "the GUID does not match this binary (expected " HERA_GUID ")");
        release(functions, c->name);
        release(functions, c);
        return NULL;
    }
    set_start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    fmi2CallbackFunctions cb;
    if (c == NULL) return;
    cb = c->cb;
    release(&cb, c->name);
    release(&cb, c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2SetupExperiment", IN_MODE(MODE_INSTANTIATED));
    /* refused, nothing changed: a time that is not a number would reach every later call */
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment", "startTime is not finite");
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(c, "fmi2SetupExperiment",
                    "stopTime is not a finite time at or after startTime");
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0))
        return fail(c, "fmi2SetupExperiment", "tolerance is not a positive finite number");
    c->s.time = startTime;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2EnterInitializationMode", IN_MODE(MODE_INSTANTIATED));
    c->s.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    fmi2Status st;
    ALLOWED("fmi2ExitInitializationMode", IN_MODE(MODE_INITIALIZATION));
    st = check_running(c, c->s.v, "fmi2ExitInitializationMode"); /* stays in initialization */
    if (st != fmi2OK) return st;
    st = evaluate(c, "fmi2ExitInitializationMode");
    if (st != fmi2OK) {
        c->s.mode = MODE_ERROR;
        return st;
    }
    c->s.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2Terminate", IN_MODE(MODE_EVENT) || IN_MODE(MODE_CONTINUOUS));
    c->s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    set_start_values(c);
    return fmi2OK;
}

/* -- getting and setting values ------------------------------------------------------------ */
static int settable(const Instance *c, int kind) {
    switch (kind) {
    case K_STATE:
    case K_FIXED:
        return IN_MODE(MODE_INSTANTIATED) || IN_MODE(MODE_INITIALIZATION);
    case K_TUNABLE:
        return IN_MODE(MODE_INSTANTIATED) || IN_MODE(MODE_INITIALIZATION) || IN_MODE(MODE_EVENT);
    case K_INPUT:
        return !IN_MODE(MODE_TERMINATED) && !IN_MODE(MODE_ERROR);
    default:
        return 0;
    }
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ALLOWED("fmi2GetReal", !IN_MODE(MODE_ERROR));
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(c, "fmi2GetReal", "NULL argument");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NV || HERA_VR_KIND[vr[i]] == K_HIDDEN)
            return fail(c, "fmi2GetReal", "unknown value reference");
        if (HERA_VR_KIND[vr[i]] == K_DERIVATIVE || HERA_VR_KIND[vr[i]] == K_COMPUTED) {
            fmi2Status st = evaluate(c, "fmi2GetReal");
            if (st != fmi2OK) return st;
        }
        value[i] = c->s.v[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ALLOWED("fmi2SetReal", !IN_MODE(MODE_ERROR) && !IN_MODE(MODE_TERMINATED));
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) return fail(c, "fmi2SetReal", "NULL argument");
    memcpy(c->candidate, c->s.v, sizeof(c->candidate));
    for (i = 0; i < nvr; i++) {
        char text[300];
        if (vr[i] >= NV || HERA_VR_KIND[vr[i]] == K_HIDDEN)
            return fail(c, "fmi2SetReal", "unknown value reference");
        if (!settable(c, HERA_VR_KIND[vr[i]])) {
            snprintf(text, sizeof(text), "%s cannot be set in %s mode", HERA_VR_NAME[vr[i]],
                     MODE_NAMES[c->s.mode]);
            return fail(c, "fmi2SetReal", text);
        }
        if (!isfinite(value[i])) {
            snprintf(text, sizeof(text), "%s: the value is not finite", HERA_VR_NAME[vr[i]]);
            return fail(c, "fmi2SetReal", text);
        }
        c->candidate[vr[i]] = value[i];
    }
    return take_candidate(c, "fmi2SetReal");
}

/* the model has no Integer, Boolean or String variables: a getter or setter of those takes
   no value reference (an empty call is fine) */
#define NO_VARIABLES(name, value_type, kind)                                                \
    fmi2Status name(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,          \
                    value_type value[]) {                                                   \
        Instance *c = (Instance *)comp;                                                     \
        (void)vr;                                                                           \
        (void)value;                                                                        \
        if (c == NULL) return fmi2Error;                                                    \
        return nvr == 0 ? fmi2OK : fail(c, #name, "the model has no " kind " variables");   \
    }

NO_VARIABLES(fmi2GetInteger, fmi2Integer, "Integer")
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean, "Boolean")
NO_VARIABLES(fmi2GetString, fmi2String, "String")
NO_VARIABLES(fmi2SetInteger, const fmi2Integer, "Integer")
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean, "Boolean")
NO_VARIABLES(fmi2SetString, const fmi2String, "String")

/* -- FMU state: a copy of time, mode and every variable -------------------------------------- */
#define SERIAL_MAGIC HERA_SERIAL_MAGIC /* generated: hera_sym.export.fmu.SERIAL_MAGIC */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    Snapshot *s;
    if (c == NULL || state == NULL) return fmi2Error;
    s = (Snapshot *)*state;
    if (s == NULL) {
        s = (Snapshot *)alloc_zero(&c->cb, 1, sizeof(Snapshot));
        if (s == NULL) return fail(c, "fmi2GetFMUstate", "out of memory");
    }
    *s = c->s;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = (Instance *)comp;
    if (c == NULL) return fmi2Error;
    if (state == NULL) return fail(c, "fmi2SetFMUstate", "NULL state");
    if (check_snapshot(c, (const Snapshot *)state, "fmi2SetFMUstate") != fmi2OK)
        return fmi2Error;
    c->s = *(const Snapshot *)state;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    if (c == NULL || state == NULL) return fmi2Error;
    release(&c->cb, *state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Instance *c = (Instance *)comp;
    (void)state;
    if (c == NULL || size == NULL) return fmi2Error;
    *size = sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID) + sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    Instance *c = (Instance *)comp;
    size_t need = sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID) + sizeof(Snapshot);
    if (c == NULL) return fmi2Error;
    if (state == NULL || bytes == NULL || size < need)
        return fail(c, "fmi2SerializeFMUstate", "bad state or buffer");
    memcpy(bytes, SERIAL_MAGIC, sizeof(SERIAL_MAGIC));
    memcpy(bytes + sizeof(SERIAL_MAGIC), HERA_GUID, sizeof(HERA_GUID));
    memcpy(bytes + sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID), state, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    size_t need = sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID) + sizeof(Snapshot);
    Snapshot *s;
    if (c == NULL || state == NULL) return fmi2Error;
    if (bytes == NULL || size != need || memcmp(bytes, SERIAL_MAGIC, sizeof(SERIAL_MAGIC)) != 0
        || memcmp(bytes + sizeof(SERIAL_MAGIC), HERA_GUID, sizeof(HERA_GUID)) != 0)
        return fail(c, "fmi2DeSerializeFMUstate", "the bytes are not a state of this FMU");
    {
        Snapshot probe; /* checked before anything is allocated or written */
        memcpy(&probe, bytes + sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID), sizeof(Snapshot));
        if (check_snapshot(c, &probe, "fmi2DeSerializeFMUstate") != fmi2OK) return fmi2Error;
    }
    s = (Snapshot *)*state;
    if (s == NULL) {
        s = (Snapshot *)alloc_zero(&c->cb, 1, sizeof(Snapshot));
        if (s == NULL) return fail(c, "fmi2DeSerializeFMUstate", "out of memory");
    }
    memcpy(s, bytes + sizeof(SERIAL_MAGIC) + sizeof(HERA_GUID), sizeof(Snapshot));
    *state = s;
    return fmi2OK;
}

/* -- directional derivatives: d(unknowns) = J d(knowns), knowns = states and inputs ----------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp,
                                        const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ALLOWED("fmi2GetDirectionalDerivative", !IN_MODE(MODE_INSTANTIATED)
            && !IN_MODE(MODE_TERMINATED) && !IN_MODE(MODE_ERROR));
    memset(c->seed_x, 0, sizeof(c->seed_x));
    memset(c->seed_u, 0, sizeof(c->seed_u));
    for (i = 0; i < nKnown; i++) {
        fmi2ValueReference r = vKnown_ref[i];
        if (r < NV && HERA_VR_KIND[r] == K_STATE) c->seed_x[r - OFF_X] += dvKnown[i];
        else if (r < NV && HERA_VR_KIND[r] == K_INPUT) c->seed_u[r - OFF_U] += dvKnown[i];
        else return fail(c, "fmi2GetDirectionalDerivative",
                         "a known must be a continuous state or an input");
    }
    c->arg[0] = c->s.v + OFF_X;
    c->arg[1] = c->s.v + OFF_U;
    c->arg[2] = c->s.v + OFF_Q;
    c->arg[3] = c->seed_x;
    c->arg[4] = c->seed_u;
    c->res[0] = c->sens_xdot;
    c->res[1] = c->sens_y;
    if (HERA_FWD(c->arg, c->res, c->iw, c->w, 0) != 0)
        return fail(c, "fmi2GetDirectionalDerivative", "the derivative function failed");
    for (i = 0; i < nUnknown; i++) {
        fmi2ValueReference r = vUnknown_ref[i];
        int kind = r < NV ? HERA_VR_KIND[r] : K_HIDDEN;
        if (kind == K_DERIVATIVE) dvUnknown[i] = c->sens_xdot[r - OFF_XDOT];
        else if (kind == K_COMPUTED) dvUnknown[i] = c->sens_y[r - OFF_Y];
        else if (kind == K_STATE) dvUnknown[i] = c->seed_x[r - OFF_X];
        else if (kind == K_INPUT) dvUnknown[i] = c->seed_u[r - OFF_U];
        else return fail(c, "fmi2GetDirectionalDerivative",
                         "an unknown must be a derivative, an output or a state");
    }
    return fmi2OK;
}

/* -- Model Exchange ------------------------------------------------------------------------ */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2EnterEventMode", IN_MODE(MODE_CONTINUOUS) || IN_MODE(MODE_EVENT));
    c->s.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2NewDiscreteStates", IN_MODE(MODE_EVENT));
    if (info == NULL) return fail(c, "fmi2NewDiscreteStates", "NULL argument");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2EnterContinuousTimeMode", IN_MODE(MODE_EVENT));
    c->s.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOWED("fmi2CompletedIntegratorStep", IN_MODE(MODE_CONTINUOUS));
    if (enterEventMode != NULL) *enterEventMode = fmi2False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2SetTime", IN_MODE(MODE_EVENT) || IN_MODE(MODE_CONTINUOUS));
    if (!isfinite(time)) return fail(c, "fmi2SetTime", "the time is not finite");
    c->s.time = time; /* autonomous model: the time enters no equation */
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2SetContinuousStates", IN_MODE(MODE_CONTINUOUS));
    if (nx != HERA_NX || x == NULL)
        return fail(c, "fmi2SetContinuousStates", "wrong number of states");
    memcpy(c->candidate, c->s.v, sizeof(c->candidate));
    memcpy(c->candidate + OFF_X, x, HERA_NX * sizeof(double));
    return take_candidate(c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    Instance *c = (Instance *)comp;
    fmi2Status st;
    ALLOWED("fmi2GetDerivatives", !IN_MODE(MODE_INSTANTIATED) && !IN_MODE(MODE_ERROR));
    if (nx != HERA_NX || derivatives == NULL)
        return fail(c, "fmi2GetDerivatives", "wrong number of states");
    st = evaluate(c, "fmi2GetDerivatives");
    if (st != fmi2OK) return st;
    memcpy(derivatives, c->s.v + OFF_XDOT, HERA_NX * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    Instance *c = (Instance *)comp;
    (void)eventIndicators;
    if (c == NULL) return fmi2Error;
    return ni == 0 ? fmi2OK : fail(c, "fmi2GetEventIndicators", "the model has no events");
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    ALLOWED("fmi2GetContinuousStates", !IN_MODE(MODE_ERROR));
    if (nx != HERA_NX || x == NULL)
        return fail(c, "fmi2GetContinuousStates", "wrong number of states");
    memcpy(x, c->s.v + OFF_X, HERA_NX * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[],
                                             size_t nx) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (c == NULL) return fmi2Error;
    if (nx != HERA_NX || x_nominal == NULL)
        return fail(c, "fmi2GetNominalsOfContinuousStates", "wrong number of states");
    for (i = 0; i < nx; i++) x_nominal[i] = HERA_NOMINAL[i];
    return fmi2OK;
}
