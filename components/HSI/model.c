/* HSI: the 1-DOF haptic device, m_d xddot = f_h - f_act - b_d xdot.
 *
 * scheme = trapezoid (default, the idealisation): f_act = f_m and the trapezoidal rule on
 * [x, v] with the net force u = f_h - f_m, completed when the forces of the new communication
 * point are known (components/common/lti_env): the sampled admittance is the bilinear image of
 * 1/(m_d s + b_d), so Re Y_d(e^{jwh}) = Re Y(jw') >= 0: passive in discrete time. The outputs
 * are the true motion and depend directly on f_h and f_m (the master solves that loop); the
 * sensor and DAC options (velocity, counts_per_metre, f_max, T_s) are refused.
 *
 * scheme = zoh (the physical device, components/common/sampled_device): at each sample instant
 * the DAC latches f_act = clip(f_m) and the encoder and the velocity estimate give x_m and
 * xdot_m, held until the next sample; the mass is integrated exactly over each step with f_act
 * held and f_h held (or linear when the importer gives its derivative). No output depends
 * directly on an input but f_sensor = f_h. x_handle, xdot_handle: the true motion.
 * See docs/components.md. */
#include <string.h>

#include "runtime.h"

int model_setup(Component *c) {
    LtiEnv *e = &c->m.trap;
    const char *option;
    if (!(check_positive(c, "m_d", R(m_d)) & check_nonneg(c, "b_d", R(b_d)))) return 1;
    c->m.zoh = I(scheme) == SCHEME_ZOH;
    if (device_setup(c, &c->m.device, R(m_d), R(b_d), R(x0), R(v0)) != 0) return 1;
    if (!c->m.zoh && device_options_set(c, &option)) {
        log_error(c, "scheme = trapezoid is the idealised device (the true motion at every point, no "
                  "DAC), so %s must keep its default: set scheme = zoh for the sampled sensors and DAC",
                  option);
        return 1;
    }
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
    return lti_state_valid(c, &c->m.trap, 2, 1, "the trapezoid state") &&
           device_state_valid(c, &c->m.device);
}

int model_outputs(Component *c) {
    if (c->m.zoh) {
        const Device *d = &c->m.device;
        device_measure(d, device_due(d, c->start_time, c->time), &R(x_m), &R(xdot_m));
        R(x_handle) = d->x;
        R(xdot_handle) = d->v;
    } else {
        double u = R(f_h) - R(f_m);
        lti_complete(&c->m.trap, &u);
        R(x_m) = R(x_handle) = c->m.trap.x_now[0];
        R(xdot_m) = R(xdot_handle) = c->m.trap.x_now[1];
    }
    R(f_sensor) = R(f_h);
    return 0;
}

int model_step(Component *c, double t, double h) {
    Device *d = &c->m.device;
    if (!c->m.zoh) {
        double u = R(f_h) - R(f_m);
        lti_commit(&c->m.trap, &u, h);
        return 0;
    }
    if (h == 0.0) return 0; /* no time passes: nothing is sampled or latched */
    if (device_due(d, c->start_time, t)) {
        double x_meas, v_meas;
        device_measure(d, 1, &x_meas, &v_meas);
        device_latch(d, x_meas, v_meas, R(f_m));
    }
    return device_advance(c, d, c->start_time, t, h, R(f_h) - d->f_act, DER(f_h));
}
