/* telecosim: the model of the system FMU, a whole system config as one FMI 2.0 co-simulation
 * FMU (orchestrator.system_fmu writes it; docs/interop.md).
 *
 * It is built on the shared runtime of the components (components/common/runtime.c: the FMI
 * state machine, argument checks, the system's own variables from its generated vr.h, logging)
 * and steps its nested FMUs with the compiled master's own code (engine.c: engine_point and
 * engine_step), from the plan tables that the export wrote into resources/system.plan. So an
 * importer gets the results of `telecosim run`, the algebraic loops solved by the same Newton
 * iteration, bit for bit.
 *
 * The hooks:
 * - model_instantiate: read resources/system.plan (read_plan) and check every field of it
 *   (validate_plan: indices, value references against the system's own variables, offsets
 *   without overflow, loops that end; a bad plan is an error naming the file); make a temporary folder of this instance
 *   ($TMPDIR or /tmp, telecosim-system-XXXXXX); for each nested instance copy its shared
 *   library from resources/fmus/<folder>/binaries/linux64/ into it (each instance gets a
 *   library image of its own, as for an FMU that can be instantiated once per process),
 *   dlopen it (RTLD_LOCAL | RTLD_DEEPBIND: its own symbols before the system's fmi2 functions)
 *   and call its fmi2Instantiate with the URI of resources/fmus/<folder>/resources and the
 *   instance name "<system instance>.<instance>"; once all are loaded, the copies and the
 *   folder are removed (the libraries stay mapped), so nothing is left on disk even when an
 *   importer never frees the instance. Their log messages reach the importer through the
 *   system's logger, prefixed by the instance.
 * - model_setup (fmi2ExitInitializationMode, or a get in initialisation mode): initialise the
 *   nested FMUs as Plan.instantiate does (fmi2SetupExperiment at the system's start time,
 *   fmi2EnterInitializationMode, the config's values in order, then the system's parameters
 *   and inputs, fmi2ExitInitializationMode); after a parameter change in initialisation mode
 *   they are reset and initialised again.
 * - model_outputs: forward the system's inputs that changed, run the communication point
 *   (engine_point: every signal consistent, loops solved) and copy the outputs.
 * - model_step: the step must be a whole multiple n of the plan's step, within rounding
 *   (STEP_ROUNDING); the nested FMUs step n times (engine_step; between sub-steps the point is
 *   run again with the inputs held; a fast group of a multi-rate plan makes its own substeps
 *   inside each engine_step, plan.py); n = 0 (a master's rounding sliver) is no step.
 * - model_free: terminate, free and unload the nested FMUs.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "engine.h"
#include "runtime.h"

/* AddressSanitizer refuses RTLD_DEEPBIND (docs/ci.md, "Sanitizers"): a sanitised build does
 * without it (the nested libraries' own symbols are hidden or first in their local scope) */
#ifdef __SANITIZE_ADDRESS__
#define DEEPBIND 0
#else
#define DEEPBIND RTLD_DEEPBIND
#endif

#define PLAN_FILE "system.plan"
#define PLAN_MAGIC "telecosim-system-plan"
#define PLAN_VERSION 3 /* 3: the fast groups of a multi-rate plan */
#define STEP_ROUNDING 1e-9 /* a communication step this close to a multiple of the plan's is one */

/* one nested FMU instance */
typedef struct {
    char *name, *model, *guid, *folder;
    void *library;
    char *copy; /* the temporary copy of its shared library */
    fmi2Component component;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2CallbackFunctions callbacks; /* kept until fmi2FreeInstance; its environment: this */
    struct System *sys;
    int fatal; /* it returned fmi2Fatal: never called again, not even to free it (plan.py) */
} Nested;

/* a value set into a nested instance: the config's values, and the targets of a parameter */
typedef struct {
    int64_t instance;
    char type; /* R, I, B or S */
    fmi2ValueReference vr;
    double r;
    int i;
    char *s;
} Value;

/* a parameter of the system: its own value reference and the targets it sets */
typedef struct {
    char type;
    fmi2ValueReference vr;
    int64_t n_targets;
    Value *targets;
} Parameter;

typedef struct System {
    Component *c;
    char *dir; /* the temporary folder of this instance */
    int64_t n_instances, n_values, n_parameters, n_inputs, n_outputs;
    Nested *nested;
    Value *values;
    Parameter *parameters;
    Value *inputs;          /* target of each Real input (instance, vr); r: the value forwarded */
    fmi2ValueReference *input_vr, *output_vr;
    int64_t *output_slot;
    int *forwarded;         /* the input was forwarded since the nested FMUs were initialised */
    /* the plan's tables (engine.h) */
    EnginePlan plan;
    EngineInstance *instances;
    EngineOp *ops;
    EngineLoop *loops;
    fmi2ValueReference *vrs;
    char **vr_names; /* the variable of each vrs entry, for the fault messages */
    int64_t n_vrs, n_ops, n_table_slots;
    int64_t *slots, *do_step, *n_signals;
    EngineGroup *groups;   /* the fast groups (read_groups) */
    int64_t *group_steps, n_group_steps;
    char ***signals; /* the signals of each loop, for its messages */
    double *initial, *values_now;
    EngineLoopStats *stats;
    Engine *engine;
    int64_t k;       /* the current communication point */
    int initialised; /* the nested FMUs are initialised */
} System;

/* ------------------------------------------------------------------ the plan file */

typedef struct {
    char *text, *pos, *end; /* end: the text's NUL */
    Component *c;
} Reader;

static char *next_token(Reader *r) {
    char *start;
    while (*r->pos == ' ' || *r->pos == '\n' || *r->pos == '\t' || *r->pos == '\r') r->pos++;
    if (!*r->pos) return NULL;
    start = r->pos;
    while (*r->pos && *r->pos != ' ' && *r->pos != '\n' && *r->pos != '\t' && *r->pos != '\r') r->pos++;
    if (*r->pos) *r->pos++ = 0;
    return start;
}

static int bad_plan(Reader *r, const char *what) {
    log_error(r->c, "resources/" PLAN_FILE ": %s; export the system FMU again", what);
    return 0;
}

static int expect(Reader *r, const char *word) {
    char *t = next_token(r);
    char message[160];
    if (t && !strcmp(t, word)) return 1;
    snprintf(message, sizeof message, "expected '%s', found '%.40s'", word, t ? t : "the end");
    return bad_plan(r, message);
}

static int read_int(Reader *r, int64_t *out) {
    char *t = next_token(r), *end;
    if (!t) return bad_plan(r, "ends early");
    errno = 0;
    *out = strtoll(t, &end, 10);
    if (*end || errno) return bad_plan(r, "an integer is malformed");
    return 1;
}

static int read_count(Reader *r, const char *word, int64_t *out) {
    if (!expect(r, word) || !read_int(r, out)) return 0;
    /* each counted entry takes a token or more: a count beyond the tokens left is corrupt
     * (and allocates nothing) */
    if (*out < 0 || *out > (r->end - r->pos + 1) / 2) return bad_plan(r, "a count is out of range");
    return 1;
}

static int read_double(Reader *r, double *out) {
    char *t = next_token(r), *end;
    if (!t) return bad_plan(r, "ends early");
    *out = strtod(t, &end); /* the shortest round-trip text of the double: exact */
    if (*end) return bad_plan(r, "a number is malformed");
    return 1;
}

/* a percent-encoded string token (malloc'ed, decoded); "s:" before a string value */
static char *read_string(Reader *r, int value) {
    char *t = next_token(r), *out, *o;
    if (!t) {
        bad_plan(r, "ends early");
        return NULL;
    }
    if (value) {
        if (strncmp(t, "s:", 2) != 0) {
            bad_plan(r, "a string value is malformed");
            return NULL;
        }
        t += 2;
    }
    out = malloc(strlen(t) + 1);
    if (!out) return NULL;
    for (o = out; *t; t++) {
        if (t[0] == '%' && t[1] && t[2]) {
            char hex[3] = {t[1], t[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            t += 2;
        } else {
            *o++ = *t;
        }
    }
    *o = 0;
    return out;
}

static int read_value(Reader *r, Value *v) {
    char *type = next_token(r);
    int64_t instance, vr, i;
    if (!type || strlen(type) != 1 || !strchr("RIBS", type[0])) return bad_plan(r, "a value type is malformed");
    v->type = type[0];
    if (!read_int(r, &instance) || !read_int(r, &vr)) return 0;
    v->instance = instance;
    v->vr = (fmi2ValueReference)vr;
    if (v->type == 'R') return read_double(r, &v->r);
    if (v->type == 'S') return (v->s = read_string(r, 1)) != NULL;
    if (!read_int(r, &i)) return 0;
    v->i = (int)i;
    return 1;
}

#define ALLOC(ptr, n) (((ptr) = calloc((size_t)((n) ? (n) : 1), sizeof *(ptr))) != NULL)

static int read_array_int(Reader *r, const char *word, int64_t *n, int64_t **out) {
    int64_t k;
    if (!read_count(r, word, n) || !ALLOC(*out, *n)) return 0;
    for (k = 0; k < *n; k++)
        if (!read_int(r, &(*out)[k])) return 0;
    return 1;
}

/* a value reference: an unsigned 32-bit integer (checked against its FMU in validate_plan) */
static int read_vr(Reader *r, fmi2ValueReference *out) {
    int64_t vr;
    if (!read_int(r, &vr)) return 0;
    if (vr < 0 || vr > (int64_t)UINT32_MAX) return bad_plan(r, "a value reference is malformed");
    *out = (fmi2ValueReference)vr;
    return 1;
}

/* "groups N", then per group "n first_op n_ops steps COUNT instance..." (the fast groups of
 * orchestrator/plan.py, "Multi-rate"), as written; validate_plan checks them */
static int read_groups(System *s, Reader *r) {
    EnginePlan *p = &s->plan;
    int64_t k, j, total = 0;
    if (!read_count(r, "groups", &p->n_groups) || !ALLOC(s->groups, p->n_groups)) return 0;
    for (k = 0; k < p->n_groups; k++) {
        EngineGroup *g = &s->groups[k];
        if (!read_int(r, &g->n) || !read_int(r, &g->first_op) || !read_int(r, &g->n_ops) ||
            !read_count(r, "steps", &g->n_step))
            return 0;
        g->first_step = total;
        total += g->n_step; /* each count is bounded by the tokens left: no overflow */
        {
            int64_t *grown = realloc(s->group_steps, (size_t)(total ? total : 1) * sizeof *grown);
            if (!grown) return 0;
            s->group_steps = grown;
        }
        for (j = g->first_step; j < total; j++)
            if (!read_int(r, &s->group_steps[j])) return 0;
    }
    s->n_group_steps = total;
    p->groups = s->groups;
    p->group_steps = s->group_steps;
    return 1;
}

/* the tables, as written (orchestrator.system_fmu.plan_text); validate_plan checks them */
static int read_plan(System *s, Reader *r) {
    int64_t version, k, j;
    EnginePlan *p = &s->plan;
    if (!expect(r, PLAN_MAGIC) || !read_int(r, &version)) return 0;
    if (version != PLAN_VERSION) return bad_plan(r, "written by another version of telecosim");
    if (!expect(r, "start") || !read_double(r, &p->start) || !expect(r, "step") ||
        !read_double(r, &p->step) || !expect(r, "perturbation") || !read_double(r, &p->perturbation) ||
        !expect(r, "stall_ratio") || !read_double(r, &p->stall_ratio) ||
        !expect(r, "divergence_bound") || !read_double(r, &p->bound))
        return 0;
    if (!read_count(r, "instances", &s->n_instances) || !ALLOC(s->nested, s->n_instances)) return 0;
    for (k = 0; k < s->n_instances; k++) {
        Nested *m = &s->nested[k];
        if (!(m->name = read_string(r, 0)) || !(m->model = read_string(r, 0)) ||
            !(m->guid = read_string(r, 0)) || !(m->folder = read_string(r, 0)))
            return 0;
        m->sys = s;
    }
    if (!read_count(r, "values", &s->n_values) || !ALLOC(s->values, s->n_values)) return 0;
    for (k = 0; k < s->n_values; k++)
        if (!read_value(r, &s->values[k])) return 0;
    if (!read_count(r, "slots", &p->n_slots) || !ALLOC(s->initial, p->n_slots) ||
        !ALLOC(s->values_now, p->n_slots))
        return 0;
    for (k = 0; k < p->n_slots; k++)
        if (!read_double(r, &s->initial[k])) return 0;
    if (!read_count(r, "ops", &s->n_ops) || !expect(r, "point") || !read_int(r, &p->n_point) ||
        !ALLOC(s->ops, s->n_ops))
        return 0;
    for (k = 0; k < s->n_ops; k++) {
        EngineOp *op = &s->ops[k];
        if (!read_int(r, &op->kind) || !read_int(r, &op->instance) || !read_int(r, &op->count) ||
            !read_int(r, &op->offset))
            return 0;
    }
    if (!read_count(r, "loops", &p->n_loops) || !ALLOC(s->loops, p->n_loops) ||
        !ALLOC(s->signals, p->n_loops) || !ALLOC(s->n_signals, p->n_loops))
        return 0;
    for (k = 0; k < p->n_loops; k++) {
        EngineLoop *lp = &s->loops[k];
        if (!read_int(r, &lp->first_op) || !read_int(r, &lp->n_ops) || !read_int(r, &lp->m) ||
            !read_int(r, &lp->unknowns) || !read_int(r, &lp->computed) ||
            !read_int(r, &lp->max_iterations) || !read_double(r, &lp->tolerance) ||
            !read_count(r, "signals", &s->n_signals[k]) || !ALLOC(s->signals[k], s->n_signals[k]))
            return 0;
        for (j = 0; j < s->n_signals[k]; j++)
            if (!(s->signals[k][j] = read_string(r, 0))) return 0;
    }
    if (!read_count(r, "vrs", &s->n_vrs) || !ALLOC(s->vrs, s->n_vrs)) return 0;
    for (k = 0; k < s->n_vrs; k++)
        if (!read_vr(r, &s->vrs[k])) return 0;
    if (!read_count(r, "names", &k)) return 0;
    if (k != s->n_vrs) return bad_plan(r, "the names do not match the value references");
    if (!ALLOC(s->vr_names, s->n_vrs)) return 0;
    for (k = 0; k < s->n_vrs; k++)
        if (!(s->vr_names[k] = read_string(r, 0))) return 0;
    if (!read_array_int(r, "table_slots", &s->n_table_slots, &s->slots) ||
        !read_array_int(r, "do_step", &p->n_do_step, &s->do_step))
        return 0;
    if (!read_groups(s, r)) return 0;
    if (!read_count(r, "parameters", &s->n_parameters) || !ALLOC(s->parameters, s->n_parameters)) return 0;
    for (k = 0; k < s->n_parameters; k++) {
        Parameter *q = &s->parameters[k];
        char *type = next_token(r);
        if (!type || strlen(type) != 1 || !strchr("RIBS", type[0])) return bad_plan(r, "a parameter type is malformed");
        q->type = type[0];
        if (!read_vr(r, &q->vr) || !read_count(r, "targets", &q->n_targets) || !ALLOC(q->targets, q->n_targets))
            return 0;
        for (j = 0; j < q->n_targets; j++) {
            q->targets[j].type = q->type;
            if (!read_int(r, &q->targets[j].instance) || !read_vr(r, &q->targets[j].vr)) return 0;
        }
    }
    if (!read_count(r, "inputs", &s->n_inputs) || !ALLOC(s->inputs, s->n_inputs) ||
        !ALLOC(s->input_vr, s->n_inputs) || !ALLOC(s->forwarded, s->n_inputs))
        return 0;
    for (k = 0; k < s->n_inputs; k++) {
        s->inputs[k].type = 'R';
        if (!read_vr(r, &s->input_vr[k]) || !read_int(r, &s->inputs[k].instance) ||
            !read_vr(r, &s->inputs[k].vr))
            return 0;
    }
    if (!read_count(r, "outputs", &s->n_outputs) || !ALLOC(s->output_vr, s->n_outputs) ||
        !ALLOC(s->output_slot, s->n_outputs))
        return 0;
    for (k = 0; k < s->n_outputs; k++)
        if (!read_vr(r, &s->output_vr[k]) || !read_int(r, &s->output_slot[k])) return 0;
    if (!expect(r, "end")) return 0;
    p->n_instances = s->n_instances;
    p->n_record = 0;
    p->n_steps = 0; /* unused: the system FMU runs the point and the step itself */
    p->ops = s->ops;
    p->loops = s->loops;
    p->vrs = s->vrs;
    p->slots = s->slots;
    p->do_step = s->do_step;
    p->record = NULL;
    return 1;
}

/* ---- the checks of every field: nothing the engine or this model indexes is out of range,
 * no loop can run forever (the checks orchestrator.engine's Tables.check makes, and more) ---- */

static const int CAUSALITY_OF_R[N_R + 1] = CAUSALITY_R;
static const int CAUSALITY_OF_I[N_I + 1] = CAUSALITY_I;
static const int CAUSALITY_OF_B[N_B + 1] = CAUSALITY_B;
static const int CAUSALITY_OF_S[N_S + 1] = CAUSALITY_S;

/* 1 when vr is a variable of the system of type (R, I, B, S) and causality; else 0 */
static int own_variable(char type, fmi2ValueReference vr, int causality) {
    int64_t v = vr;
    switch (type) {
    case 'R': return v < N_R && CAUSALITY_OF_R[v] == causality;
    case 'I': return v < N_I && CAUSALITY_OF_I[v] == causality;
    case 'B': return v < N_B && CAUSALITY_OF_B[v] == causality;
    default: return v < N_S && CAUSALITY_OF_S[v] == causality;
    }
}

/* 0 <= first and first + n <= size, without overflow (n >= 0) */
static int within(int64_t first, int64_t n, int64_t size) {
    return first >= 0 && n >= 0 && first <= size && n <= size - first;
}

static int index_ok(int64_t index, int64_t size) { return index >= 0 && index < size; }

static int validate_plan(const System *s, Reader *r) {
    const EnginePlan *p = &s->plan;
    int64_t k, j, top, used;
    if (!isfinite(p->start)) return bad_plan(r, "the start time is not finite");
    if (!(p->step > 0.0) || !isfinite(p->step)) return bad_plan(r, "the step is not a finite positive number");
    if (!(p->bound > 0.0)) return bad_plan(r, "the divergence bound is not positive");
    if (!(p->perturbation > 0.0) || !isfinite(p->perturbation) || !(p->stall_ratio > 0.0) ||
        !isfinite(p->stall_ratio))
        return bad_plan(r, "the Newton settings are not finite positive numbers");
    for (k = 0; k < s->n_values; k++)
        if (!index_ok(s->values[k].instance, s->n_instances)) return bad_plan(r, "a value's instance is out of range");
    for (k = 0; k < s->n_table_slots; k++)
        if (!index_ok(s->slots[k], p->n_slots)) return bad_plan(r, "a slot index is out of range");
    for (k = 0; k < p->n_do_step; k++)
        if (!index_ok(s->do_step[k], s->n_instances)) return bad_plan(r, "a stepped instance is out of range");
    if (!within(0, p->n_point, s->n_ops)) return bad_plan(r, "the point is out of range");
    /* the ops table: the point's, then each group's sub-point (in order), then the loops' sub-ops */
    top = p->n_point;
    for (k = 0; k < p->n_groups; k++) {
        const EngineGroup *g = &s->groups[k];
        if (g->n < 1 || g->n > 100000000) return bad_plan(r, "a group's substeps are out of range");
        if (g->first_op != top || !within(g->first_op, g->n_ops, s->n_ops))
            return bad_plan(r, "a group's operations are out of range");
        top += g->n_ops;
        if (!within(g->first_step, g->n_step, s->n_group_steps))
            return bad_plan(r, "a group's instances are out of range");
        for (j = g->first_step; j < g->first_step + g->n_step; j++)
            if (!index_ok(s->group_steps[j], s->n_instances)) return bad_plan(r, "a group's instance is out of range");
    }
    used = top;
    for (k = 0; k < p->n_loops; k++) {
        if (!within(used, s->loops[k].n_ops, s->n_ops)) return bad_plan(r, "the operations do not add up");
        used += s->loops[k].n_ops;
    }
    if (used != s->n_ops) return bad_plan(r, "the operations do not add up");
    for (k = 0; k < s->n_ops; k++) {
        const EngineOp *op = &s->ops[k];
        if (op->kind == OP_LOOP) {
            if (k >= top) return bad_plan(r, "a loop's operation is itself a loop");
            if (!index_ok(op->offset, p->n_loops)) return bad_plan(r, "a loop index is out of range");
        } else if ((op->kind != OP_GET && op->kind != OP_SET) || !index_ok(op->instance, s->n_instances) ||
                   !within(op->offset, op->count, s->n_vrs) || !within(op->offset, op->count, s->n_table_slots)) {
            return bad_plan(r, "an operation is out of range");
        }
    }
    for (k = 0; k < p->n_loops; k++) {
        const EngineLoop *lp = &s->loops[k];
        if (lp->m < 1 || !within(lp->first_op, lp->n_ops, s->n_ops) || lp->first_op < top ||
            !within(lp->unknowns, lp->m, s->n_table_slots) || !within(lp->computed, lp->m, s->n_table_slots))
            return bad_plan(r, "a loop is out of range");
        if (lp->max_iterations < 0 || !(lp->tolerance >= 0.0) || !isfinite(lp->tolerance))
            return bad_plan(r, "a loop's max_iterations or tolerance is negative or not finite");
    }
    for (k = 0; k < s->n_parameters; k++) {
        const Parameter *q = &s->parameters[k];
        if (!own_variable(q->type, q->vr, CAUS_PARAMETER))
            return bad_plan(r, "a parameter's value reference is not a parameter of the system");
        for (j = 0; j < q->n_targets; j++)
            if (!index_ok(q->targets[j].instance, s->n_instances))
                return bad_plan(r, "a parameter's instance is out of range");
    }
    for (k = 0; k < s->n_inputs; k++)
        if (!own_variable('R', s->input_vr[k], CAUS_INPUT) || !index_ok(s->inputs[k].instance, s->n_instances))
            return bad_plan(r, "an input is not a Real input of the system, or its instance is out of range");
    for (k = 0; k < s->n_outputs; k++)
        if (!own_variable('R', s->output_vr[k], CAUS_OUTPUT) || !index_ok(s->output_slot[k], p->n_slots))
            return bad_plan(r, "an output is not a Real output of the system, or its slot is out of range");
    return 1;
}

static char *read_file(Component *c, const char *path) {
    FILE *f = fopen(path, "rb");
    char *text = NULL;
    long size;
    if (!f) {
        log_error(c, "cannot open %s: %s", path, strerror(errno));
        return NULL;
    }
    if (fseek(f, 0, SEEK_END) == 0 && (size = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0 &&
        (text = malloc((size_t)size + 1)) && fread(text, 1, (size_t)size, f) == (size_t)size) {
        text[size] = 0;
    } else {
        log_error(c, "cannot read %s", path);
        free(text);
        text = NULL;
    }
    fclose(f);
    return text;
}

/* ------------------------------------------------------------------ nested FMUs */

static void nested_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                          fmi2String category, fmi2String message, ...) {
    Nested *m = env;
    char text[1024];
    va_list ap;
    (void)instance; (void)category;
    if (!m || !message) return;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    if (status >= fmi2Error) log_error(m->sys->c, "%s: %s", m->name, text);
    else if (status == fmi2Warning || status == fmi2Discard) log_warning(m->sys->c, "%s: %s", m->name, text);
    else log_event(m->sys->c, "%s: %s", m->name, text);
}

static char *join(const char *a, const char *b, const char *c, const char *d) {
    size_t n = strlen(a) + strlen(b) + strlen(c) + strlen(d) + 1;
    char *out = malloc(n);
    if (out) snprintf(out, n, "%s%s%s%s", a, b, c, d);
    return out;
}

/* file:// URI of a path, every byte but the unreserved ones and '/' percent-encoded */
static char *file_uri(const char *path) {
    static const char *hex = "0123456789ABCDEF";
    char *out = malloc(strlen(path) * 3 + 8), *o;
    const unsigned char *p;
    if (!out) return NULL;
    o = out + sprintf(out, "file://");
    for (p = (const unsigned char *)path; *p; p++) {
        if ((*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') ||
            strchr("-._~/", *p)) {
            *o++ = (char)*p;
        } else {
            *o++ = '%';
            *o++ = hex[*p >> 4];
            *o++ = hex[*p & 15];
        }
    }
    *o = 0;
    return out;
}

static int copy_file(Component *c, const char *from, const char *to) {
    FILE *in = fopen(from, "rb"), *out = NULL;
    char buffer[65536];
    size_t n;
    int ok = in != NULL;
    if (!in) log_error(c, "cannot open the nested FMU's library %s: %s", from, strerror(errno));
    if (ok && !(out = fopen(to, "wb"))) {
        log_error(c, "cannot write %s: %s", to, strerror(errno));
        ok = 0;
    }
    while (ok && (n = fread(buffer, 1, sizeof buffer, in)) > 0)
        if (fwrite(buffer, 1, n, out) != n) {
            log_error(c, "cannot write %s: %s", to, strerror(errno));
            ok = 0;
        }
    if (in) fclose(in);
    if (out && fclose(out) != 0) ok = 0;
    return ok;
}

/* m->field = the library's function symbol, else log and goto done */
#define SYMBOL(m, field, symbol)                                                      \
    do {                                                                              \
        *(void **)(&(m)->field) = dlsym((m)->library, symbol);                        \
        if (!(m)->field) {                                                            \
            log_error(c, "%s: the library of %s has no %s", (m)->name, (m)->model, symbol); \
            goto done;                                                                \
        }                                                                             \
    } while (0)

static int load_nested(Component *c, System *s, int64_t k) {
    Nested *m = &s->nested[k];
    char index[32], *library = NULL, *resources = NULL, *uri = NULL, *name = NULL;
    int ok = 0;
    snprintf(index, sizeof index, "/%lld-", (long long)k);
    library = join(c->resources, "/fmus/", m->folder, "/binaries/linux64/");
    if (library) {
        char *full = join(library, m->model, ".so", "");
        free(library);
        library = full;
    }
    m->copy = join(s->dir, index, m->model, ".so");
    resources = join(c->resources, "/fmus/", m->folder, "/resources");
    name = join(c->instance_name, ".", m->name, "");
    if (!library || !m->copy || !resources || !name || !(uri = file_uri(resources))) {
        log_error(c, "out of memory loading %s", m->name);
        goto done;
    }
    if (!copy_file(c, library, m->copy)) goto done;
    m->library = dlopen(m->copy, RTLD_NOW | RTLD_LOCAL | DEEPBIND);
    if (!m->library) {
        log_error(c, "%s: cannot load %s: %s", m->name, library, dlerror());
        goto done;
    }
    SYMBOL(m, instantiate, "fmi2Instantiate");
    SYMBOL(m, free_instance, "fmi2FreeInstance");
    SYMBOL(m, setup_experiment, "fmi2SetupExperiment");
    SYMBOL(m, enter_init, "fmi2EnterInitializationMode");
    SYMBOL(m, exit_init, "fmi2ExitInitializationMode");
    SYMBOL(m, terminate, "fmi2Terminate");
    SYMBOL(m, reset, "fmi2Reset");
    SYMBOL(m, set_real, "fmi2SetReal");
    SYMBOL(m, set_integer, "fmi2SetInteger");
    SYMBOL(m, set_boolean, "fmi2SetBoolean");
    SYMBOL(m, set_string, "fmi2SetString");
    SYMBOL(m, get_real, "fmi2GetReal");
    SYMBOL(m, do_step, "fmi2DoStep");
    { /* (the FMI header declares the fields const) */
        const fmi2CallbackFunctions functions = {nested_logger, calloc, free, NULL, m};
        memcpy(&m->callbacks, &functions, sizeof functions);
    }
    /* loggingOn: every message comes to the system's logger, which filters by its categories */
    m->component = m->instantiate(name, fmi2CoSimulation, m->guid, uri, &m->callbacks, fmi2False, fmi2True);
    if (!m->component) {
        log_error(c, "%s: fmi2Instantiate of %s failed", m->name, m->model);
        goto done;
    }
    s->instances[k].component = m->component;
    s->instances[k].get_real = m->get_real;
    s->instances[k].set_real = m->set_real;
    s->instances[k].do_step = m->do_step;
    ok = 1;
done:
    free(library);
    free(resources);
    free(uri);
    free(name);
    return ok;
}

static fmi2Status set_value(Nested *m, const Value *v, const double *r, const int *i, const fmi2String *str) {
    switch (v->type) {
    case 'R': return m->set_real(m->component, &v->vr, 1, r);
    case 'I': return m->set_integer(m->component, &v->vr, 1, i);
    case 'B': return m->set_boolean(m->component, &v->vr, 1, i);
    default: return m->set_string(m->component, &v->vr, 1, str);
    }
}

static const char *status_name(fmi2Status status) {
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal",
                                  "fmi2Pending"};
    return (int)status >= 0 && (int)status < 6 ? names[status] : "an illegal status";
}

/* any status but fmi2OK and fmi2Warning fails (orchestrator/plan.py, "Faults") */
static int check(Component *c, Nested *m, fmi2Status status, const char *function) {
    if (status == fmi2OK || status == fmi2Warning) return 1;
    if (status == fmi2Fatal) m->fatal = 1;
    log_error(c, "instance '%s': %s returned %s", m->name, function, status_name(status));
    return 0;
}

/* ------------------------------------------------------------------ hooks */

/* unlink the libraries' copies (a loaded library stays mapped) and the temporary folder */
static void remove_copies(System *s) {
    int64_t k;
    for (k = 0; s->nested && k < s->n_instances; k++)
        if (s->nested[k].copy) {
            unlink(s->nested[k].copy);
            free(s->nested[k].copy);
            s->nested[k].copy = NULL;
        }
    if (s->dir) {
        rmdir(s->dir);
        free(s->dir);
        s->dir = NULL;
    }
}

static void free_system(System *s) {
    int64_t k, j;
    if (!s) return;
    engine_free(s->engine);
    if (s->nested)
        for (k = 0; k < s->n_instances; k++) {
            Nested *m = &s->nested[k];
            if (m->component && !m->fatal) {
                if (s->initialised) m->terminate(m->component);
                m->free_instance(m->component);
            }
            if (m->library) dlclose(m->library);
            free(m->name); free(m->model); free(m->guid); free(m->folder);
        }
    remove_copies(s); /* (after a failed fmi2Instantiate) */
    if (s->vr_names)
        for (k = 0; k < s->n_vrs; k++) free(s->vr_names[k]);
    free(s->vr_names);
    if (s->values)
        for (k = 0; k < s->n_values; k++) free(s->values[k].s);
    if (s->parameters)
        for (k = 0; k < s->n_parameters; k++) free(s->parameters[k].targets);
    if (s->signals)
        for (k = 0; k < s->plan.n_loops; k++) {
            if (s->signals[k])
                for (j = 0; j < s->n_signals[k]; j++) free(s->signals[k][j]);
            free(s->signals[k]);
        }
    free(s->nested); free(s->values); free(s->parameters); free(s->inputs);
    free(s->input_vr); free(s->output_vr); free(s->output_slot); free(s->forwarded);
    free(s->instances); free(s->ops); free(s->loops); free(s->vrs); free(s->slots);
    free(s->do_step); free(s->groups); free(s->group_steps); free(s->n_signals); free(s->signals); free(s->initial); free(s->values_now);
    free(s->stats);
    free(s);
}

void model_free(Component *c) {
    free_system(c->m.sys);
    c->m.sys = NULL;
}

int model_instantiate(Component *c) {
    System *s;
    Reader reader;
    char *path, *text;
    const char *tmp = getenv("TMPDIR");
    int64_t k;
    if (!c->resources) {
        log_error(c, "fmi2Instantiate: the system FMU needs its resources folder (a file:// "
                  "fmuResourceLocation): its nested FMUs and its plan are there");
        return 1;
    }
    if (!(s = c->m.sys = calloc(1, sizeof *s))) return 1;
    s->c = c;
    path = join(c->resources, "/", PLAN_FILE, "");
    text = path ? read_file(c, path) : NULL;
    free(path);
    if (!text) return 1;
    reader.text = reader.pos = text;
    reader.end = text + strlen(text);
    reader.c = c;
    k = read_plan(s, &reader) && validate_plan(s, &reader);
    free(text);
    if (!k) return 1;
    if (!ALLOC(s->instances, s->n_instances) || !ALLOC(s->stats, s->plan.n_loops)) return 1;
    s->plan.instances = s->instances;
    s->dir = join(tmp && *tmp ? tmp : "/tmp", "/telecosim-system-XXXXXX", "", "");
    if (!s->dir || !mkdtemp(s->dir)) {
        log_error(c, "cannot make a temporary folder for the nested FMUs: %s", strerror(errno));
        free(s->dir);
        s->dir = NULL;
        return 1;
    }
    for (k = 0; k < s->n_instances; k++)
        if (!load_nested(c, s, k)) return 1;
    remove_copies(s); /* loaded: nothing stays on disk, even if fmi2FreeInstance never comes */
    return 0;
}

/* forward the system's inputs whose value changed (all of them when force) */
static int forward_inputs(Component *c, System *s, int force) {
    int64_t k;
    for (k = 0; k < s->n_inputs; k++) {
        Value *target = &s->inputs[k];
        double value = c->r[s->input_vr[k]];
        Nested *m = &s->nested[target->instance];
        if (!force && s->forwarded[k] && value == target->r) continue;
        if (!check(c, m, m->set_real(m->component, &target->vr, 1, &value), "fmi2SetReal")) return 0;
        target->r = value;
        s->forwarded[k] = 1;
    }
    return 1;
}

int model_setup(Component *c) {
    System *s = c->m.sys;
    int64_t k, j;
    if (s->initialised) { /* a parameter changed in initialisation mode: start again */
        engine_free(s->engine);
        s->engine = NULL;
        for (k = 0; k < s->n_instances; k++)
            if (!check(c, &s->nested[k], s->nested[k].reset(s->nested[k].component), "fmi2Reset")) return 1;
        s->initialised = 0;
    }
    for (k = 0; k < s->n_instances; k++) {
        Nested *m = &s->nested[k];
        if (!check(c, m, m->setup_experiment(m->component, fmi2False, 0.0, c->start_time, fmi2False, 0.0),
                   "fmi2SetupExperiment") ||
            !check(c, m, m->enter_init(m->component), "fmi2EnterInitializationMode"))
            return 1;
    }
    s->initialised = 1;
    for (k = 0; k < s->n_values; k++) { /* the config's values, in order (Plan.instantiate) */
        const Value *v = &s->values[k];
        fmi2String str = v->s;
        if (!check(c, &s->nested[v->instance], set_value(&s->nested[v->instance], v, &v->r, &v->i, &str),
                   "setting a value of the config"))
            return 1;
    }
    for (k = 0; k < s->n_parameters; k++) { /* the system's parameters, as the importer set them */
        const Parameter *q = &s->parameters[k];
        double real = q->type == 'R' ? c->r[q->vr] : 0.0;
        int integer = q->type == 'I' ? c->i[q->vr] : q->type == 'B' ? c->b[q->vr] : 0;
        fmi2String str = q->type == 'S' ? c->s[q->vr] : NULL;
        for (j = 0; j < q->n_targets; j++) {
            const Value *t = &q->targets[j];
            if (!check(c, &s->nested[t->instance], set_value(&s->nested[t->instance], t, &real, &integer, &str),
                       "setting a parameter of the system"))
                return 1;
        }
    }
    if (!forward_inputs(c, s, 1)) return 1;
    for (k = 0; k < s->n_instances; k++)
        if (!check(c, &s->nested[k], s->nested[k].exit_init(s->nested[k].component),
                   "fmi2ExitInitializationMode"))
            return 1;
    memcpy(s->values_now, s->initial, (size_t)s->plan.n_slots * sizeof *s->values_now);
    s->plan.start = c->start_time; /* t_k = start + k * step, the importer's start time */
    s->engine = engine_new(&s->plan, s->values_now, s->stats);
    if (!s->engine) {
        log_error(c, "out of memory starting the system's master");
        return 1;
    }
    s->k = 0;
    return 0;
}

/* the variables of the failed Get/Set op, "(a, b)" (empty for fmi2DoStep) */
static void op_variables(const System *s, const EngineError *e, char *out, size_t size) {
    const EngineOp *op = &s->ops[e->op];
    size_t used = 0;
    int64_t j;
    out[0] = 0;
    if (e->function == FN_DO_STEP || size < 4) return;
    used += (size_t)snprintf(out, size, " (");
    for (j = 0; j < op->count && used + 3 < size; j++)
        used += (size_t)snprintf(out + used, size - used, "%s%s", j ? ", " : "",
                                 s->vr_names[op->offset + j]);
    if (used + 1 < size) snprintf(out + used, size - used, ")");
}

/* log what stopped the master, in the words of orchestrator.plan's FMUError, SignalError and
 * LoopError (the nested FMU's own messages came through the logger) */
static int engine_failed(Component *c, System *s) {
    static const char *functions[] = {[FN_GET_REAL] = "fmi2GetReal", [FN_SET_REAL] = "fmi2SetReal",
                                      [FN_DO_STEP] = "fmi2DoStep"};
    EngineError e;
    char at[96]; /* "at step K (t = T s)", ", substep J" in a fast group's substep (plan.py) */
    engine_error(s->engine, &e);
    if (e.substep >= 0)
        snprintf(at, sizeof at, "at step %lld, substep %lld (t = %.6g s)", (long long)e.step,
                 (long long)e.substep, e.time);
    else
        snprintf(at, sizeof at, "at step %lld (t = %.6g s)", (long long)e.step, e.time);
    if (e.code == ENGINE_FMU_ERROR) {
        char variables[512];
        op_variables(s, &e, variables, sizeof variables);
        if (e.status == fmi2Fatal) s->nested[e.instance].fatal = 1;
        log_error(c, "instance '%s': %s returned %s%s %s", s->nested[e.instance].name,
                  functions[e.function], status_name((fmi2Status)e.status), variables, at);
    } else if (e.code == ENGINE_SIGNAL) {
        const EngineOp *op = &s->ops[e.op];
        const char *instance = s->nested[e.instance].name, *variable = s->vr_names[op->offset + e.position];
        int output = e.function == FN_GET_REAL;
        if (isfinite(e.value))
            log_error(c, "%s %s.%s = %.17g %s: |%s| exceeds simulation.divergence_bound = %g: the "
                      "loop diverges", output ? "output" : "input", instance, variable, e.value, at,
                      variable, s->plan.bound);
        else if (output)
            log_error(c, "output %s.%s = %g %s: a non-finite value reached a port (the FMU '%s' "
                      "produced it)", instance, variable, e.value, at, instance);
        else
            log_error(c, "input %s.%s = %g %s: a non-finite value was to be set", instance, variable,
                      e.value, at);
    } else {
        char signals[512] = "";
        size_t used = 0;
        int64_t j;
        for (j = 0; j < s->n_signals[e.loop] && used + 2 < sizeof signals; j++)
            used += (size_t)snprintf(signals + used, sizeof signals - used, "%s%s", j ? ", " : "",
                                     s->signals[e.loop][j]);
        if (e.code == ENGINE_SINGULAR)
            log_error(c, "singular loop Jacobian for the algebraic loop through %s at t = %.6g s", signals, e.time);
        else
            log_error(c, "the algebraic loop through %s did not converge at t = %.6g s: residual %.3g > "
                      "tolerance %.3g after %lld Newton iterations", signals, e.time, e.residual,
                      s->loops[e.loop].tolerance, (long long)e.iterations);
    }
    return 1;
}

int model_outputs(Component *c) {
    System *s = c->m.sys;
    int64_t k;
    if (!forward_inputs(c, s, 0)) return 1;
    if (engine_point(s->engine, s->k) != ENGINE_OK) return engine_failed(c, s);
    for (k = 0; k < s->n_outputs; k++) c->r[s->output_vr[k]] = s->values_now[s->output_slot[k]];
    return 0;
}

int model_step(Component *c, double t, double h) {
    System *s = c->m.sys;
    double n = floor(h / s->plan.step + 0.5);
    int64_t j, steps = (int64_t)n;
    (void)t;
    /* within rounding of a whole multiple n >= 0 of the step (relative to the larger of the
     * two, so a master's last sliver of 1e-13 s, n = 0, is no step: the point stays) */
    if (!(n >= 0.0) || fabs(n * s->plan.step - h) > STEP_ROUNDING * fmax(h, s->plan.step)) {
        log_error(c, "fmi2DoStep: the communication step %.17g s is not a whole multiple of the "
                  "system's step %.17g s (the plan runs at that step: use it, or a multiple of it)",
                  h, s->plan.step);
        return 1;
    }
    for (j = 0; j < steps; j++) { /* the point at s->k is consistent (the runtime ran it) */
        if (j > 0 && engine_point(s->engine, s->k) != ENGINE_OK) return engine_failed(c, s);
        if (engine_step(s->engine, s->k) != ENGINE_OK) return engine_failed(c, s);
        s->k++;
    }
    return 0;
}
