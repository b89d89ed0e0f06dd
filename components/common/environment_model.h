/* telecosim: the model shared by the environment components (SpringDamper, MassSpringDamper,
 * EyeTissue): a velocity-in, force-out LTI impedance with input xdot_s, outputs f_e and x_e,
 * and an LtiEnv as its state. environment_model.c defines model_outputs and model_step; an
 * environment's model.h includes this header (its ModelData) and its model.c defines only
 * model_setup, which fills the matrices of `env`. */
#ifndef TELECOSIM_ENVIRONMENT_MODEL_H
#define TELECOSIM_ENVIRONMENT_MODEL_H

#include "lti_env.h"

typedef struct {
    LtiEnv env;
} ModelData;

/* the number of states of the environment's LtiEnv (defined by its model.c, which passes it
 * to lti_init; environment_model.c's model_state_valid checks a deserialised state against it) */
extern const int ENVIRONMENT_STATES;

#endif
