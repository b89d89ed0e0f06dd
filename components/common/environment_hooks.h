/* telecosim: model_outputs and model_step shared by every environment component (input
 * xdot_s, outputs f_e and x_e, state an LtiEnv `env` in ModelData). An environment's model.c
 * defines only model_setup (its matrices) and includes this header once, after runtime.h. */
#ifndef TELECOSIM_ENVIRONMENT_HOOKS_H
#define TELECOSIM_ENVIRONMENT_HOOKS_H

void model_outputs(Component *c) {
    lti_output(&c->m.env, R(xdot_s), DER(xdot_s), HAS_DER(xdot_s), &R(f_e), &R(x_e));
}

int model_step(Component *c, double t, double h) {
    (void)t;
    lti_commit(&c->m.env, &R(xdot_s), h);
    return 0;
}

#endif
