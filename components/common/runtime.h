/* telecosim: the shared FMI 2.0 co-simulation runtime.
 *
 * The runtime owns the FMI state machine, argument checks, variable storage, logging and
 * the dynamic buffers (runtime.c), and the FMU-state save/restore/serialisation
 * (fmu_state.c); runtime_internal.h holds what those two share. A model supplies only its
 * equations through the three hooks declared at the end of this file.
 *
 * Each component folder holds model.h (its ModelData struct, or the header of a shared model
 * that defines it, and MODEL_NBUF) and model.c; vr.h (value references, start values, names)
 * is generated from its spec.toml.
 */
#ifndef TELECOSIM_RUNTIME_H
#define TELECOSIM_RUNTIME_H

#include <stddef.h>
#include "fmi2Functions.h"
#include "vr.h"

/* causality codes, in the order of orchestrator.spec.CAUSALITIES */
enum { CAUS_PARAMETER, CAUS_CALCULATED, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL };

/* A growable array of doubles that is part of the FMU state (saved, restored, serialised). */
typedef struct {
    double *data;
    size_t len, cap;
} DynBuf;

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } RunState;

#include "model.h" /* ModelData, MODEL_NBUF */

#ifndef MODEL_NBUF
#define MODEL_NBUF 0
#endif

typedef struct Component {
    char *instance_name;
    fmi2CallbackFunctions cb;
    int logging_on;
    unsigned categories; /* bit mask of LOG_* */
    RunState state;
    double time, start_time;
    double r[N_R + 1];
    int i[N_I + 1];
    int b[N_B + 1];
    char *s[N_S + 1];
    double dr[N_R + 1];     /* first derivatives of Real inputs (fmi2SetRealInputDerivatives) */
    int dr_set[N_R + 1];    /* 1 where the importer supplied the derivative for this step */
    int outputs_dirty;      /* outputs must be recomputed before the next get */
    int setup_dirty;        /* parameters changed: model_setup must run again */
    ModelData m;
    DynBuf buf[MODEL_NBUF + 1];
    char *resources;        /* file-system path of the FMU's resources folder, or NULL */
} Component;

/* accessors by variable name, e.g. R(k) is the Real variable k */
#define R(name) (c->r[VR_##name])
#define I(name) (c->i[VR_##name])
#define B(name) (c->b[VR_##name])
#define S(name) (c->s[VR_##name])
#define DER(name) (c->dr_set[VR_##name] ? c->dr[VR_##name] : 0.0)
#define HAS_DER(name) (c->dr_set[VR_##name])

enum { LOG_ERROR = 1, LOG_WARNING = 2, LOG_EVENTS = 4, LOG_ALL = 7 };

void log_error(Component *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void log_warning(Component *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void log_event(Component *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* parameter checks: each logs an error that names the parameter and returns 0 on failure */
int check_nonneg(Component *c, const char *name, double value);
int check_positive(Component *c, const char *name, double value);
int check_range(Component *c, const char *name, double value, double lo, double hi);

/* dynamic buffers */
int buf_push(Component *c, DynBuf *b, double value);
void buf_drop_front(DynBuf *b, size_t n);
void buf_clear(DynBuf *b);

/* ---- model hooks ---- */
/* Check parameters and set the initial state. Return 0 on success, nonzero after logging. */
int model_setup(Component *c);
/* Compute outputs (and calculated parameters) from state, parameters and current inputs.
 * 0 on success; nonzero after logging puts the instance into the error state (a model that
 * cannot fail there returns 0). */
int model_outputs(Component *c);
/* Advance the state from time t by h, the inputs being those set at t. 0 on success. */
int model_step(Component *c, double t, double h);
/* 1 when c (a deserialised FMU state, its parameters set up: fmu_state.c) holds model data
 * and buffers this model can have made from c's parameters: every count, index and length
 * its code reads, in range and consistent (e.g. a channel's lanes, an LtiEnv's sizes, the
 * table lengths); else 0 after state_invalid. The runtime has checked the runtime's own
 * values (items within their range, flags 0 or 1, parameters and inputs finite) before. */
int model_state_valid(Component *c);
/* for model_state_valid: log why the state is refused (printf format) and return 0 */
int state_invalid(Component *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Optional hooks, for a model that holds resources of its own beyond ModelData's values and
 * the DynBufs (the system FMU's nested FMUs): the runtime defines them as weak no-ops, which
 * a model's own definitions replace at link time. model_instantiate runs at the end of
 * fmi2Instantiate (c->resources is known; nonzero after logging: fmi2Instantiate returns
 * NULL), model_free in fmi2FreeInstance; fmi2Reset calls model_free, restores the start
 * values and calls model_instantiate again, as if the instance were new. model_free must
 * free whatever model_instantiate allocated, also after it failed part of the way. */
int model_instantiate(Component *c);
void model_free(Component *c);
/* Optional, as above: runs at the end of fmi2ExitInitializationMode, after model_setup, for a
 * model that must reach something outside before its first point (a network link connects to
 * its peer); nonzero after logging: fmi2ExitInitializationMode returns fmi2Error and the
 * instance is in the error state. */
int model_start(Component *c);
/* Optional, as above: runs first in fmi2Terminate, before the final outputs are computed, for a
 * model whose outputs need something outside (a DevicePort that never reached its device does
 * not reach for it to compute final values). */
void model_terminate(Component *c);

#endif
