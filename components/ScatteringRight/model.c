/* ScatteringRight (teleoperator side): [xdot_s; f_e] = M^-1 [u_r; v_r], i.e.
 * [u_r; v_r] = M [xdot_s; f_e], solved for its outputs from its inputs u_r, f_e:
 *   xdot_s = (u_r - mu12 f_e) / mu11,  v_r = mu21 xdot_s + mu22 f_e. */
#include <float.h>
#include <math.h>

#include "runtime.h"

int model_setup(Component *c) {
    const double b[4] = {R(b11), R(b12), R(b21), R(b22)};
    Scattering *M = &c->m.M;
    if (!scattering_matrix(c, S(mode), b, R(theta), R(b), R(cond_max), M)) return 1;
    if (fabs(M->mu[0]) <= 64.0 * DBL_EPSILON * M->norm) {
        log_error(c, "parameters b11, b21, theta give mu11 = cos(theta) b11 + sin(theta) b21 = %g "
                  "(zero relative to |M| = %g): the right block cannot be solved for xdot_s",
                  M->mu[0], M->norm);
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
    R(xdot_s) = (R(u_r) - mu[1] * R(f_e)) / mu[0];
    R(v_r) = mu[2] * R(xdot_s) + mu[3] * R(f_e);
}

int model_step(Component *c, double t, double h) {
    (void)c; (void)t; (void)h; /* static block: no state */
    return 0;
}
