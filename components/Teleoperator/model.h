#include "lti_env.h"

#define TELEOP_N 3           /* pd states: x_s, xdot_s, x_cmd */
#define TELEOP_AUG 7         /* states + inputs (xdot_cmd, f_env) + their slopes */

typedef struct {
    int pd;                               /* 0: ideal, 1: pd */
    int zoh;                              /* pd: 1 exact with held inputs, 0 trapezoid */
    LtiEnv track;                         /* ideal: trapezoidal x_s of xdot_cmd; pd: the
                                             system (x_s, xdot_s, x_cmd), stepped by it
                                             with scheme trapezoid */
    double z[TELEOP_N];                   /* pd state at the current communication point */
    double A[TELEOP_AUG][TELEOP_AUG];     /* augmented generator (first-order-hold inputs) */
    double h_cached;
    double Phi[TELEOP_N][TELEOP_AUG];     /* first TELEOP_N rows of expm(A h) */
} ModelData;
