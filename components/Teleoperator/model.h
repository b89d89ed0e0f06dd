#include "lti_env.h"
#include "sampled_device.h"

typedef struct {
    int pd;        /* 0: ideal, 1: pd */
    int zoh;       /* pd: 1 the physical slave, 0 trapezoid */
    LtiEnv track;  /* ideal: trapezoidal x_s of xdot_cmd; pd: the system (x_s, xdot_s, x_cmd),
                      stepped by it with scheme trapezoid */
    Device device; /* pd, zoh: the slave mass behind the DAC, its encoder and velocity estimate */
    double x_cmd;  /* pd, zoh: the integrated velocity command at the controller's next sample */
} ModelData;
