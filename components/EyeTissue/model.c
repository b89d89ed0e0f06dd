/* EyeTissue: the double-circuit eye model, eq. (13) corrected (docs/conventions.md, "Eye model"):
 *   Z_e(s) = m s + [ 1/(M s + D + K/s) + 1/(d + k/s) ]^-1.
 * The tissue mass m moves with the tool; behind it a Kelvin-Voigt element k || d is in
 * series with the eyeball mass M on the orbit K || D. States: compression y of the
 * Kelvin-Voigt element, eyeball position X and velocity V:
 *   f_t = k y + d (v - V),  y' = v - V,  X' = V,  M V' = f_t - D V - K X,  f = m v' + f_t.
 * The proper part is trapezoidal (Tustin), the mass term uses the input derivative or a
 * backward difference (components/common/lti_env.h). */
#include "runtime.h"

/* model_outputs and model_step: components/common/environment_model.c */

const int ENVIRONMENT_STATES = 3; /* x = (y, X, V) */

int model_setup(Component *c) {
    LtiEnv *e = &c->m.env;
    double m = R(m), k = R(k), d = R(d), M = R(M), K = R(K), D = R(D);
    if (!(check_nonneg(c, "m", m) & check_nonneg(c, "k", k) & check_nonneg(c, "d", d) &
          check_positive(c, "M", M) & check_nonneg(c, "K", K) & check_nonneg(c, "D", D)))
        return 1;
    lti_init(e, ENVIRONMENT_STATES, 1);
    e->A[0][2] = -1.0;
    e->A[1][2] = 1.0;
    e->A[2][0] = k / M;
    e->A[2][1] = -K / M;
    e->A[2][2] = -(d + D) / M;
    e->B[0][0] = 1.0;
    e->B[2][0] = d / M;
    e->C[0] = k;
    e->C[2] = -d;
    e->D = d;
    e->mass = m;
    return 0;
}
