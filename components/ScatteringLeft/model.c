/* ScatteringLeft (HSI side): [u_l; v_l] = M [xdot_m; f_m], solved for its outputs from its
 * inputs xdot_m, v_l:  f_m = (v_l - mu21 xdot_m) / mu22,  u_l = mu11 xdot_m + mu12 f_m. */
#include <float.h>
#include <math.h>

#include "runtime.h"

int model_setup(Component *c) {
    const double b[4] = {R(b11), R(b12), R(b21), R(b22)};
    Scattering *M = &c->m.M;
    if (!scattering_matrix(c, S(mode), b, R(theta), R(b), R(cond_max), M)) return 1;
    if (fabs(M->mu[3]) <= 64.0 * DBL_EPSILON * M->norm) {
        log_error(c, "parameters b12, b22, theta give mu22 = -sin(theta) b12 + cos(theta) b22 = %g "
                  "(zero relative to |M| = %g): the left block cannot be solved for f_m",
                  M->mu[3], M->norm);
        return 1;
    }
    R(mu11) = M->mu[0];
    R(mu12) = M->mu[1];
    R(mu21) = M->mu[2];
    R(mu22) = M->mu[3];
    return 0;
}

void model_outputs(Component *c) {
    const double *mu = c->m.M.mu;
    R(f_m) = (R(v_l) - mu[2] * R(xdot_m)) / mu[3];
    R(u_l) = mu[0] * R(xdot_m) + mu[1] * R(f_m);
}

int model_step(Component *c, double t, double h) {
    (void)c; (void)t; (void)h; /* static block: no state */
    return 0;
}
