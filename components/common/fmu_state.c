/* telecosim: the FMU state of the runtime: a snapshot is a full deep copy of the component's
 * values, model data and buffers (fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate), and
 * its serialised form (fmi2SerializedFMUstateSize, fmi2SerializeFMUstate,
 * fmi2DeSerializeFMUstate). See runtime.h and runtime_internal.h. */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime_internal.h"

/* what an FMU state holds: the component but for its instance name, callbacks, logging
 * settings and resources path, which stay those of the instance it is restored into: its
 * StateValues (runtime_internal.h) and deep copies of its strings and buffers, serialised by
 * their contents. */
typedef struct {
    StateValues v;
    char *s[N_S + 1];
    DynBuf buf[MODEL_NBUF + 1];
} Snapshot;

static void snapshot_free(Snapshot *snap) {
    int k;
    if (!snap) return;
    for (k = 0; k < N_S; k++) free(snap->s[k]);
    for (k = 0; k < MODEL_NBUF; k++) free(snap->buf[k].data);
    free(snap);
}

static int copy_buf(DynBuf *dst, const DynBuf *src) {
    double *data = NULL;
    if (src->len) {
        data = malloc(src->len * sizeof *data);
        if (!data) return 0;
        memcpy(data, src->data, src->len * sizeof *data);
    }
    free(dst->data);
    dst->data = data;
    dst->len = dst->cap = src->len;
    return 1;
}

/* copy the values (everything but strings and buffers, which need deep copies) between a
 * component and the StateValues of a snapshot */
#define COPY_VALUES(dst, src)                       \
    do {                                            \
        (dst)->state = (src)->state;                \
        (dst)->time = (src)->time;                  \
        (dst)->start_time = (src)->start_time;      \
        memcpy((dst)->r, (src)->r, sizeof (dst)->r); \
        memcpy((dst)->i, (src)->i, sizeof (dst)->i); \
        memcpy((dst)->b, (src)->b, sizeof (dst)->b); \
        memcpy((dst)->dr, (src)->dr, sizeof (dst)->dr); \
        memcpy((dst)->dr_set, (src)->dr_set, sizeof (dst)->dr_set); \
        (dst)->outputs_dirty = (src)->outputs_dirty; \
        (dst)->setup_dirty = (src)->setup_dirty;    \
        (dst)->m = (src)->m;                        \
    } while (0)

static int snapshot_take(Component *c, Snapshot *snap) {
    int k;
    COPY_VALUES(&snap->v, c);
    for (k = 0; k < N_S; k++) {
        free(snap->s[k]);
        snap->s[k] = runtime_strdup(c->s[k]);
        if (!snap->s[k]) return 0;
    }
    for (k = 0; k < MODEL_NBUF; k++)
        if (!copy_buf(&snap->buf[k], &c->buf[k])) return 0;
    return 1;
}

static int snapshot_restore(Component *c, const Snapshot *snap) {
    int k;
    COPY_VALUES(c, &snap->v);
    for (k = 0; k < N_S; k++) {
        char *copy = runtime_strdup(snap->s[k]);
        if (!copy) return 0;
        free(c->s[k]);
        c->s[k] = copy;
    }
    for (k = 0; k < MODEL_NBUF; k++) {
        size_t keep = c->buf[k].cap;
        if (snap->buf[k].len > keep) {
            if (!copy_buf(&c->buf[k], &snap->buf[k])) return 0;
        } else {
            if (snap->buf[k].len)
                memcpy(c->buf[k].data, snap->buf[k].data, snap->buf[k].len * sizeof(double));
            c->buf[k].len = snap->buf[k].len;
        }
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Component *c = comp;
    Snapshot *snap;
    CHECK_STATE(c, fmi2GetFMUstate);
    if (!state) return fmi2Error;
    snap = *state ? (Snapshot *)*state : calloc(1, sizeof *snap);
    if (!snap || !snapshot_take(c, snap)) {
        log_error(c, "fmi2GetFMUstate: out of memory");
        if (!*state) snapshot_free(snap);
        return fmi2Error;
    }
    *state = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Component *c = comp;
    CHECK_STATE(c, fmi2SetFMUstate);
    if (!state) return fmi2Error;
    if (!snapshot_restore(c, state)) {
        log_error(c, "fmi2SetFMUstate: out of memory");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Component *c = comp;
    CHECK_STATE(c, fmi2FreeFMUstate);
    if (!state) return fmi2Error;
    snapshot_free(*state);
    *state = NULL;
    return fmi2OK;
}

/* serialised layout: magic, the GUID, the size of the values, the values' bytes, then per
 * string (len, bytes), per buffer (len, doubles): no pointer is written. The GUID and the
 * size reject the state of another FMU or another layout; every value a count or an index is
 * then checked (state_valid) before the state is accepted. */
static const char MAGIC[8] = "TCSIMST3";
#define HEADER_SIZE (sizeof MAGIC + sizeof MODEL_GUID + sizeof(size_t))

static size_t serialized_size(const Snapshot *snap) {
    size_t n = HEADER_SIZE + sizeof snap->v;
    int k;
    for (k = 0; k < N_S; k++) n += sizeof(size_t) + strlen(snap->s[k]) + 1;
    for (k = 0; k < MODEL_NBUF; k++) n += sizeof(size_t) + snap->buf[k].len * sizeof(double);
    return n;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Component *c = comp;
    CHECK_STATE(c, fmi2SerializedFMUstateSize);
    if (!state || !size) return fmi2Error;
    *size = serialized_size(state);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    Component *c = comp;
    const Snapshot *snap = state;
    char *p = bytes;
    size_t values = sizeof snap->v;
    int k;
    CHECK_STATE(c, fmi2SerializeFMUstate);
    if (!snap || !bytes) return fmi2Error;
    if (size < serialized_size(snap)) {
        log_error(c, "fmi2SerializeFMUstate: buffer of %zu bytes is too small", size);
        return fmi2Error;
    }
    memcpy(p, MAGIC, sizeof MAGIC); p += sizeof MAGIC;
    memcpy(p, MODEL_GUID, sizeof MODEL_GUID); p += sizeof MODEL_GUID;
    memcpy(p, &values, sizeof values); p += sizeof values;
    memcpy(p, &snap->v, sizeof snap->v); p += sizeof snap->v;
    for (k = 0; k < N_S; k++) {
        size_t n = strlen(snap->s[k]) + 1;
        memcpy(p, &n, sizeof n); p += sizeof n;
        memcpy(p, snap->s[k], n); p += n;
    }
    for (k = 0; k < MODEL_NBUF; k++) {
        size_t n = snap->buf[k].len;
        memcpy(p, &n, sizeof n); p += sizeof n;
        if (n) memcpy(p, snap->buf[k].data, n * sizeof(double));
        p += n * sizeof(double);
    }
    return fmi2OK;
}

/* read a length field at *p into *n; 0 when fewer than sizeof *n bytes are left */
static int read_length(const char **p, const char *end, size_t *n) {
    if ((size_t)(end - *p) < sizeof *n) return 0;
    memcpy(n, *p, sizeof *n);
    *p += sizeof *n;
    return 1;
}

int state_invalid(Component *c, const char *fmt, ...) {
    char message[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    log_error(c, "fmi2DeSerializeFMUstate: the state is refused: %s (not a state this %s "
              "serialised)", message, MODEL_IDENTIFIER_STRING);
    return 0;
}

#ifndef MODEL_NO_FMU_STATE
static const int CAUS_REAL[N_R + 1] = CAUSALITY_R;
static const int MIN_INT[N_I + 1] = MIN_I;
static const int MAX_INT[N_I + 1] = MAX_I;
static const char *NAME_REAL[N_R + 1] = NAMES_R;
static const char *NAME_INT[N_I + 1] = NAMES_I;

/* 1 when the deserialised snapshot is one this FMU can have made: the runtime's values as
 * its setters and state machine leave them, then the model's own (model_state_valid, on a
 * component holding the snapshot's values that logs through c); else 0 after logging */
static int state_valid(Component *c, const Snapshot *snap) {
    const StateValues *v = &snap->v;
    Component *view;
    int k, ok;
    if ((unsigned)v->state > ST_ERROR) return state_invalid(c, "run state %d", (int)v->state);
    if (!isfinite(v->time) || !isfinite(v->start_time))
        return state_invalid(c, "time %g or start time %g is not finite", v->time, v->start_time);
    if ((unsigned)v->outputs_dirty > 1 || (unsigned)v->setup_dirty > 1)
        return state_invalid(c, "a flag is neither 0 nor 1");
    for (k = 0; k < N_R; k++) {
        if ((CAUS_REAL[k] == CAUS_PARAMETER || CAUS_REAL[k] == CAUS_INPUT) && !isfinite(v->r[k]))
            return state_invalid(c, "%s = %g is not finite", NAME_REAL[k], v->r[k]);
        if ((unsigned)v->dr_set[k] > 1 || !isfinite(v->dr[k]))
            return state_invalid(c, "the derivative of %s is malformed", NAME_REAL[k]);
    }
    for (k = 0; k < N_I; k++)
        if (v->i[k] < MIN_INT[k] || v->i[k] > MAX_INT[k])
            return state_invalid(c, "%s = %d is not one of its values %d .. %d", NAME_INT[k],
                                 v->i[k], MIN_INT[k], MAX_INT[k]);
    for (k = 0; k < N_B; k++)
        if ((unsigned)v->b[k] > 1) return state_invalid(c, "a Boolean is neither 0 nor 1");
    if (v->setup_dirty) return 1; /* model_setup makes the model data again before any use */
    view = calloc(1, sizeof *view);
    if (!view) {
        log_error(c, "fmi2DeSerializeFMUstate: out of memory");
        return 0;
    }
    view->instance_name = c->instance_name; /* messages go to the instance's logger */
    view->cb = c->cb;
    view->logging_on = c->logging_on;
    view->categories = c->categories;
    view->resources = c->resources;
    COPY_VALUES(view, v);
    for (k = 0; k < N_S; k++) view->s[k] = snap->s[k];
    for (k = 0; k < MODEL_NBUF; k++) view->buf[k] = snap->buf[k];
    ok = model_state_valid(view);
    free(view); /* shallow: the strings and buffers are the snapshot's */
    return ok;
}
#else
static int state_valid(Component *c, const Snapshot *snap) {
    (void)snap;
    return state_invalid(c, "this FMU has no FMU state");
}
#endif

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    Component *c = comp;
    const char *p = bytes, *end = bytes + size;
    Snapshot *snap;
    size_t values;
    int k;
    CHECK_STATE(c, fmi2DeSerializeFMUstate);
    if (!bytes || !state) return fmi2Error;
    if (size < HEADER_SIZE || memcmp(p, MAGIC, sizeof MAGIC) != 0) {
        log_error(c, "fmi2DeSerializeFMUstate: the bytes are not a serialised telecosim state");
        return fmi2Error;
    }
    p += sizeof MAGIC;
    memcpy(&values, p + sizeof MODEL_GUID, sizeof values);
    if (memcmp(p, MODEL_GUID, sizeof MODEL_GUID) != 0 || values != sizeof snap->v) {
        log_error(c, "fmi2DeSerializeFMUstate: the state was serialised by another FMU or build "
                  "than this %s (GUID %s)", MODEL_IDENTIFIER_STRING, MODEL_GUID);
        return fmi2Error;
    }
    p += sizeof MODEL_GUID + sizeof values;
    if ((size_t)(end - p) < sizeof snap->v) goto truncated;
    snap = calloc(1, sizeof *snap);
    if (!snap) goto no_memory;
    memcpy(&snap->v, p, sizeof snap->v); p += sizeof snap->v;
    for (k = 0; k < N_S; k++) {
        size_t n;
        if (!read_length(&p, end, &n) || n == 0 || n > (size_t)(end - p) || p[n - 1] != 0) goto corrupt;
        snap->s[k] = runtime_strdup(p); p += n;
        if (!snap->s[k]) goto corrupt_no_memory;
    }
    for (k = 0; k < MODEL_NBUF; k++) {
        size_t n;
        if (!read_length(&p, end, &n) || n > (size_t)(end - p) / sizeof(double)) goto corrupt;
        snap->buf[k].data = n ? malloc(n * sizeof(double)) : NULL;
        if (n && !snap->buf[k].data) goto corrupt_no_memory;
        if (n) memcpy(snap->buf[k].data, p, n * sizeof(double));
        snap->buf[k].len = snap->buf[k].cap = n;
        p += n * sizeof(double);
    }
    if (p != end) goto corrupt;
    if (!state_valid(c, snap)) {
        snapshot_free(snap);
        return fmi2Error;
    }
    if (*state) snapshot_free(*state);
    *state = snap;
    return fmi2OK;
corrupt:
    snapshot_free(snap);
truncated:
    log_error(c, "fmi2DeSerializeFMUstate: the serialised state is truncated or corrupt");
    return fmi2Error;
corrupt_no_memory:
    snapshot_free(snap);
no_memory:
    log_error(c, "fmi2DeSerializeFMUstate: out of memory");
    return fmi2Error;
}
