/* MassSpringDamper: Z_e(s) = m s + b + k/s (eq. 16 read as an impedance).
 * State: spring deflection x (dx/dt = v); f = m dv/dt + b v + k x. The proper part is
 * trapezoidal (Tustin), the mass term uses the input derivative or a backward difference
 * (components/common/lti_env.h). */
#include "runtime.h"

/* model_outputs and model_step: components/common/environment_model.c */

const int ENVIRONMENT_STATES = 1;

int model_setup(Component *c) {
    LtiEnv *e = &c->m.env;
    if (!(check_nonneg(c, "m", R(m)) & check_nonneg(c, "b", R(b)) & check_nonneg(c, "k", R(k))))
        return 1;
    lti_init(e, ENVIRONMENT_STATES, 1);
    e->B[0][0] = 1.0;
    e->C[0] = R(k);
    e->D = R(b);
    e->mass = R(m);
    return 0;
}
