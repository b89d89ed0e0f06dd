/* DelayChannel: the communication channel of the teleoperation loop,
 *
 *   u_r(t) = u_l(t - T1 - j1(t)) + d(t) + d_builtin(t),    v_l(t) = v_r(t - T2 - j2(t)),
 *
 * on the delay line shared with TdpaChannel (components/common/delay_line.c): packets of one
 * value, stored with their time and interpolated linearly, so any delay >= 0 works and a delay
 * below one step reaches the current input (direct feedthrough); 0 before the first sample has
 * arrived; seeded jitter and packet loss (a lost packet leaves the receiver holding its last
 * delivered value). See docs/components.md. */
#include "runtime.h"

int model_setup(Component *c) { return delay_line_setup(c, &c->m.line, 1); }

int model_outputs(Component *c) {
    double u, v;
    delay_line_delivered(c, &c->m.line, DELAY_FWD, &R(u_l), &u);
    delay_line_delivered(c, &c->m.line, DELAY_BWD, &R(v_r), &v);
    R(u_r) = u + R(d) + delay_line_disturbance(c, &c->m.line);
    R(v_l) = v;
    return 0;
}

int model_state_valid(Component *c) { return delay_line_state_valid(c, &c->m.line, 1); }

int model_step(Component *c, double t, double h) {
    return delay_line_step(c, &c->m.line, t, h, &R(u_l), &R(v_r), &R(u_l), &R(v_r));
}
