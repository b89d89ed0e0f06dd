/* HSI: the 1-DOF haptic device, m_d xddot_m = f_h - f_m - b_d xdot_m.
 *
 * scheme = trapezoid (default): the trapezoidal rule on [x, v] with the net force
 * u = f_h - f_m, completed when the forces of the new communication point are known
 * (components/common/lti_env): the sampled admittance is the bilinear image of
 * 1/(m_d s + b_d), so Re Y_d(e^{jwh}) = Re Y(jw') >= 0: passive in discrete time. The outputs
 * then depend directly on f_h and f_m (the master solves that loop).
 *
 * scheme = zoh: over a step [t, t+h] the net force u = f_h - f_m is u0 + u1 s (s = time into the step):
 * u1 = 0 with the inputs held, u1 = the importer's input derivatives when given. The linear
 * system is then integrated exactly (exponential integrator, a = b_d / m_d):
 *   v(h) = e^{-ah} v + h phi1(-ah) u0/m_d + h^2 phi2(-ah) u1/m_d
 *   x(h) = x + h phi1(-ah) v + h^2 phi2(-ah) u0/m_d + h^3 phi3(-ah) u1/m_d
 * with phi_k(z) = sum_j z^j / (j+k)!, which stay finite and accurate for a = 0 (b_d = 0).
 * See docs/components.md. */
#include <math.h>
#include <string.h>

#include "runtime.h"

/* phi_1..phi_3 of z (series for small |z|, closed forms otherwise) */
static void phi123(double z, double *p1, double *p2, double *p3) {
    if (fabs(z) < 1.0) {
        /* phi_k(z) = sum_j z^j/(j+k)!, evaluated by Horner; 26 terms (z^0..z^25) reach rounding level */
        int k;
        double f[4] = {0.0, 0.0, 0.0, 0.0};
        for (k = 1; k <= 3; k++) {
            int j;
            double s = 0.0;
            for (j = 25; j >= 0; j--) s = 1.0 + s * z / (double)(j + k + 1);
            /* s = sum_j z^j k!/(j+k)!; divide by k! */
            f[k] = s / (k == 1 ? 1.0 : k == 2 ? 2.0 : 6.0);
        }
        *p1 = f[1];
        *p2 = f[2];
        *p3 = f[3];
    } else {
        double e = expm1(z);
        *p1 = e / z;
        *p2 = (e - z) / (z * z);
        *p3 = (e - z - 0.5 * z * z) / (z * z * z);
    }
}

int model_setup(Component *c) {
    LtiEnv *e = &c->m.trap;
    if (!(check_positive(c, "m_d", R(m_d)) & check_nonneg(c, "b_d", R(b_d)))) return 1;
    c->m.zoh = I(scheme) == SCHEME_ZOH;
    c->m.x = R(x0);
    c->m.v = R(v0);
    lti_init(e, 2, 1); /* x' = v, v' = (u - b_d v)/m_d */
    e->A[0][1] = 1.0;
    e->A[1][1] = -R(b_d) / R(m_d);
    e->B[1][0] = 1.0 / R(m_d);
    e->x[0] = R(x0);
    e->x[1] = R(v0);
    return 0;
}

int model_state_valid(Component *c) {
    if (c->m.zoh != (I(scheme) == SCHEME_ZOH))
        return state_invalid(c, "scheme %d differs from the scheme parameter's", c->m.zoh);
    return lti_state_valid(c, &c->m.trap, 2, 1, "the trapezoid state");
}

int model_outputs(Component *c) {
    if (c->m.zoh) {
        R(x_m) = c->m.x;
        R(xdot_m) = c->m.v;
    } else {
        double u = R(f_h) - R(f_m);
        lti_complete(&c->m.trap, &u);
        R(x_m) = c->m.trap.x_now[0];
        R(xdot_m) = c->m.trap.x_now[1];
    }
    R(f_sensor) = R(f_h);
    return 0;
}

int model_step(Component *c, double t, double h) {
    double m, z, p1, p2, p3, g0, g1, v;
    (void)t;
    if (!c->m.zoh) {
        double u = R(f_h) - R(f_m);
        lti_commit(&c->m.trap, &u, h);
        return 0;
    }
    m = R(m_d);
    z = -R(b_d) / m * h;
    g0 = (R(f_h) - R(f_m)) / m;
    g1 = (DER(f_h) - DER(f_m)) / m;
    v = c->m.v;
    phi123(z, &p1, &p2, &p3);
    c->m.v = exp(z) * v + h * p1 * g0 + h * h * p2 * g1;
    c->m.x += h * p1 * v + h * h * p2 * g0 + h * h * h * p3 * g1;
    return 0;
}
