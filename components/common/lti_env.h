/* telecosim: passive discretisation of a velocity-in, force-out environment (and, with its
 * state read directly, of any single-input LTI block such as the HSI).
 *
 *   f = mass * dv/dt + C x + D v,   dx/dt = A x + B v      (at most LTI_MAX states)
 *
 * The proper part is integrated with the trapezoidal rule (Tustin): the state at t_{k+1}
 * is completed when the input v_{k+1} of that communication point is known,
 *   (I - A h/2) x_{k+1} = (I + A h/2) x_k + (h/2) B (v_k + v_{k+1}),
 * so the output at each communication point equals the bilinear discretisation of Z_e and
 * Re Z_d(e^{jwh}) = Re Z_e(j w'), w' = (2/h) tan(wh/2): passivity margins are preserved.
 * The mass term uses the importer's input derivative when given (FMI canInterpolateInputs),
 * otherwise the backward difference m (v_{k+1} - v_k)/h, whose real part m(1-cos wh)/h >= 0.
 * The tool position is the trapezoidal integral of v. See docs/components.md. */
#ifndef TELECOSIM_LTI_ENV_H
#define TELECOSIM_LTI_ENV_H

#define LTI_MAX 3

typedef struct {
    int n;
    double A[LTI_MAX][LTI_MAX], B[LTI_MAX], C[LTI_MAX], D, mass;
    double x[LTI_MAX], pos;          /* committed at the last communication point */
    double x_now[LTI_MAX], pos_now;  /* at the current point, given the current input */
    double v_prev, h_prev;
    int has_prev;
    double h_cached, N[LTI_MAX][LTI_MAX], G[LTI_MAX]; /* x_now = N x + G (v_prev + v) */
} LtiEnv;

/* clear the state and set a model of n states (matrices then filled by the caller) */
void lti_init(LtiEnv *e, int n);
/* complete the state (x_now, pos_now) at the current communication point for input v */
void lti_complete(LtiEnv *e, double v);
/* force and position at the current communication point for input v (and dv/dt if has_dv) */
void lti_output(LtiEnv *e, double v, double dv, int has_dv, double *force, double *position);
/* commit the current point (after lti_output with the same v) and start a step of size h */
void lti_commit(LtiEnv *e, double v, double h);

#endif
