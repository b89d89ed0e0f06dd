/* telecosim compiled master: the tables of a flattened orchestrator.plan.Plan and the functions
 * that run it (engine.c). Two programs link it: the engine library that the Python master
 * drives (orchestrator/engine/__init__.py) and the system FMU's model (system_model.c,
 * orchestrator.system_fmu), so both step a plan with the same code.
 *
 * ENGINE_API is the visibility of the functions: exported from the engine library (the
 * default), hidden inside the system FMU (compiled with -DENGINE_API=).
 */
#ifndef TELECOSIM_ENGINE_H
#define TELECOSIM_ENGINE_H

#include <stdint.h>

#include "fmi2FunctionTypes.h"

#ifndef ENGINE_API
#define ENGINE_API __attribute__((visibility("default")))
#endif

/* The codes shared with Python are named on both sides: orchestrator/engine/__init__.py mirrors
 * each enum below as an IntEnum (OpKind, Code, Function; tests/test_engine.py parses this file). */

/* EngineOp.kind */
enum EngineOpKind { OP_GET = 0, OP_SET = 1, OP_LOOP = 2 };

/* EngineError.function: the FMI function that failed */
enum EngineFunction { FN_GET_REAL = 0, FN_SET_REAL = 1, FN_DO_STEP = 2 };

enum EngineCode {
    ENGINE_OK = 0,        /* the run reached the requested point */
    ENGINE_FMU_ERROR = 1, /* an FMI call returned a status other than fmi2OK and fmi2Warning */
    ENGINE_NO_CONVERGENCE = 2, /* Newton reached max_iterations with the residual above tolerance */
    ENGINE_SINGULAR = 3,    /* a zero pivot in the loop Jacobian's LU factorisation */
    ENGINE_SIGNAL = 4,      /* a value read or about to be set failed fabs(v) <= bound */
    ENGINE_LATE = 5         /* a paced point started more than max_lateness after its deadline */
};

/* One FMU instance: its component handle and the three functions the loop calls. */
typedef struct {
    fmi2Component component;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
} EngineInstance;

/* One operation. Get/Set: instance, count values at offset in the vrs/slots tables.
 * Loop: the index of the loop in EnginePlan.loops (instance and count unused). */
typedef struct {
    int64_t kind, instance, count, offset;
} EngineOp;

/* One algebraic loop: its sub-ops (Get/Set only) and m tear variables, whose slots are at
 * unknowns .. unknowns+m-1 and computed .. computed+m-1 in the slots table. */
typedef struct {
    int64_t first_op, n_ops, m, unknowns, computed, max_iterations;
    double tolerance;
} EngineLoop;

/* A fast group (orchestrator/plan.py, "Multi-rate"): n substeps of step / n after each point;
 * its sub-point is ops[first_op .. first_op + n_ops - 1] (run before substeps 1 .. n-1), its
 * instances group_steps[first_step .. first_step + n_step - 1], stepped in that order. */
typedef struct {
    int64_t n, first_op, n_ops, first_step, n_step;
} EngineGroup;

typedef struct {
    int64_t n_instances, n_point, n_loops, n_do_step, n_record, n_slots, n_steps;
    const EngineInstance *instances;
    const EngineOp *ops; /* the point's ops are ops[0 .. n_point-1]; loop sub-ops follow */
    const EngineLoop *loops;
    const fmi2ValueReference *vrs;
    const int64_t *slots;    /* slots of Get/Set values, then of the loops' tear variables */
    const int64_t *do_step;  /* instance indices stepped after each point, in order */
    const int64_t *record;   /* slots copied into each record row */
    double start, step;
    double perturbation, stall_ratio; /* Newton settings: PERTURBATION, STALL_RATIO of plan.py */
    double bound;                     /* plan.divergence_bound: every Get/Set value within it */
    int64_t n_groups;                 /* plan.groups: 0 for a single-rate plan */
    const EngineGroup *groups;
    const int64_t *group_steps;       /* the instances of the groups, group after group */
} EnginePlan;

/* What stopped a run (code != ENGINE_OK), and the loop statistics. */
typedef struct {
    int64_t code, instance, loop, status, iterations;
    double time, residual;
    int64_t function; /* FN_GET_REAL, FN_SET_REAL or FN_DO_STEP */
    int64_t step;     /* the communication point k */
    int64_t op;       /* Get/Set failures: index of the op in EnginePlan.ops */
    int64_t position; /* ENGINE_SIGNAL: index of the value in the op; value: the value */
    double value;
    int64_t substep;  /* j in a fast group's substep (time is then t_kj), else -1 */
} EngineError;

typedef struct {
    int64_t newton_iterations, jacobians, max_iterations_per_point;
} EngineLoopStats;

/* Real-time pacing of engine_advance (engine_pace). Point k's deadline is t0 + k * step / speed
 * on CLOCK_MONOTONIC, t0 the start of the first paced point; its lateness is the wall time its
 * work starts at minus its deadline (>= 0). */
typedef struct {
    double speed;        /* simulated seconds per wall-clock second, > 0 */
    double max_lateness; /* s: a later point stops the run with ENGINE_LATE; INFINITY: no bound */
    double *lateness;    /* n_steps + 1 entries: point k's lateness, s (untouched: not reached) */
    uint8_t *overrun;    /* n_steps + 1 entries: 1 when point k's deadline had passed before the
                            engine came to wait for it (the previous point's work overran) */
} EnginePacing;

/* The run state of one plan (engine.c); all of it lives in this object: no globals. */
typedef struct Engine Engine;

/* A new run of plan: values (n_slots doubles, set to the initial values by the caller) is
 * updated in place; stats (n_loops entries) receives the loop statistics. NULL: no memory. */
ENGINE_API Engine *engine_new(const EnginePlan *plan, double *values, EngineLoopStats *stats);
ENGINE_API void engine_free(Engine *e);

/* Make every signal consistent at communication point k (t = start + k * step): the point's
 * Get, Set and loop operations. ENGINE_OK or the error code (details in engine_error): a
 * status other than fmi2OK/fmi2Warning, a value outside fabs(v) <= plan.bound (NaN and
 * infinities too), a loop that does not converge (orchestrator/plan.py, "Faults"). After an
 * error every call returns it again. */
ENGINE_API int64_t engine_point(Engine *e, int64_t k);

/* Step every instance of plan.do_step from communication point k by plan.step, in order, then
 * each fast group n substeps of step / n (its sub-point before substeps 1 .. n-1); a status
 * other than fmi2OK/fmi2Warning is ENGINE_FMU_ERROR, a sub-point fails as engine_point. */
ENGINE_API int64_t engine_step(Engine *e, int64_t k);

/* Compute communication points next .. until-1: each point (engine_point), its record row
 * (record[k * n_record + j]), then, unless it is the last point n_steps, every FMU's step
 * (engine_step). Returns ENGINE_OK or the error code; the number of completed rows is
 * engine_rows. Paced (engine_pace), each point first waits for its deadline, and a signal
 * during the wait returns ENGINE_OK early, with fewer rows. */
ENGINE_API int64_t engine_advance(Engine *e, int64_t until, double *record);
ENGINE_API int64_t engine_rows(const Engine *e);

/* Pace the following engine_advance calls to the wall clock (pacing is copied; its arrays must
 * live as long as the run): each point waits for its deadline (clock_nanosleep, TIMER_ABSTIME:
 * absolute deadlines, no drift), its lateness and overrun are recorded, and a lateness above
 * max_lateness stops the run with ENGINE_LATE at that point (error.value: the lateness). A
 * signal that interrupts the wait returns from engine_advance with ENGINE_OK before that point
 * (the caller sees it). Returns ENGINE_OK, or -1 for a speed that is not finite and > 0, a
 * max_lateness that is NaN or < 0, or a NULL array. The system FMU does not pace (its importer
 * owns time). */
ENGINE_API int64_t engine_pace(Engine *e, const EnginePacing *pacing);
ENGINE_API void engine_error(const Engine *e, EngineError *out);

#endif
