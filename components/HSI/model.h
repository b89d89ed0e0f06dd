/* HSI: 1-DOF haptic device, m_d xddot = f_h - f_act - b_d xdot (see model.c). */
#include "lti_env.h"
#include "sampled_device.h"
typedef struct {
    int zoh;       /* 1: the physical device (scheme = zoh) */
    Device device; /* zoh: the mass behind the DAC, its encoder and velocity estimate */
    LtiEnv trap;   /* trapezoid: state [x, v] driven by the net force f_h - f_m */
} ModelData;
