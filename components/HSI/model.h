/* HSI: 1-DOF haptic device, m_d xddot_m = f_h - f_m - b_d xdot_m (see model.c). */
typedef struct {
    double x, v; /* handle position and velocity at the current communication point */
} ModelData;
