/* Teleoperator: the slave robot.
 *   mode ideal: xdot_s = xdot_cmd, x_s = trapezoidal integral of xdot_cmd, f_e = f_env.
 *   mode pd:    m_s xddot_s = F - b_s xdot_s - f_env, f_e = f_env (the measured force), with
 *     scheme trapezoid (default, the idealisation): the continuous PD law
 *               F = Kd (xdot_cmd - xdot_s) + Kp (x_cmd - x_s), x_cmd' = xdot_cmd; the system
 *               z = (x_s, xdot_s, x_cmd), z' = A z + G w with w = (xdot_cmd, f_env), by the
 *               trapezoidal rule completed at the new inputs (the bilinear image of the
 *               continuous system, passive in discrete time like the HSI and the
 *               environments; components/common/lti_env);
 *     scheme zoh (the physical slave, components/common/sampled_device): at each sample
 *               instant t_k the controller reads the encoder x_k and the velocity estimate v_k
 *               and sends F_k = Kd (xdot_cmd_k - v_k) + Kp (x_cmd_k - x_k), latched (clipped
 *               at f_max) by the DAC until the next sample; x_cmd_{k+1} = x_cmd_k + T xdot_cmd_k
 *               (the held command integrated exactly over the period T); the mass is
 *               integrated exactly over each step with F and f_env held (or f_env linear when
 *               the importer gives its derivative). x_s, xdot_s: the true motion, no direct
 *               feedthrough.
 * The sensor and DAC options (velocity, counts_per_metre, f_max, T_s) belong to pd, zoh and
 * are refused otherwise. */
#include <string.h>

#include "runtime.h"

int model_setup(Component *c) {
    ModelData *m = &c->m;
    const char *option;
    int ok;
    memset(m, 0, sizeof *m);
    m->zoh = I(scheme) == SCHEME_ZOH; /* items: fmi2SetInteger checks the range */
    m->pd = I(mode) == MODE_PD;
    ok = check_nonneg(c, "Kp", R(Kp)) & check_nonneg(c, "Kd", R(Kd)) & check_nonneg(c, "b_s", R(b_s));
    if (m->pd) {
        ok &= check_positive(c, "m_s", R(m_s));
    } else {
        ok &= check_nonneg(c, "m_s", R(m_s));
    }
    if (!ok || device_setup(c, &m->device, R(m_s), R(b_s), 0.0, 0.0) != 0) return 1;
    if (!(m->pd && m->zoh) && device_options_set(c, &option)) {
        log_error(c, "mode ideal and scheme trapezoid have no sampled sensors or DAC, so %s must keep "
                  "its default: set mode = pd and scheme = zoh (the physical slave)", option);
        return 1;
    }
    lti_init(&m->track, 0, 1);
    if (m->pd && !m->zoh) { /* x_s' = xdot_s, m_s xdot_s' = ..., x_cmd' = xdot_cmd */
        LtiEnv *e = &m->track;
        double ms = R(m_s);
        lti_init(e, 3, 2);
        e->A[0][1] = 1.0;
        e->A[1][0] = -R(Kp) / ms;
        e->A[1][1] = -(R(Kd) + R(b_s)) / ms;
        e->A[1][2] = R(Kp) / ms;
        e->B[1][0] = R(Kd) / ms;
        e->B[1][1] = -1.0 / ms;
        e->B[2][0] = 1.0;
    }
    return 0;
}

int model_state_valid(Component *c) {
    const ModelData *m = &c->m;
    if (m->pd != (I(mode) == MODE_PD) || m->zoh != (I(scheme) == SCHEME_ZOH))
        return state_invalid(c, "mode %d or scheme %d differs from its parameter's", m->pd, m->zoh);
    if (m->pd && m->zoh) /* the physical slave: its device; the tracking state unused */
        return lti_state_valid(c, &m->track, 0, 1, "the tracking state") &&
               device_state_valid(c, &m->device);
    return m->pd ? lti_state_valid(c, &m->track, 3, 2, "the pd state")
                 : lti_state_valid(c, &m->track, 0, 1, "the tracking state");
}

int model_outputs(Component *c) {
    ModelData *m = &c->m;
    if (m->pd && !m->zoh) {
        const double w[2] = {R(xdot_cmd), R(f_env)};
        lti_complete(&m->track, w);
        R(x_s) = m->track.x_now[0];
        R(xdot_s) = m->track.x_now[1];
    } else if (m->pd) {
        R(x_s) = m->device.x;
        R(xdot_s) = m->device.v;
    } else {
        double unused;
        lti_output(&m->track, R(xdot_cmd), 0.0, 0, &unused, &R(x_s));
        R(xdot_s) = R(xdot_cmd);
    }
    R(f_e) = R(f_env);
    return 0;
}

int model_step(Component *c, double t, double h) {
    ModelData *m = &c->m;
    Device *d = &m->device;
    if (!m->pd) {
        lti_commit(&m->track, &R(xdot_cmd), h);
        return 0;
    }
    if (!m->zoh) {
        const double w[2] = {R(xdot_cmd), R(f_env)};
        lti_commit(&m->track, w, h);
        return 0;
    }
    if (h == 0.0) return 0; /* no time passes: nothing is sampled or latched */
    if (device_due(d, c->start_time, t)) {
        double x_meas, v_meas;
        device_measure(d, 1, &x_meas, &v_meas);
        device_latch(d, x_meas, v_meas,
                     R(Kd) * (R(xdot_cmd) - v_meas) + R(Kp) * (m->x_cmd - x_meas));
        m->x_cmd += device_next_period(d, h) * R(xdot_cmd);
    }
    return device_advance(c, d, c->start_time, t, h, d->f_act - R(f_env), -DER(f_env));
}
