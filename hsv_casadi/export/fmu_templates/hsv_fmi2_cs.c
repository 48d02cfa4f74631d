/* FMI 2.0 co-simulation wrapper of hsv-casadi (hand-written; the same file serves every FMU).
 *
 * The model is two CasADi-generated functions (hsv_fmu_generated.c) and a table of variables
 * (hsv_fmu_vars.h), both written by `hsv export-fmu`:
 *   hsv_fmu_init(q)    -> s0          q = the parameters, s0 = the internal state
 *   hsv_fmu_step(s, v) -> (s_next, y) v = parameters then inputs, y = the outputs;
 *                                      s_next is s one controller period HSV_DT later with v held.
 * Every variable is a Real; its value reference is its index in r[] (parameters, inputs, outputs).
 * doStep advances whole controller periods only; outputs are evaluated from the state and the
 * current inputs when read, so they are those of the sample at the current communication point.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hsv_fmu_generated.h"
#include "hsv_fmu_vars.h"

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED, MODE_ERROR } hsv_mode;

typedef struct {
    fmi2CallbackFunctions cb; /* copied: the caller's struct need not outlive fmi2Instantiate */
    char *name;
    fmi2Boolean logging_on;
    hsv_mode mode;
    double r[HSV_NR];  /* every variable by value reference */
    double s[HSV_NS];  /* internal state */
    double s_next[HSV_NS];
    double t_start;
    long long k;       /* controller periods done since t_start */
    int outputs_valid; /* r[outputs] reflect s and the current parameters and inputs */
    /* CasADi work arrays, sized by the generated *_work functions */
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
} hsv_instance;

static void log_msg(hsv_instance *m, fmi2Status status, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (m == NULL || m->cb.logger == NULL) return;
    if (status == fmi2OK && !m->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    m->cb.logger(m->cb.componentEnvironment, m->name, status, status == fmi2OK ? "logAll" : "logStatusError",
                 "%s", buf);
}

static fmi2Status fail(hsv_instance *m, const char *fn, const char *why) {
    log_msg(m, fmi2Error, "%s: %s", fn, why);
    return fmi2Error;
}

static void reset_values(hsv_instance *m) {
    memcpy(m->r, HSV_START, sizeof m->r);
    memset(m->s, 0, sizeof m->s);
    m->t_start = 0.0;
    m->k = 0;
    m->outputs_valid = 0;
    m->mode = MODE_INSTANTIATED;
}

static int call_init(hsv_instance *m) {
    m->arg[0] = m->r;
    m->res[0] = m->s;
    return hsv_fmu_init(m->arg, m->res, m->iw, m->w, 0);
}

/* s_next and (optionally) the outputs from s and the current parameters and inputs. */
static int call_step(hsv_instance *m, double *y) {
    m->arg[0] = m->s;
    m->arg[1] = m->r;
    m->res[0] = m->s_next;
    m->res[1] = y;
    return hsv_fmu_step(m->arg, m->res, m->iw, m->w, 0);
}

static int finite_state(const double *s) {
    for (int i = 0; i < HSV_NS; ++i)
        if (!isfinite(s[i])) return 0;
    return 1;
}

static fmi2Status update_outputs(hsv_instance *m) {
    if (m->outputs_valid) return fmi2OK;
    if (m->mode == MODE_INSTANTIATED || m->mode == MODE_INITIALIZATION) {
        if (call_init(m) != 0) return fail(m, "fmi2GetReal", "initial state evaluation failed");
    }
    if (call_step(m, m->r + HSV_NPAR + HSV_NIN) != 0) return fail(m, "fmi2GetReal", "output evaluation failed");
    m->outputs_valid = 1;
    return fmi2OK;
}

/* ---- common functions ---- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    ((hsv_instance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

static void free_instance(hsv_instance *m) {
    fmi2CallbackFreeMemory free_memory = m->cb.freeMemory;
    hsv_fmu_step_release(0);
    hsv_fmu_step_decref();
    hsv_fmu_init_decref();
    free_memory((void *)m->arg);
    free_memory(m->res);
    free_memory(m->iw);
    free_memory(m->w);
    free_memory(m->name);
    free_memory(m);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    hsv_instance *m;
    casadi_int n_arg, n_res, n_iw, n_w, a, b, c, d;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) return NULL;
    if (instanceName == NULL) instanceName = "";
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, HSV_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              fmuType != fmi2CoSimulation ? "fmi2Instantiate: %s supports co-simulation only"
                                                          : "fmi2Instantiate: GUID does not match %s's model description",
                              HSV_MODEL_IDENTIFIER);
        return NULL;
    }
    m = (hsv_instance *)functions->allocateMemory(1, sizeof(hsv_instance));
    if (m == NULL) return NULL;
    m->cb = *functions;
    m->logging_on = loggingOn;
    m->name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    /* One set of work arrays fits both functions. */
    hsv_fmu_init_work(&n_arg, &n_res, &n_iw, &n_w);
    hsv_fmu_step_work(&a, &b, &c, &d);
    if (a > n_arg) n_arg = a;
    if (b > n_res) n_res = b;
    if (c > n_iw) n_iw = c;
    if (d > n_w) n_w = d;
    m->arg = (const casadi_real **)functions->allocateMemory((size_t)n_arg + 1, sizeof(casadi_real *));
    m->res = (casadi_real **)functions->allocateMemory((size_t)n_res + 1, sizeof(casadi_real *));
    m->iw = (casadi_int *)functions->allocateMemory((size_t)n_iw + 1, sizeof(casadi_int));
    m->w = (casadi_real *)functions->allocateMemory((size_t)n_w + 1, sizeof(casadi_real));
    hsv_fmu_init_incref();
    hsv_fmu_step_incref();
    hsv_fmu_step_checkout();
    if (m->name == NULL || m->arg == NULL || m->res == NULL || m->iw == NULL || m->w == NULL) {
        free_instance(m);
        return NULL;
    }
    strcpy(m->name, instanceName);
    reset_values(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c != NULL) free_instance((hsv_instance *)c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    hsv_instance *m = (hsv_instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (m == NULL) return fmi2Error;
    if (m->mode != MODE_INSTANTIATED) return fail(m, "fmi2SetupExperiment", "only allowed after fmi2Instantiate");
    m->t_start = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL) return fmi2Error;
    if (m->mode != MODE_INSTANTIATED) return fail(m, "fmi2EnterInitializationMode", "only allowed after fmi2Instantiate");
    m->mode = MODE_INITIALIZATION;
    m->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL) return fmi2Error;
    if (m->mode != MODE_INITIALIZATION) return fail(m, "fmi2ExitInitializationMode", "not in initialization mode");
    if (call_init(m) != 0 || !finite_state(m->s)) {
        m->mode = MODE_ERROR;
        return fail(m, "fmi2ExitInitializationMode", "the initial state is not finite; check the parameters");
    }
    m->k = 0;
    m->outputs_valid = 0;
    m->mode = MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL) return fmi2Error;
    m->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL) return fmi2Error;
    reset_values(m);
    return fmi2OK;
}

/* ---- variables: Reals only ---- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    hsv_instance *m = (hsv_instance *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) return fail(m, "fmi2GetReal", "NULL argument");
    for (i = 0; i < nvr; ++i)
        if (vr[i] >= HSV_NR) return fail(m, "fmi2GetReal", "unknown value reference");
    for (i = 0; i < nvr; ++i)
        if (vr[i] >= HSV_NPAR + HSV_NIN) {
            if (update_outputs(m) != fmi2OK) return fmi2Error;
            break;
        }
    for (i = 0; i < nvr; ++i) value[i] = m->r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    hsv_instance *m = (hsv_instance *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || value == NULL) return fail(m, "fmi2SetReal", "NULL argument");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= HSV_NPAR + HSV_NIN) {
            log_msg(m, fmi2Error, "fmi2SetReal: value reference %u is not a parameter or an input", (unsigned)vr[i]);
            return fmi2Error;
        }
        if (m->mode == MODE_STEP && vr[i] < HSV_NPAR && !HSV_TUNABLE[vr[i]]) {
            log_msg(m, fmi2Error, "fmi2SetReal: parameter with value reference %u is fixed after initialization",
                    (unsigned)vr[i]);
            return fmi2Error;
        }
        if (m->mode == MODE_TERMINATED || m->mode == MODE_ERROR)
            return fail(m, "fmi2SetReal", "not allowed after fmi2Terminate or an error");
    }
    for (i = 0; i < nvr; ++i) m->r[vr[i]] = value[i];
    m->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2GetInteger", "this FMU has no Integer variables");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2GetBoolean", "this FMU has no Boolean variables");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2GetString", "this FMU has no String variables");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2SetInteger", "this FMU has no Integer variables");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2SetBoolean", "this FMU has no Boolean variables");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : fail((hsv_instance *)c, "fmi2SetString", "this FMU has no String variables");
}

/* ---- not supported (the model description says so) ---- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return fail((hsv_instance *)c, "fmi2GetFMUstate", "not supported (canGetAndSetFMUstate = false)");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s;
    return fail((hsv_instance *)c, "fmi2SetFMUstate", "not supported (canGetAndSetFMUstate = false)");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return fail((hsv_instance *)c, "fmi2FreeFMUstate", "not supported (canGetAndSetFMUstate = false)");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s;
    (void)n;
    return fail((hsv_instance *)c, "fmi2SerializedFMUstateSize", "not supported");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s;
    (void)b;
    (void)n;
    return fail((hsv_instance *)c, "fmi2SerializeFMUstate", "not supported");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s;
    (void)b;
    (void)n;
    return fail((hsv_instance *)c, "fmi2DeSerializeFMUstate", "not supported");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                        fmi2Real dvu[]) {
    (void)vu;
    (void)nu;
    (void)vk;
    (void)nk;
    (void)dvk;
    (void)dvu;
    return fail((hsv_instance *)c, "fmi2GetDirectionalDerivative", "not supported");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((hsv_instance *)c, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs = false)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((hsv_instance *)c, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder = 0)");
}
fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((hsv_instance *)c, "fmi2CancelStep", "not supported (doStep is synchronous)");
}

/* ---- stepping ---- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    hsv_instance *m = (hsv_instance *)c;
    double t_now, periods;
    long long n, i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL) return fmi2Error;
    if (m->mode != MODE_STEP) return fail(m, "fmi2DoStep", "not in step mode (call fmi2ExitInitializationMode first)");
    t_now = m->t_start + (double)m->k * HSV_DT;
    if (fabs(currentCommunicationPoint - t_now) > 1e-6 * HSV_DT + 1e-12 * fabs(t_now)) {
        log_msg(m, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s",
                currentCommunicationPoint, t_now);
        return fmi2Error;
    }
    periods = communicationStepSize / HSV_DT;
    n = llround(periods);
    if (communicationStepSize < 0 || fabs(periods - (double)n) > 1e-6) {
        log_msg(m, fmi2Error, "fmi2DoStep: communicationStepSize = %.17g s is not a whole multiple of the "
                "controller period %g s; the controller samples every %g s", communicationStepSize, HSV_DT, HSV_DT);
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        if (call_step(m, NULL) != 0 || !finite_state(m->s_next)) {
            m->mode = MODE_ERROR;
            log_msg(m, fmi2Error, "fmi2DoStep: the state became NaN/inf at t = %.17g s", t_now + (double)i * HSV_DT);
            return fmi2Error;
        }
        memcpy(m->s, m->s_next, sizeof m->s);
        m->k += 1;
    }
    m->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return fail((hsv_instance *)c, "fmi2GetStatus", "no asynchronous status (doStep is synchronous)");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL || value == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fail(m, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is available");
    *value = m->t_start + (double)m->k * HSV_DT;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return fail((hsv_instance *)c, "fmi2GetIntegerStatus", "not available");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    hsv_instance *m = (hsv_instance *)c;
    if (m == NULL || value == NULL) return fmi2Error;
    if (s != fmi2Terminated) return fail(m, "fmi2GetBooleanStatus", "only fmi2Terminated is available");
    *value = fmi2False; /* the FMU never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return fail((hsv_instance *)c, "fmi2GetStringStatus", "not available");
}
