/* telecosim: model_outputs, model_state_valid and model_step of every environment component (see
 * environment_model.h). */
#include "runtime.h"

int model_outputs(Component *c) {
    lti_output(&c->m.env, R(xdot_s), DER(xdot_s), HAS_DER(xdot_s), &R(f_e), &R(x_e));
    return 0;
}

int model_state_valid(Component *c) {
    return lti_state_valid(c, &c->m.env, ENVIRONMENT_STATES, 1, "the environment");
}

int model_step(Component *c, double t, double h) {
    (void)t;
    lti_commit(&c->m.env, &R(xdot_s), h);
    return 0;
}
