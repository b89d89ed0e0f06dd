/* TdpaChannel: the DelayChannel with the time-domain passivity approach (a passivity
 * observer and controller) at both of its ports: each end is the shared TDPA end of
 * components/common/tdpa_end.h (the energies, the controller and its exact bound E_out <= R),
 * and the other end's input energy travels with the delayed packets as a second lane of the
 * delay line.
 *
 * A packet can only carry an input energy the sender already had (delays >= 0, interpolation
 * between non-decreasing samples, loss holding an older packet), so E_in(t) of each end >= what
 * the other end holds, and the channel's observed energy E_obs = E_in,l + E_in,r - E_out,l -
 * E_out,r >= W_l + W_r >= 0 however the delay varies. See docs/components.md (TdpaChannel). */
#include <math.h>
#include <string.h>

#include "runtime.h"

/* both ends at the current point; now_*: the packets as known before the ends are evaluated */
static void evaluate(const Component *c, TdpaPoint *left, TdpaPoint *right, double *now_fwd,
                     double *now_bwd) {
    const int wave = c->m.lanes == LANES_WAVE;
    const double h = c->m.h;
    double fwd[2], bwd[2];
    now_fwd[0] = R(u_l);
    now_fwd[1] = tdpa_sent_energy(&c->m.end[TDPA_LEFT], wave, h, R(u_l));
    now_bwd[0] = R(v_r);
    now_bwd[1] = tdpa_sent_energy(&c->m.end[TDPA_RIGHT], wave, h, R(v_r));
    delay_line_delivered(c, &c->m.line, DELAY_FWD, now_fwd, fwd);
    delay_line_delivered(c, &c->m.line, DELAY_BWD, now_bwd, bwd);
    *left = tdpa_end_point(&c->m.end[TDPA_LEFT], wave, TDPA_LEFT, R(b), h, R(u_l), bwd[0], bwd[1]);
    *right = tdpa_end_point(&c->m.end[TDPA_RIGHT], wave, TDPA_RIGHT, R(b), h, R(v_r),
                            (fwd[0] + R(d)) + delay_line_disturbance(c, &c->m.line), fwd[1]);
}

int model_setup(Component *c) {
    int ok = check_positive(c, "b", R(b));
    if (delay_line_setup(c, &c->m.line, 2) != 0 || !ok) return 1;
    c->m.lanes = I(lanes); /* an item: fmi2SetInteger checks the range */
    memset(c->m.end, 0, sizeof c->m.end);
    c->m.h = 0.0;
    return 0;
}

int model_state_valid(Component *c) {
    int side;
    if (!delay_line_state_valid(c, &c->m.line, 2)) return 0;
    if (c->m.lanes != I(lanes))
        return state_invalid(c, "lanes %d differ from the lanes parameter's %d", c->m.lanes, I(lanes));
    if (!(c->m.h >= 0.0) || !isfinite(c->m.h)) return state_invalid(c, "the last step %g is malformed", c->m.h);
    for (side = 0; side < 2; side++)
        if (!tdpa_end_valid(&c->m.end[side]))
            return state_invalid(c, "the observer of end %d is malformed (energies must be finite, "
                                 ">= 0, E_out <= R)", side);
    return 1;
}

int model_outputs(Component *c) {
    TdpaPoint left, right;
    double now_fwd[2], now_bwd[2];
    evaluate(c, &left, &right, now_fwd, now_bwd);
    R(v_l) = left.out;
    R(u_r) = right.out;
    R(E_obs) = (left.E_in - left.E_out) + (right.E_in - right.E_out);
    R(W_l) = left.R - left.E_out;
    R(W_r) = right.R - right.E_out;
    R(E_pc_l) = left.E_pc;
    R(E_pc_r) = right.E_pc;
    R(gamma_l) = left.gamma;
    R(gamma_r) = right.gamma;
    return 0;
}

int model_step(Component *c, double t, double h) {
    TdpaPoint q[2];
    double now_fwd[2], now_bwd[2], sent_fwd[2], sent_bwd[2];
    int side;
    if (!(h > 0.0)) return 0; /* a zero step changes nothing */
    evaluate(c, &q[TDPA_LEFT], &q[TDPA_RIGHT], now_fwd, now_bwd);
    for (side = 0; side < 2; side++) tdpa_end_commit(&c->m.end[side], &q[side]);
    sent_fwd[0] = R(u_l);
    sent_fwd[1] = q[TDPA_LEFT].E_in;
    sent_bwd[0] = R(v_r);
    sent_bwd[1] = q[TDPA_RIGHT].E_in;
    if (delay_line_step(c, &c->m.line, t, h, now_fwd, now_bwd, sent_fwd, sent_bwd) != 0) return 1;
    c->m.h = h;
    return 0;
}
