/* telecosim: model_setup, model_state_valid and model_step of ScatteringLeft and ScatteringRight (see
 * scattering_model.h). */
#include <float.h>
#include <math.h>

#include "runtime.h"

int model_setup(Component *c) {
    const double b[4] = {R(b11), R(b12), R(b21), R(b22)};
    Scattering *M = &c->m.M;
    if (SCATTERING_CHECK && !SCATTERING_CHECK(c)) return 1;
    if (!scattering_matrix(c, I(mode) == MODE_WAVE, b, R(theta), R(b), R(cond_max), M)) return 1;
    if (fabs(M->mu[SCATTERING_PIVOT.index]) <= 64.0 * DBL_EPSILON * M->norm) {
        log_error(c, "%s = %g (zero relative to |M| = %g): %s", SCATTERING_PIVOT.entry,
                  M->mu[SCATTERING_PIVOT.index], M->norm, SCATTERING_PIVOT.fails);
        return 1;
    }
    R(mu11) = M->mu[0];
    R(mu12) = M->mu[1];
    R(mu21) = M->mu[2];
    R(mu22) = M->mu[3];
    return 0;
}

int model_state_valid(Component *c) {
    (void)c; /* M is numbers only: no count or index */
    return 1;
}

int model_step(Component *c, double t, double h) {
    (void)c; (void)t; (void)h; /* static block: no state */
    return 0;
}
