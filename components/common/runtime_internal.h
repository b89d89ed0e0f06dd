/* telecosim: what the runtime's own files (runtime.c, fmu_state.c) share and the models do not
 * use: the table of the states in which each FMI 2.0 function is accepted, the check every
 * entry point makes, and string copies.
 *
 * The runtime's states are those of the FMI 2.0 co-simulation state machine: ST_INSTANTIATED
 * is "instantiated", ST_INIT "initializationMode", ST_STEP "stepComplete", ST_TERMINATED
 * "terminated", ST_ERROR "error". fmi2DoStep is synchronous and either completes or fails
 * into the error state, so "stepInProgress", "stepFailed" and "stepCanceled" are never
 * entered. fmi2GetTypesPlatform, fmi2GetVersion and fmi2Instantiate take no instance and so
 * have no row. */
#ifndef TELECOSIM_RUNTIME_INTERNAL_H
#define TELECOSIM_RUNTIME_INTERNAL_H

#include "runtime.h"

/* one bit per state (RunState keeps the values 0..4: it is part of the serialised FMU state) */
#define IN_INSTANTIATED (1u << ST_INSTANTIATED)
#define IN_INIT (1u << ST_INIT)
#define IN_STEP (1u << ST_STEP)
#define IN_TERMINATED (1u << ST_TERMINATED)
#define IN_ERROR (1u << ST_ERROR)
#define IN_ANY (IN_INSTANTIATED | IN_INIT | IN_STEP | IN_TERMINATED | IN_ERROR)
#define IN_NONE 0u /* a function this FMU does not provide */

/* nonzero when the instance is in one of the states of mask */
#define IN_STATE(c, mask) ((mask) & (1u << (c)->state))

/* ---- the states in which each function is accepted ----
 * Every row is the standard's, except where marked "wider": there the runtime also accepts
 * calls the standard leaves undefined, each for the reason given (an importer should not
 * rely on them with other FMUs). */
#define MASK_fmi2SetDebugLogging IN_ANY
#define MASK_fmi2FreeInstance IN_ANY
#define MASK_fmi2SetupExperiment IN_INSTANTIATED
#define MASK_fmi2EnterInitializationMode IN_INSTANTIATED
#define MASK_fmi2ExitInitializationMode IN_INIT
/* wider (the standard: stepComplete): an importer may terminate every instance when it
 * cleans up, whatever state a failure left it in; the final values stay readable */
#define MASK_fmi2Terminate IN_ANY
#define MASK_fmi2Reset IN_ANY
/* wider (the standard: not in instantiated): the start values can be read before
 * initialisation; in the error state the values are for debugging only */
#define MASK_fmi2GetReal IN_ANY
#define MASK_fmi2GetInteger IN_ANY
#define MASK_fmi2GetBoolean IN_ANY
#define MASK_fmi2GetString IN_ANY
/* the setters: each variable is then checked against SETTABLE_* of its causality; terminated
 * is in the row only so that the refusal there names the variable (no causality is settable
 * in terminated, as in the standard) */
#define MASK_fmi2SetReal (IN_INSTANTIATED | IN_INIT | IN_STEP | IN_TERMINATED)
#define MASK_fmi2SetInteger MASK_fmi2SetReal
#define MASK_fmi2SetBoolean MASK_fmi2SetReal
#define MASK_fmi2SetString MASK_fmi2SetReal
/* the FMU-state functions (fmu_state.c), unless the spec says the runtime cannot copy the
 * model's state ([model] can_get_fmu_state = false: vr.h defines MODEL_NO_FMU_STATE and the
 * modelDescription.xml says canGetAndSetFMUstate="false"), e.g. a model holding other FMUs */
#ifdef MODEL_NO_FMU_STATE
#define MASK_FMU_STATE IN_NONE
#else
#define MASK_FMU_STATE IN_ANY
#endif
#define MASK_fmi2GetFMUstate MASK_FMU_STATE
#define MASK_fmi2SetFMUstate MASK_FMU_STATE
#define MASK_fmi2FreeFMUstate MASK_FMU_STATE
#define MASK_fmi2SerializedFMUstateSize MASK_FMU_STATE
#define MASK_fmi2SerializeFMUstate MASK_FMU_STATE
#define MASK_fmi2DeSerializeFMUstate MASK_FMU_STATE
#define MASK_fmi2GetDirectionalDerivative IN_NONE /* providesDirectionalDerivative = false */
#define MASK_fmi2SetRealInputDerivatives (IN_INSTANTIATED | IN_INIT | IN_STEP)
#define MASK_fmi2GetRealOutputDerivatives IN_NONE /* maxOutputDerivativeOrder = 0 */
#define MASK_fmi2DoStep IN_STEP
#define MASK_fmi2CancelStep IN_NONE /* steps are synchronous: never in stepInProgress */
/* wider (the standard: stepComplete and terminated): the answer is defined in every state */
#define MASK_fmi2GetStatus IN_ANY
#define MASK_fmi2GetRealStatus IN_ANY
#define MASK_fmi2GetIntegerStatus IN_ANY
#define MASK_fmi2GetBooleanStatus IN_ANY
#define MASK_fmi2GetStringStatus IN_ANY

/* the states in which a variable of a causality can be set (parameters are fixed) */
#define SETTABLE_PARAMETER (IN_INSTANTIATED | IN_INIT)
#define SETTABLE_INPUT (IN_INSTANTIATED | IN_INIT | IN_STEP)

/* 1 when the instance's state is in mask; else 0 after logging an error that names the
 * function and the state */
int runtime_allowed(Component *c, unsigned mask, const char *function);

/* the first lines of every FMI function that takes an instance: fmi2Error for a NULL
 * instance or a state its row does not allow */
#define CHECK_STATE(c, function)                                                       \
    do {                                                                               \
        if (!(c) || !runtime_allowed((c), MASK_##function, #function)) return fmi2Error; \
    } while (0)

/* the values of an FMU state (fmu_state.c): plain numbers, no pointer, serialised as their
 * bytes (the strings and buffers follow them, by their contents). Tests locate a field in a
 * serialised state by offsetof(StateValues, field) (tests/fmi_harness.py). */
typedef struct {
    RunState state;
    double time, start_time;
    double r[N_R + 1];
    int i[N_I + 1];
    int b[N_B + 1];
    double dr[N_R + 1];
    int dr_set[N_R + 1];
    int outputs_dirty, setup_dirty;
    ModelData m;
} StateValues;

/* a malloc'ed copy of s (NULL read as ""), or NULL when out of memory */
char *runtime_strdup(const char *s);

#endif
