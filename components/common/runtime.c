/* telecosim: the shared FMI 2.0 co-simulation runtime (state machine, checks, storage,
 * logging; the FMU state is in fmu_state.c). See runtime.h. */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime_internal.h"

static const double START_REAL[N_R + 1] = START_R;
static const int START_INT[N_I + 1] = START_I;
static const int START_BOOL[N_B + 1] = START_B;
static const char *START_STR[N_S + 1] = START_S;
static const char *NAME_R[N_R + 1] = NAMES_R;
static const char *NAME_I[N_I + 1] = NAMES_I;
static const char *NAME_B[N_B + 1] = NAMES_B;
static const char *NAME_S[N_S + 1] = NAMES_S;
static const int CAUS_R[N_R + 1] = CAUSALITY_R;
static const int CAUS_I[N_I + 1] = CAUSALITY_I;
static const int CAUS_B[N_B + 1] = CAUSALITY_B;
static const int CAUS_S[N_S + 1] = CAUSALITY_S;
static const int MIN_INT[N_I + 1] = MIN_I; /* the values fmi2SetInteger accepts: an */
static const int MAX_INT[N_I + 1] = MAX_I; /* Enumeration's items, any int otherwise */
static const char *ITEMS_INT[N_I + 1] = ITEMS_I;

/* ------------------------------------------------------------------ logging */

static void vlog(Component *c, fmi2Status status, unsigned category, const char *cat_name,
                 const char *fmt, va_list ap) {
    char msg[1024];
    if (!c || !c->cb.logger) return;
    /* errors always reach the importer; other categories only when enabled */
    if (category != LOG_ERROR && !(c->logging_on && (c->categories & category))) return;
    vsnprintf(msg, sizeof msg, fmt, ap);
    c->cb.logger(c->cb.componentEnvironment, c->instance_name, status, cat_name, "%s", msg);
}

void log_error(Component *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2Error, LOG_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
}

void log_warning(Component *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2Warning, LOG_WARNING, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void log_event(Component *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2OK, LOG_EVENTS, "logEvents", fmt, ap);
    va_end(ap);
}

int check_nonneg(Component *c, const char *name, double value) {
    if (value >= 0.0) return 1;
    log_error(c, "parameter %s = %g is invalid: it must be >= 0", name, value);
    return 0;
}

int check_positive(Component *c, const char *name, double value) {
    if (value > 0.0) return 1;
    log_error(c, "parameter %s = %g is invalid: it must be > 0", name, value);
    return 0;
}

int check_range(Component *c, const char *name, double value, double lo, double hi) {
    if (value >= lo && value <= hi) return 1;
    log_error(c, "parameter %s = %g is invalid: it must lie in [%g, %g]", name, value, lo, hi);
    return 0;
}

/* ------------------------------------------------------------------ buffers */

int buf_push(Component *c, DynBuf *b, double value) {
    if (b->len == b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 64;
        double *data = realloc(b->data, cap * sizeof *data);
        if (!data) {
            log_error(c, "out of memory growing a buffer to %zu values", cap);
            return 0;
        }
        b->data = data;
        b->cap = cap;
    }
    b->data[b->len++] = value;
    return 1;
}

void buf_drop_front(DynBuf *b, size_t n) {
    if (n >= b->len) {
        b->len = 0;
        return;
    }
    memmove(b->data, b->data + n, (b->len - n) * sizeof *b->data);
    b->len -= n;
}

void buf_clear(DynBuf *b) { b->len = 0; }

/* ------------------------------------------------------------------ helpers */

char *runtime_strdup(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s ? s : "", n);
    return d;
}

static int hex_digit(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* The local path of a file URI (RFC 8089): file:///a/b%20c, file://localhost/a/b%20c and
 * file:/a/b%20c -> /a/b c. NULL (and *why set) for anything else: no URI, another scheme, a
 * remote host (file://host/share is not a local path), a relative path, a malformed or NUL
 * percent escape (file:///%%%% is not "/"). */
static char *uri_to_path(const char *uri, const char **why) {
    const char *p;
    char *out, *o;
    *why = NULL;
    if (!uri) return NULL;
    if (strncmp(uri, "file:", 5) != 0) {
        *why = "not a file: URI";
        return NULL;
    }
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        else if (*p != '/') {
            *why = "it names a remote host (only local files are read)";
            return NULL;
        }
    }
    if (*p != '/') {
        *why = "its path is not absolute";
        return NULL;
    }
    out = malloc(strlen(p) + 1);
    if (!out) return NULL;
    for (o = out; *p; p++) {
        if (*p == '%') {
            int hi = p[1] ? hex_digit(p[1]) : -1, lo = (hi >= 0 && p[2]) ? hex_digit(p[2]) : -1;
            if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) {
                free(out);
                *why = "it has a malformed percent escape";
                return NULL;
            }
            *o++ = (char)(16 * hi + lo);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = 0;
    return out;
}

static void set_defaults(Component *c) {
    int k;
    memcpy(c->r, START_REAL, sizeof c->r);
    memcpy(c->i, START_INT, sizeof c->i);
    memcpy(c->b, START_BOOL, sizeof c->b);
    for (k = 0; k < N_S; k++) {
        free(c->s[k]);
        c->s[k] = runtime_strdup(START_STR[k]);
    }
    memset(c->dr, 0, sizeof c->dr);
    memset(c->dr_set, 0, sizeof c->dr_set);
    memset(&c->m, 0, sizeof c->m);
    for (k = 0; k < MODEL_NBUF; k++) buf_clear(&c->buf[k]);
    c->time = c->start_time = 0.0;
    c->outputs_dirty = 1;
    c->setup_dirty = 1;
}

static int ensure_setup(Component *c) {
    if (c->setup_dirty) {
        if (model_setup(c) != 0) {
            c->state = ST_ERROR;
            return 0;
        }
        c->setup_dirty = 0;
        c->outputs_dirty = 1;
    }
    return 1;
}

static int ensure_outputs(Component *c) {
    if (!IN_STATE(c, IN_INIT | IN_STEP)) return 1;
    if (!ensure_setup(c)) return 0;
    if (c->outputs_dirty) {
        if (model_outputs(c) != 0) {
            c->state = ST_ERROR;
            return 0;
        }
        c->outputs_dirty = 0;
    }
    return 1;
}

/* the optional hooks of runtime.h: no-ops unless the model defines its own */
__attribute__((weak)) int model_instantiate(Component *c) {
    (void)c;
    return 0;
}

__attribute__((weak)) void model_free(Component *c) { (void)c; }

__attribute__((weak)) int model_start(Component *c) {
    (void)c;
    return 0;
}

__attribute__((weak)) void model_terminate(Component *c) { (void)c; }

/* ------------------------------------------------------------------ allowed states */

static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepComplete",
                                          "terminated", "error"};

int runtime_allowed(Component *c, unsigned mask, const char *function) {
    if (IN_STATE(c, mask)) return 1;
    if (mask == IN_NONE)
        log_error(c, "%s: not provided by this FMU", function);
    else
        log_error(c, "%s: not allowed in state %s%s", function, STATE_NAMES[c->state],
                  c->state == ST_ERROR ? "; call fmi2Reset" : "");
    return 0;
}

/* ------------------------------------------------------------------ FMI 2.0 API */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    Component *c = comp;
    size_t k;
    CHECK_STATE(c, fmi2SetDebugLogging);
    if (n && !categories) return fmi2Error;
    c->logging_on = loggingOn;
    if (n == 0) {
        c->categories = loggingOn ? LOG_ALL : LOG_ERROR;
        return fmi2OK;
    }
    c->categories = LOG_ERROR;
    for (k = 0; k < n; k++) {
        const char *cat = categories[k];
        if (!cat) continue;
        if (!strcmp(cat, "logStatusError")) c->categories |= LOG_ERROR;
        else if (!strcmp(cat, "logStatusWarning")) c->categories |= LOG_WARNING;
        else if (!strcmp(cat, "logEvents")) c->categories |= LOG_EVENTS;
        else if (!strcmp(cat, "logAll")) c->categories |= LOG_ALL;
        else {
            log_error(c, "fmi2SetDebugLogging: unknown log category '%s'", cat);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Component *c;
    int k;
    (void)visible;
    if (!functions || !instanceName) return NULL;
    c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->cb = *functions;
    c->instance_name = runtime_strdup(instanceName);
    c->logging_on = loggingOn;
    c->categories = loggingOn ? LOG_ALL : LOG_ERROR;
    if (fmuType != fmi2CoSimulation) {
        log_error(c, "fmi2Instantiate: %s supports co-simulation only", MODEL_IDENTIFIER_STRING);
        goto fail;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_error(c, "fmi2Instantiate: GUID %s does not match the binary's %s: rebuild the FMU",
                  fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        goto fail;
    }
    {
        const char *why;
        c->resources = uri_to_path(fmuResourceLocation, &why);
        if (why)
            log_warning(c, "fmi2Instantiate: fmuResourceLocation '%s' is not used: %s; files are looked up "
                        "as given", fmuResourceLocation, why);
    }
    set_defaults(c);
    c->state = ST_INSTANTIATED;
    if (model_instantiate(c) != 0) {
        model_free(c);
        for (k = 0; k < N_S; k++) free(c->s[k]);
        for (k = 0; k < MODEL_NBUF; k++) free(c->buf[k].data);
        free(c->resources);
        goto fail;
    }
    return c;
fail:
    free(c->instance_name);
    free(c);
    return NULL;
}

void fmi2FreeInstance(fmi2Component comp) {
    Component *c = comp;
    int k;
    if (!c || !runtime_allowed(c, MASK_fmi2FreeInstance, "fmi2FreeInstance")) return;
    model_free(c);
    for (k = 0; k < N_S; k++) free(c->s[k]);
    for (k = 0; k < MODEL_NBUF; k++) free(c->buf[k].data);
    free(c->resources);
    free(c->instance_name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Component *c = comp;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK_STATE(c, fmi2SetupExperiment);
    if (!isfinite(startTime)) {
        log_error(c, "fmi2SetupExperiment: start time must be finite");
        return fmi2Error;
    }
    c->time = c->start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Component *c = comp;
    CHECK_STATE(c, fmi2EnterInitializationMode);
    c->state = ST_INIT;
    c->setup_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Component *c = comp;
    CHECK_STATE(c, fmi2ExitInitializationMode);
    if (!ensure_setup(c)) return fmi2Error;
    if (model_start(c) != 0) {
        c->state = ST_ERROR;
        return fmi2Error;
    }
    c->state = ST_STEP;
    log_event(c, "initialised at t = %g", c->time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Component *c = comp;
    CHECK_STATE(c, fmi2Terminate);
    model_terminate(c);
    /* the final values stay readable: outputs are computed lazily, so compute them now */
    if (!ensure_outputs(c)) return fmi2Error;
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Component *c = comp;
    CHECK_STATE(c, fmi2Reset);
    model_free(c);
    set_defaults(c);
    c->state = ST_INSTANTIATED;
    if (model_instantiate(c) != 0) {
        c->state = ST_ERROR;
        return fmi2Error;
    }
    log_event(c, "reset");
    return fmi2OK;
}

/* ---- getters and setters ---- */

static int check_vr(Component *c, const char *fname, fmi2ValueReference vr, int n) {
    if (n <= 0 || vr >= (fmi2ValueReference)n) {
        log_error(c, "%s: unknown value reference %u", fname, vr);
        return 0;
    }
    return 1;
}

static int settable(Component *c, const char *fname, const char *name, int causality) {
    if (causality == CAUS_INPUT) {
        if (IN_STATE(c, SETTABLE_INPUT)) return 1;
        log_error(c, "%s: input %s cannot be set after fmi2Terminate", fname, name);
        return 0;
    }
    if (causality == CAUS_PARAMETER) {
        if (IN_STATE(c, SETTABLE_PARAMETER)) return 1;
        log_error(c, "%s: parameter %s can only be set before initialization ends", fname, name);
        return 0;
    }
    log_error(c, "%s: %s is not an input or a parameter", fname, name);
    return 0;
}

/* fmi2GetReal, fmi2GetInteger, fmi2GetBoolean: the values of one type, outputs brought up to
 * date first */
#define GETTER(fname, ctype, count, values)                                               \
    fmi2Status fname(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,     \
                     ctype value[]) {                                                   \
        Component *c = comp;                                                            \
        size_t k;                                                                       \
        CHECK_STATE(c, fname);                                                          \
        if (nvr && (!vr || !value)) return fmi2Error;                                   \
        if (!ensure_outputs(c)) return fmi2Error;                                       \
        for (k = 0; k < nvr; k++) {                                                     \
            if (!check_vr(c, #fname, vr[k], count)) return fmi2Error;                   \
            value[k] = c->values[vr[k]];                                                \
        }                                                                               \
        return fmi2OK;                                                                  \
    }

GETTER(fmi2GetReal, fmi2Real, N_R, r)
GETTER(fmi2GetInteger, fmi2Integer, N_I, i)
GETTER(fmi2GetBoolean, fmi2Boolean, N_B, b)

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Component *c = comp;
    size_t k;
    CHECK_STATE(c, fmi2GetString);
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (!check_vr(c, "fmi2GetString", vr[k], N_S)) return fmi2Error;
        value[k] = c->s[vr[k]];
    }
    return fmi2OK;
}

/* Per type of the setters: valid_T refuses a value after logging why (a Real must be finite,
 * an Enumeration one of its items),
 * changed_T tells whether it differs from the stored one, store_T stores it (Booleans as 0 or 1,
 * Strings as copies; 0 when out of memory). */
static int valid_r(Component *c, const char *fname, fmi2ValueReference vr, fmi2Real v) {
    if (isfinite(v)) return 1;
    log_error(c, "%s: %s %s = %g is not finite; the value was rejected", fname,
              CAUS_R[vr] == CAUS_INPUT ? "input" : "parameter", NAME_R[vr], v);
    return 0;
}
static int changed_r(const Component *c, fmi2ValueReference vr, fmi2Real v) { return c->r[vr] != v; }
static int store_r(Component *c, fmi2ValueReference vr, fmi2Real v) {
    c->r[vr] = v;
    return 1;
}

static int valid_i(Component *c, const char *fname, fmi2ValueReference vr, fmi2Integer v) {
    if (v >= MIN_INT[vr] && v <= MAX_INT[vr]) return 1;
    log_error(c, "%s: %s %s = %d is not one of its items (%s); the value was rejected", fname,
              CAUS_I[vr] == CAUS_INPUT ? "input" : "parameter", NAME_I[vr], v, ITEMS_INT[vr]);
    return 0;
}
static int changed_i(const Component *c, fmi2ValueReference vr, fmi2Integer v) { return c->i[vr] != v; }
static int store_i(Component *c, fmi2ValueReference vr, fmi2Integer v) {
    c->i[vr] = v;
    return 1;
}

static int valid_b(Component *c, const char *fname, fmi2ValueReference vr, fmi2Boolean v) {
    (void)c; (void)fname; (void)vr; (void)v;
    return 1;
}
static int changed_b(const Component *c, fmi2ValueReference vr, fmi2Boolean v) {
    return c->b[vr] != (v ? 1 : 0);
}
static int store_b(Component *c, fmi2ValueReference vr, fmi2Boolean v) {
    c->b[vr] = v ? 1 : 0;
    return 1;
}

static int valid_s(Component *c, const char *fname, fmi2ValueReference vr, fmi2String v) {
    (void)c; (void)fname; (void)vr; (void)v;
    return 1;
}
static int changed_s(const Component *c, fmi2ValueReference vr, fmi2String v) {
    return strcmp(c->s[vr] ? c->s[vr] : "", v ? v : "") != 0;
}
static int store_s(Component *c, fmi2ValueReference vr, fmi2String v) {
    char *copy = runtime_strdup(v);
    if (!copy) return 0;
    free(c->s[vr]);
    c->s[vr] = copy;
    return 1;
}

/* fmi2SetReal, fmi2SetInteger, fmi2SetBoolean, fmi2SetString: each variable must exist, be
 * settable in the current state (SETTABLE_* of its causality) and hold a valid value; a
 * parameter whose value changes makes model_setup run again before the next value is read */
#define SETTER(fname, ctype, T, count, names, causalities)                                \
    fmi2Status fname(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,     \
                     const ctype value[]) {                                             \
        Component *c = comp;                                                            \
        size_t k;                                                                       \
        CHECK_STATE(c, fname);                                                          \
        if (nvr && (!vr || !value)) return fmi2Error;                                   \
        for (k = 0; k < nvr; k++) {                                                     \
            int changed;                                                                \
            if (!check_vr(c, #fname, vr[k], count)) return fmi2Error;                   \
            if (!settable(c, #fname, names[vr[k]], causalities[vr[k]])) return fmi2Error; \
            if (!valid_##T(c, #fname, vr[k], value[k])) return fmi2Error;               \
            changed = changed_##T(c, vr[k], value[k]);                                  \
            if (!store_##T(c, vr[k], value[k])) return fmi2Error;                       \
            if (changed && causalities[vr[k]] == CAUS_PARAMETER) c->setup_dirty = 1;    \
        }                                                                               \
        c->outputs_dirty = 1;                                                           \
        return fmi2OK;                                                                  \
    }

SETTER(fmi2SetReal, fmi2Real, r, N_R, NAME_R, CAUS_R)
SETTER(fmi2SetInteger, fmi2Integer, i, N_I, NAME_I, CAUS_I)
SETTER(fmi2SetBoolean, fmi2Boolean, b, N_B, NAME_B, CAUS_B)
SETTER(fmi2SetString, fmi2String, s, N_S, NAME_S, CAUS_S)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vu[],
                                        size_t nu, const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[]) {
    Component *c = comp;
    (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    CHECK_STATE(c, fmi2GetDirectionalDerivative);
    return fmi2Error;
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Component *c = comp;
    size_t k;
    CHECK_STATE(c, fmi2SetRealInputDerivatives);
    if (nvr && (!vr || !order || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (!check_vr(c, "fmi2SetRealInputDerivatives", vr[k], N_R)) return fmi2Error;
        if (CAUS_R[vr[k]] != CAUS_INPUT) {
            log_error(c, "fmi2SetRealInputDerivatives: %s is not an input", NAME_R[vr[k]]);
            return fmi2Error;
        }
        if (!isfinite(value[k])) {
            log_error(c, "fmi2SetRealInputDerivatives: derivative of %s is not finite", NAME_R[vr[k]]);
            return fmi2Error;
        }
        if (order[k] == 1) {
            c->dr[vr[k]] = value[k];
            c->dr_set[vr[k]] = 1;
        } else if (order[k] < 1) {
            log_error(c, "fmi2SetRealInputDerivatives: order %d of %s is invalid", order[k], NAME_R[vr[k]]);
            return fmi2Error;
        } /* higher orders are accepted and ignored: the models use first derivatives only */
    }
    c->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Component *c = comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK_STATE(c, fmi2GetRealOutputDerivatives);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Component *c = comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_STATE(c, fmi2DoStep);
    if (!(h >= 0.0) || !isfinite(h)) {
        log_error(c, "fmi2DoStep: communication step size %g must be finite and >= 0", h);
        return fmi2Error;
    }
    if (fabs(t - c->time) > 1e-9 * (1.0 + fabs(t))) {
        log_error(c, "fmi2DoStep: communication point %.17g differs from the FMU time %.17g", t, c->time);
        return fmi2Error;
    }
    if (!ensure_outputs(c)) return fmi2Error; /* the step starts from consistent outputs */
    if (model_step(c, t, h) != 0) {
        c->state = ST_ERROR;
        return fmi2Error;
    }
    c->time = t + h;
    memset(c->dr_set, 0, sizeof c->dr_set);
    c->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Component *c = comp;
    CHECK_STATE(c, fmi2CancelStep);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Component *c = comp;
    (void)s;
    CHECK_STATE(c, fmi2GetStatus);
    if (!value) return fmi2Error;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Component *c = comp;
    CHECK_STATE(c, fmi2GetRealStatus);
    if (!value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    Component *c = comp;
    (void)s; (void)value;
    CHECK_STATE(c, fmi2GetIntegerStatus);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Component *c = comp;
    CHECK_STATE(c, fmi2GetBooleanStatus);
    if (!value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    Component *c = comp;
    (void)s; (void)value;
    CHECK_STATE(c, fmi2GetStringStatus);
    return fmi2Discard;
}
