/* Teleoperator: the slave robot.
 *   mode ideal: xdot_s = xdot_cmd, x_s = trapezoidal integral of xdot_cmd, f_e = f_env.
 *   mode pd:    m_s xddot_s = Kd (xdot_cmd - xdot_s) + Kp (x_cmd - x_s) - b_s xdot_s - f_env,
 *               x_cmd' = xdot_cmd, f_e = f_env (the measured force).
 * The pd system z = (x_s, xdot_s, x_cmd), z' = A z + G w with w = (xdot_cmd, f_env), is
 * integrated by the trapezoidal rule completed at the new inputs (scheme = trapezoid, the
 * default: the bilinear image of the continuous system, passive in discrete time like the
 * HSI and the environments; components/common/lti_env) or (scheme = zoh) exactly over each step with the inputs held (zero-order hold) or, when the
 * importer gives their derivatives, varying linearly (first-order hold): with the augmented
 * state (z, w, w'), z(t + h) is the first block row of expm([[A, G, 0], [0, 0, I], [0, 0, 0]] h)
 * applied to (z, w, w'). */
#include <math.h>
#include <string.h>

#include "runtime.h"

/* E = expm(X) for a TELEOP_AUG square matrix by scaling and squaring with a Taylor
 * series: ||X / 2^s||_1 <= 1/2, 20 terms (truncation < 0.5^21 / 21! relative). */
static void expm(double X[TELEOP_AUG][TELEOP_AUG], double E[TELEOP_AUG][TELEOP_AUG]) {
    enum { n = TELEOP_AUG };
    double S[n][n], T[n][n], P[n][n], norm = 0.0, scale = 1.0;
    int i, j, l, q, s = 0;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(X[i][j]);
        if (col > norm) norm = col;
    }
    while (norm * scale > 0.5) {
        scale *= 0.5;
        s++;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            S[i][j] = X[i][j] * scale;
            T[i][j] = (i == j);
            E[i][j] = (i == j);
        }
    for (q = 1; q <= 20; q++) { /* T <- T S / q, E <- E + T */
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                double acc = 0.0;
                for (l = 0; l < n; l++) acc += T[i][l] * S[l][j];
                P[i][j] = acc / q;
            }
        memcpy(T, P, sizeof T);
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) E[i][j] += T[i][j];
    }
    while (s-- > 0) { /* E <- E E */
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                double acc = 0.0;
                for (l = 0; l < n; l++) acc += E[i][l] * E[l][j];
                P[i][j] = acc;
            }
        memcpy(E, P, sizeof P);
    }
}

static void cache_step(ModelData *m, double h) {
    double X[TELEOP_AUG][TELEOP_AUG], E[TELEOP_AUG][TELEOP_AUG];
    int i, j;
    for (i = 0; i < TELEOP_AUG; i++)
        for (j = 0; j < TELEOP_AUG; j++) X[i][j] = m->A[i][j] * h;
    expm(X, E);
    for (i = 0; i < TELEOP_N; i++)
        for (j = 0; j < TELEOP_AUG; j++) m->Phi[i][j] = E[i][j];
    m->h_cached = h;
}

int model_setup(Component *c) {
    ModelData *m = &c->m;
    int ok;
    memset(m, 0, sizeof *m);
    m->h_cached = -1.0;
    m->zoh = I(scheme) == SCHEME_ZOH; /* items: fmi2SetInteger checks the range */
    m->pd = I(mode) == MODE_PD;
    ok = check_nonneg(c, "Kp", R(Kp)) & check_nonneg(c, "Kd", R(Kd)) & check_nonneg(c, "b_s", R(b_s));
    if (m->pd) {
        ok &= check_positive(c, "m_s", R(m_s));
    } else {
        ok &= check_nonneg(c, "m_s", R(m_s));
    }
    if (!ok) return 1;
    lti_init(&m->track, 0, 1);
    if (m->pd) { /* x_s' = xdot_s, m_s xdot_s' = ..., x_cmd' = xdot_cmd */
        LtiEnv *e = &m->track;
        double ms = R(m_s);
        int i, j;
        lti_init(e, TELEOP_N, 2);
        e->A[0][1] = 1.0;
        e->A[1][0] = -R(Kp) / ms;
        e->A[1][1] = -(R(Kd) + R(b_s)) / ms;
        e->A[1][2] = R(Kp) / ms;
        e->B[1][0] = R(Kd) / ms;
        e->B[1][1] = -1.0 / ms;
        e->B[2][0] = 1.0;
        if (m->zoh) { /* generator [[A, B, 0], [0, 0, I], [0, 0, 0]] of the state x_s, xdot_s,
                       * x_cmd, xdot_cmd, f_env, d xdot_cmd/dt, d f_env/dt */
            for (i = 0; i < TELEOP_N; i++) {
                for (j = 0; j < TELEOP_N; j++) m->A[i][j] = e->A[i][j];
                for (j = 0; j < 2; j++) m->A[i][TELEOP_N + j] = e->B[i][j];
            }
            m->A[3][5] = m->A[4][6] = 1.0;
        }
    }
    return 0;
}

int model_state_valid(Component *c) {
    const ModelData *m = &c->m;
    if (m->pd != (I(mode) == MODE_PD) || m->zoh != (I(scheme) == SCHEME_ZOH))
        return state_invalid(c, "mode %d or scheme %d differs from its parameter's", m->pd, m->zoh);
    return m->pd ? lti_state_valid(c, &m->track, TELEOP_N, 2, "the pd state")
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
        R(x_s) = m->z[0];
        R(xdot_s) = m->z[1];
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
    (void)t;
    if (!m->pd) {
        lti_commit(&m->track, &R(xdot_cmd), h);
        return 0;
    }
    if (!m->zoh) {
        const double w[2] = {R(xdot_cmd), R(f_env)};
        lti_commit(&m->track, w, h);
        return 0;
    }
    if (h > 0.0) {
        const double aug[TELEOP_AUG] = {m->z[0], m->z[1], m->z[2], R(xdot_cmd), R(f_env),
                                        DER(xdot_cmd), DER(f_env)};
        double z[TELEOP_N];
        int i, j;
        if (h != m->h_cached) cache_step(m, h);
        for (i = 0; i < TELEOP_N; i++) {
            double acc = 0.0;
            for (j = 0; j < TELEOP_AUG; j++) acc += m->Phi[i][j] * aug[j];
            if (!isfinite(acc)) {
                log_error(c, "the pd state became non-finite at t = %g: inputs too large", t + h);
                return 1;
            }
            z[i] = acc;
        }
        memcpy(m->z, z, sizeof z);
    }
    return 0;
}
