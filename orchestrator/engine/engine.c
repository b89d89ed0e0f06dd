/* telecosim compiled master: executes an orchestrator.plan.Plan in C.
 *
 * It follows the contract in orchestrator/plan.py to the letter, with the same operation
 * order and the same floating-point expressions as the Python reference master
 * (orchestrator/master.py), so both give bit-identical results (compile with
 * -ffp-contract=off: no fused multiply-add).
 *
 * Python (orchestrator/engine/__init__.py) instantiates the FMUs through fmpy, flattens the
 * plan into the tables of EnginePlan (engine.h), and calls engine_new once and engine_advance
 * in chunks (for a progress bar). The system FMU (system_model.c) calls engine_point and
 * engine_step, the two halves of engine_advance, one communication point at a time. All run
 * state lives in the Engine object: no globals. With engine_pace (telecosim run --realtime),
 * engine_advance waits for each point's deadline on the wall clock; the values computed are
 * the same.
 */
#define _POSIX_C_SOURCE 200809L /* clock_nanosleep, CLOCK_MONOTONIC */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>

#include "engine.h"

/* Per-loop solver state: the LU factors kept across points, and scratch vectors. */
typedef struct {
    int has_lu;
    double *lu;     /* m x m, row-major: L below the diagonal (unit), U on and above */
    int64_t *perm;  /* row permutation of the factorisation */
    double *x, *r, *r_new, *xp, *rp, *d, *jac;
} LoopState;

struct Engine {
    const EnginePlan *plan;
    double *values;       /* plan.n_slots signal values */
    double *buffer;       /* scratch for one Get/Set */
    LoopState *loops;
    EngineLoopStats *stats;
    int64_t next;         /* index of the next communication point to compute */
    int64_t point;        /* the communication point being computed (for errors) */
    int64_t substep;      /* the fast group's substep being computed, -1 at the point */
    EngineError error;
    int paced, pace_started; /* engine_pace was called; its first point has started */
    EnginePacing pacing;
    int64_t t0, k0;          /* CLOCK_MONOTONIC (ns) at which point k0, the first paced, started */
    int timer_slack;         /* the thread's timer slack (ns) before engine_pace, restored by engine_free */
};

/* ------------------------------------------------------------------ Get / Set */

/* a value of op at position k failed fabs(v) <= bound (NaN and infinities too): stop */
static int out_of_bound(Engine *e, const EngineOp *op, size_t k, double v, double t) {
    e->error.code = ENGINE_SIGNAL;
    e->error.instance = op->instance;
    e->error.function = op->kind == OP_GET ? FN_GET_REAL : FN_SET_REAL;
    e->error.op = op - e->plan->ops;
    e->error.position = (int64_t)k;
    e->error.value = v;
    e->error.step = e->point;
    e->error.substep = e->substep;
    e->error.time = t;
    return 0;
}

static int run_call(Engine *e, const EngineOp *op, double t) {
    const EnginePlan *p = e->plan;
    const EngineInstance *inst = &p->instances[op->instance];
    const fmi2ValueReference *vrs = p->vrs + op->offset;
    const int64_t *slots = p->slots + op->offset;
    size_t n = (size_t)op->count, k;
    fmi2Status status;
    if (op->kind == OP_GET) {
        status = inst->get_real(inst->component, vrs, n, e->buffer);
        if (status == fmi2OK || status == fmi2Warning) {
            for (k = 0; k < n; k++) {
                double v = e->buffer[k];
                if (!(fabs(v) <= p->bound)) return out_of_bound(e, op, k, v, t);
                e->values[slots[k]] = v;
            }
            return 1;
        }
    } else {
        for (k = 0; k < n; k++) {
            double v = e->values[slots[k]];
            if (!(fabs(v) <= p->bound)) return out_of_bound(e, op, k, v, t);
            e->buffer[k] = v;
        }
        status = inst->set_real(inst->component, vrs, n, e->buffer);
        if (status == fmi2OK || status == fmi2Warning) return 1;
    }
    e->error.code = ENGINE_FMU_ERROR;
    e->error.instance = op->instance;
    e->error.function = op->kind == OP_GET ? FN_GET_REAL : FN_SET_REAL;
    e->error.op = op - p->ops;
    e->error.status = status;
    e->error.step = e->point;
    e->error.substep = e->substep;
    e->error.time = t;
    return 0;
}

/* ------------------------------------------------------------------ loops */

/* max_j |r_j| / (1 + |x_j|), with Python's max(): the first value, replaced by a larger one */
static double residual_norm(const double *r, const double *x, int64_t m) {
    double nu = fabs(r[0]) / (1.0 + fabs(x[0]));
    int64_t j;
    for (j = 1; j < m; j++) {
        double q = fabs(r[j]) / (1.0 + fabs(x[j]));
        if (q > nu) nu = q;
    }
    return nu;
}

/* F(x): set the tear values, run the sub-ops, r_j = computed_j - x_j */
static int evaluate(Engine *e, const EngineLoop *loop, const double *x, double *r, double t) {
    const EnginePlan *p = e->plan;
    const int64_t *unknowns = p->slots + loop->unknowns, *computed = p->slots + loop->computed;
    int64_t j, k;
    for (j = 0; j < loop->m; j++) e->values[unknowns[j]] = x[j];
    for (k = 0; k < loop->n_ops; k++)
        if (!run_call(e, &p->ops[loop->first_op + k], t)) return 0;
    for (j = 0; j < loop->m; j++) r[j] = e->values[computed[j]] - x[j];
    return 1;
}

/* Doolittle LU with partial pivoting of s->jac into s->lu, s->perm; 0 when singular */
static int lu_factor(LoopState *s, int64_t m) {
    double *a = s->lu;
    int64_t i, k, c;
    memcpy(a, s->jac, (size_t)(m * m) * sizeof *a);
    for (i = 0; i < m; i++) s->perm[i] = i;
    for (k = 0; k < m - 1; k++) {
        int64_t p = k;
        for (i = k + 1; i < m; i++)
            if (fabs(a[i * m + k]) > fabs(a[p * m + k])) p = i;
        if (p != k) {
            int64_t tmp = s->perm[p];
            s->perm[p] = s->perm[k];
            s->perm[k] = tmp;
            for (c = 0; c < m; c++) {
                double v = a[p * m + c];
                a[p * m + c] = a[k * m + c];
                a[k * m + c] = v;
            }
        }
        if (a[k * m + k] == 0.0) return 0;
        for (i = k + 1; i < m; i++) {
            a[i * m + k] = a[i * m + k] / a[k * m + k];
            for (c = k + 1; c < m; c++) a[i * m + c] = a[i * m + c] - a[i * m + k] * a[k * m + c];
        }
    }
    for (k = 0; k < m; k++)
        if (a[k * m + k] == 0.0) return 0;
    return 1;
}

/* d = J^-1 r with the factors of lu_factor */
static void lu_solve(const LoopState *s, int64_t m, const double *r, double *y) {
    const double *a = s->lu;
    int64_t i, c;
    for (i = 0; i < m; i++) y[i] = r[s->perm[i]];
    for (i = 0; i < m; i++)
        for (c = 0; c < i; c++) y[i] = y[i] - a[i * m + c] * y[c];
    for (i = m - 1; i >= 0; i--) {
        for (c = i + 1; c < m; c++) y[i] = y[i] - a[i * m + c] * y[c];
        y[i] = y[i] / a[i * m + i];
    }
}

/* forward-difference Jacobian at (x, r), column by column, then its factorisation */
static int jacobian(Engine *e, int64_t index, double t) {
    const EngineLoop *loop = &e->plan->loops[index];
    LoopState *s = &e->loops[index];
    int64_t m = loop->m, i, j;
    for (j = 0; j < m; j++) {
        double dj;
        memcpy(s->xp, s->x, (size_t)m * sizeof *s->xp);
        s->xp[j] = s->x[j] + e->plan->perturbation * (1.0 + fabs(s->x[j]));
        dj = s->xp[j] - s->x[j];
        if (!evaluate(e, loop, s->xp, s->rp, t)) return 0;
        for (i = 0; i < m; i++) s->jac[i * m + j] = (s->rp[i] - s->r[i]) / dj;
    }
    if (!lu_factor(s, m)) {
        e->error.code = ENGINE_SINGULAR;
        e->error.loop = index;
        e->error.step = e->point;
        e->error.substep = e->substep;
        e->error.time = t;
        return 0;
    }
    s->has_lu = 1;
    e->stats[index].jacobians++;
    return 1;
}

static int solve_loop(Engine *e, int64_t index, double t) {
    const EngineLoop *loop = &e->plan->loops[index];
    LoopState *s = &e->loops[index];
    const int64_t *unknowns = e->plan->slots + loop->unknowns;
    int64_t m = loop->m, j, it = 0;
    int refresh = !s->has_lu, fresh = 0; /* fresh: a Jacobian was computed at this point */
    double nu;
    for (j = 0; j < m; j++) s->x[j] = e->values[unknowns[j]];
    if (!evaluate(e, loop, s->x, s->r, t)) return 0;
    nu = residual_norm(s->r, s->x, m);
    while (!(nu <= loop->tolerance)) {
        double nu_new, *swap;
        if (it == loop->max_iterations) {
            e->error.code = ENGINE_NO_CONVERGENCE;
            e->error.loop = index;
            e->error.step = e->point;
            e->error.substep = e->substep;
            e->error.time = t;
            e->error.residual = nu;
            e->error.iterations = it;
            return 0;
        }
        if (refresh) {
            if (!jacobian(e, index, t)) return 0;
            refresh = 0;
            fresh = 1;
        }
        lu_solve(s, m, s->r, s->d);
        for (j = 0; j < m; j++) s->x[j] = s->x[j] - s->d[j];
        if (!evaluate(e, loop, s->x, s->r_new, t)) return 0;
        nu_new = residual_norm(s->r_new, s->x, m);
        it++;
        /* stalled, or a Jacobian from an earlier point fell short: a new one next iteration */
        if (nu_new > e->plan->stall_ratio * nu || !fresh) refresh = 1;
        swap = s->r;
        s->r = s->r_new;
        s->r_new = swap;
        nu = nu_new;
    }
    e->stats[index].newton_iterations += it;
    if (it > e->stats[index].max_iterations_per_point) e->stats[index].max_iterations_per_point = it;
    return 1;
}

/* ------------------------------------------------------------------ life cycle */

ENGINE_API void engine_free(Engine *e) {
    int64_t k;
    if (!e) return;
    if (e->paced && e->timer_slack > 0) prctl(PR_SET_TIMERSLACK, (unsigned long)e->timer_slack, 0, 0, 0);
    if (e->loops)
        for (k = 0; k < e->plan->n_loops; k++) {
            LoopState *s = &e->loops[k];
            free(s->lu); free(s->perm); free(s->x); free(s->r); free(s->r_new);
            free(s->xp); free(s->rp); free(s->d); free(s->jac);
        }
    free(e->loops);
    free(e->buffer);
    free(e);
}

ENGINE_API Engine *engine_new(const EnginePlan *plan, double *values, EngineLoopStats *stats) {
    Engine *e = calloc(1, sizeof *e);
    int64_t k, longest = 1, total = plan->n_point; /* the ops table: point, sub-points, loops' */
    if (!e) return NULL;
    e->plan = plan;
    e->values = values;
    e->stats = stats;
    e->substep = -1;
    for (k = 0; k < plan->n_groups; k++) total += plan->groups[k].n_ops;
    for (k = 0; k < plan->n_loops; k++) total += plan->loops[k].n_ops;
    for (k = 0; k < total; k++)
        if (plan->ops[k].kind != OP_LOOP && plan->ops[k].count > longest) longest = plan->ops[k].count;
    e->buffer = malloc((size_t)longest * sizeof *e->buffer);
    e->loops = calloc((size_t)(plan->n_loops ? plan->n_loops : 1), sizeof *e->loops);
    if (!e->buffer || !e->loops) goto fail;
    for (k = 0; k < plan->n_loops; k++) {
        LoopState *s = &e->loops[k];
        size_t m = (size_t)plan->loops[k].m;
        s->lu = malloc(m * m * sizeof *s->lu);
        s->jac = malloc(m * m * sizeof *s->jac);
        s->perm = malloc(m * sizeof *s->perm);
        s->x = malloc(m * sizeof *s->x);
        s->r = malloc(m * sizeof *s->r);
        s->r_new = malloc(m * sizeof *s->r_new);
        s->xp = malloc(m * sizeof *s->xp);
        s->rp = malloc(m * sizeof *s->rp);
        s->d = malloc(m * sizeof *s->d);
        if (!s->lu || !s->jac || !s->perm || !s->x || !s->r || !s->r_new || !s->xp || !s->rp || !s->d)
            goto fail;
        memset(&stats[k], 0, sizeof stats[k]);
    }
    return e;
fail:
    engine_free(e);
    return NULL;
}

/* run ops[first .. first + count - 1] at time t (a point or a fast group's sub-point) */
static int run_ops(Engine *e, int64_t first, int64_t count, double t) {
    int64_t i;
    for (i = first; i < first + count; i++) {
        const EngineOp *op = &e->plan->ops[i];
        int ok = op->kind == OP_LOOP ? solve_loop(e, op->offset, t) : run_call(e, op, t);
        if (!ok) return 0;
    }
    return 1;
}

/* fmi2DoStep(t, h) of the instances list[0 .. count-1] of communication point k, in order */
static int do_steps(Engine *e, const int64_t *list, int64_t count, int64_t k, double t, double h) {
    int64_t i;
    for (i = 0; i < count; i++) {
        const EngineInstance *inst = &e->plan->instances[list[i]];
        fmi2Status status = inst->do_step(inst->component, t, h, fmi2True);
        if (status != fmi2OK && status != fmi2Warning) {
            e->error.code = ENGINE_FMU_ERROR;
            e->error.instance = list[i];
            e->error.function = FN_DO_STEP;
            e->error.status = status;
            e->error.step = k;
            e->error.substep = e->substep;
            e->error.time = t;
            return 0;
        }
    }
    return 1;
}

ENGINE_API int64_t engine_point(Engine *e, int64_t k) {
    const EnginePlan *p = e->plan;
    double t = p->start + (double)k * p->step;
    if (e->error.code != ENGINE_OK) return e->error.code;
    e->point = k;
    e->substep = -1;
    if (!run_ops(e, 0, p->n_point, t)) return e->error.code;
    return ENGINE_OK;
}

ENGINE_API int64_t engine_step(Engine *e, int64_t k) {
    const EnginePlan *p = e->plan;
    double t = p->start + (double)k * p->step;
    int64_t g, j;
    if (e->error.code != ENGINE_OK) return e->error.code;
    e->point = k;
    e->substep = -1;
    if (!do_steps(e, p->do_step, p->n_do_step, k, t, p->step)) return e->error.code;
    for (g = 0; g < p->n_groups; g++) { /* orchestrator/plan.py, "Multi-rate" */
        const EngineGroup *group = &p->groups[g];
        double h = p->step / (double)group->n;
        for (j = 0; j < group->n; j++) {
            double tj = t + (double)j * h;
            e->substep = j;
            if (j > 0 && !run_ops(e, group->first_op, group->n_ops, tj)) return e->error.code;
            if (!do_steps(e, p->group_steps + group->first_step, group->n_step, k, tj, h))
                return e->error.code;
        }
    }
    e->substep = -1;
    return ENGINE_OK;
}

/* ------------------------------------------------------------------ real-time pacing */

static int64_t monotonic_ns(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (int64_t)now.tv_sec * 1000000000 + now.tv_nsec;
}

ENGINE_API int64_t engine_pace(Engine *e, const EnginePacing *pacing) {
    if (!(pacing->speed > 0.0 && isfinite(pacing->speed)) || !(pacing->max_lateness >= 0.0) ||
        !pacing->lateness || !pacing->overrun)
        return -1;
    /* the kernel may defer a timer's wake-up by the thread's slack (50 us by default): 1 ns */
    if (!e->paced) e->timer_slack = prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0);
    prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
    e->pacing = *pacing;
    e->paced = 1;
    e->pace_started = 0;
    return ENGINE_OK;
}

/* Wait for point k's deadline t0 + (k - k0) step / speed and record its lateness and overrun:
 * 1 to compute the point, 0 when a signal interrupted the wait (point k not started), -1 when
 * the point is later than max_lateness (ENGINE_LATE). */
static int pace(Engine *e, int64_t k) {
    EnginePacing *p = &e->pacing;
    int64_t deadline, now = monotonic_ns();
    double offset, lateness;
    if (!e->pace_started) {
        e->t0 = now;
        e->k0 = k;
        e->pace_started = 1;
    }
    offset = (double)(k - e->k0) * e->plan->step / p->speed * 1e9; /* ns after t0 */
    deadline = offset < 4e18 ? e->t0 + (int64_t)offset : INT64_MAX;
    p->overrun[k] = now > deadline;
    if (now < deadline) {
        struct timespec at = {(time_t)(deadline / 1000000000), (long)(deadline % 1000000000)};
        if (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, NULL) == EINTR) return 0;
        now = monotonic_ns();
    }
    lateness = now > deadline ? (double)(now - deadline) * 1e-9 : 0.0;
    p->lateness[k] = lateness;
    if (lateness > p->max_lateness) {
        e->error.code = ENGINE_LATE;
        e->error.step = k;
        e->error.substep = -1;
        e->error.time = e->plan->start + (double)k * e->plan->step;
        e->error.value = lateness;
        return -1;
    }
    return 1;
}

ENGINE_API int64_t engine_advance(Engine *e, int64_t until, double *record) {
    const EnginePlan *p = e->plan;
    int64_t k, j;
    if (e->error.code != ENGINE_OK) return e->error.code;
    if (until > p->n_steps + 1) until = p->n_steps + 1;
    for (k = e->next; k < until; k++) {
        double *row = record + k * p->n_record;
        if (e->paced) {
            int go = pace(e, k);
            if (go < 0) return e->error.code;
            if (go == 0) return ENGINE_OK; /* a signal: the caller handles it, then goes on */
        }
        if (engine_point(e, k) != ENGINE_OK) return e->error.code;
        for (j = 0; j < p->n_record; j++) row[j] = e->values[p->record[j]];
        e->next = k + 1;
        if (k == p->n_steps) break;
        if (engine_step(e, k) != ENGINE_OK) return e->error.code;
    }
    return ENGINE_OK;
}

ENGINE_API int64_t engine_rows(const Engine *e) { return e->next; }

ENGINE_API void engine_error(const Engine *e, EngineError *out) { *out = e->error; }
