/* SpringDamper: Z_e(s) = k/s + b. State: spring deflection x (dx/dt = v), f = k x + b v. */
#include "runtime.h"

int model_setup(Component *c) {
    LtiEnv *e = &c->m.env;
    if (!(check_nonneg(c, "k", R(k)) & check_nonneg(c, "b", R(b)))) return 1;
    lti_init(e, 1, 1);
    e->B[0][0] = 1.0;
    e->C[0] = R(k);
    e->D = R(b);
    return 0;
}

void model_outputs(Component *c) {
    lti_output(&c->m.env, R(xdot_s), DER(xdot_s), HAS_DER(xdot_s), &R(f_e), &R(x_e));
}

int model_step(Component *c, double t, double h) {
    (void)t;
    lti_commit(&c->m.env, &R(xdot_s), h);
    return 0;
}
