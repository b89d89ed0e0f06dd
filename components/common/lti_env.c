/* telecosim: passive trapezoidal discretisation of LTI environments (see lti_env.h). */
#include <math.h>
#include <string.h>

#include "runtime.h" /* (model.h includes lti_env.h) */

void lti_init(LtiEnv *e, int n, int ni) {
    memset(e, 0, sizeof *e);
    e->n = n;
    e->ni = ni;
    e->h_cached = -1.0;
}

/* N = (I - A h/2)^-1 (I + A h/2), G = (I - A h/2)^-1 B h/2, by Gauss-Jordan with pivoting */
static void cache_step(LtiEnv *e, double h) {
    int n = e->n, w = 2 * e->n + e->ni, i, j, k;
    double M[LTI_MAX][2 * LTI_MAX + LTI_MAX_IN];
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            M[i][j] = (i == j) - 0.5 * h * e->A[i][j];
            M[i][n + j] = (i == j) + 0.5 * h * e->A[i][j];
        }
        for (j = 0; j < e->ni; j++) M[i][2 * n + j] = 0.5 * h * e->B[i][j];
    }
    for (k = 0; k < n; k++) {
        int p = k;
        double pivot;
        for (i = k + 1; i < n; i++)
            if (fabs(M[i][k]) > fabs(M[p][k])) p = i;
        if (p != k)
            for (j = 0; j < w; j++) {
                double t = M[k][j];
                M[k][j] = M[p][j];
                M[p][j] = t;
            }
        pivot = M[k][k];
        for (j = 0; j < w; j++) M[k][j] /= pivot;
        for (i = 0; i < n; i++) {
            double f;
            if (i == k) continue;
            f = M[i][k];
            for (j = 0; j < w; j++) M[i][j] -= f * M[k][j];
        }
    }
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) e->N[i][j] = M[i][n + j];
        for (j = 0; j < e->ni; j++) e->G[i][j] = M[i][2 * n + j];
    }
    e->h_cached = h;
}

void lti_complete(LtiEnv *e, const double *u) {
    int i, j;
    if (!e->has_prev) {
        memcpy(e->x_now, e->x, sizeof e->x);
        e->pos_now = e->pos;
        return;
    }
    if (e->h_prev != e->h_cached) cache_step(e, e->h_prev);
    for (i = 0; i < e->n; i++) {
        double s = 0.0;
        for (j = 0; j < e->ni; j++) s += e->G[i][j] * (e->u_prev[j] + u[j]);
        for (j = 0; j < e->n; j++) s += e->N[i][j] * e->x[j];
        e->x_now[i] = s;
    }
    e->pos_now = e->pos + 0.5 * e->h_prev * (e->u_prev[0] + u[0]);
}

void lti_output(LtiEnv *e, double v, double dv, int has_dv, double *force, double *position) {
    int i;
    double f = e->D * v;
    lti_complete(e, &v);
    for (i = 0; i < e->n; i++) f += e->C[i] * e->x_now[i];
    if (has_dv) f += e->mass * dv;
    else if (e->has_prev && e->h_prev > 0.0) f += e->mass * (v - e->u_prev[0]) / e->h_prev;
    *force = f;
    *position = e->pos_now;
}

void lti_commit(LtiEnv *e, const double *u, double h) {
    if (!(h > 0.0)) return; /* a zero step changes nothing: the current point stays open */
    memcpy(e->x, e->x_now, sizeof e->x);
    e->pos = e->pos_now;
    memcpy(e->u_prev, u, e->ni * sizeof *u);
    e->h_prev = h;
    e->has_prev = 1;
}

int lti_state_valid(Component *c, const LtiEnv *e, int n, int ni, const char *name) {
    if (e->n != n || e->ni != ni)
        return state_invalid(c, "%s has %d states and %d inputs, this model %d and %d", name, e->n,
                             e->ni, n, ni);
    if ((unsigned)e->has_prev > 1) return state_invalid(c, "%s: a flag is neither 0 nor 1", name);
    return 1;
}
