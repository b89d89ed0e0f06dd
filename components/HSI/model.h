/* HSI: 1-DOF haptic device, m_d xddot_m = f_h - f_m - b_d xdot_m (see model.c). */
#include "lti_env.h"
typedef struct {
    int zoh;     /* 1: exact integration with the forces held (scheme = zoh) */
    double x, v; /* zoh: handle position and velocity at the current communication point */
    LtiEnv trap; /* trapezoid: state [x, v] driven by the net force f_h - f_m */
} ModelData;
