/* SpringDamper: Z_e(s) = k/s + b. State: spring deflection x (dx/dt = v), f = k x + b v. */
#include "runtime.h"

/* model_outputs and model_step: components/common/environment_model.c */

const int ENVIRONMENT_STATES = 1;

int model_setup(Component *c) {
    LtiEnv *e = &c->m.env;
    if (!(check_nonneg(c, "k", R(k)) & check_nonneg(c, "b", R(b)))) return 1;
    lti_init(e, ENVIRONMENT_STATES, 1);
    e->B[0][0] = 1.0;
    e->C[0] = R(k);
    e->D = R(b);
    return 0;
}
