/* telecosim: passive discretisation of a velocity-in, force-out environment (and, with its
 * state read directly, of any LTI block of at most LTI_MAX_IN inputs: the HSI, the pd
 * teleoperator).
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

#define LTI_MAX 3    /* states */
#define LTI_MAX_IN 2 /* inputs */

typedef struct {
    int n, ni;
    double A[LTI_MAX][LTI_MAX], B[LTI_MAX][LTI_MAX_IN], C[LTI_MAX], D, mass;
    double x[LTI_MAX], pos;          /* committed at the last communication point */
    double x_now[LTI_MAX], pos_now;  /* at the current point, given the current inputs */
    double u_prev[LTI_MAX_IN], h_prev;
    int has_prev;
    double h_cached, N[LTI_MAX][LTI_MAX], G[LTI_MAX][LTI_MAX_IN]; /* x_now = N x + G (u_prev + u) */
} LtiEnv;

/* clear the state and set a model of n states and ni inputs (matrices filled by the caller) */
void lti_init(LtiEnv *e, int n, int ni);
/* complete the state (x_now, and pos_now = integral of input 0) at the current communication
 * point for the inputs u[0..ni-1] */
void lti_complete(LtiEnv *e, const double *u);
/* environment (ni = 1): force and position at the current point for input v (dv/dt if has_dv) */
void lti_output(LtiEnv *e, double v, double dv, int has_dv, double *force, double *position);
/* commit the current point (completed with the same u) and start a step of size h */
void lti_commit(LtiEnv *e, const double *u, double h);

struct Component;
/* a deserialised state (model_state_valid): 1 when e has n states and ni inputs (what the
 * model's lti_init gave it) and its flags are 0 or 1; else 0 after state_invalid naming `name` */
int lti_state_valid(struct Component *c, const LtiEnv *e, int n, int ni, const char *name);

#endif
