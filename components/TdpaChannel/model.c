/* TdpaChannel: the DelayChannel with the time-domain passivity approach (a passivity
 * observer and controller) at both of its ports, after Ryu, Kwon and Hannaford (two-port
 * TDPA) and Artigas et al. (the time-delay power network: each end observes its own port,
 * the other end's input energy travels with the delayed packets).
 *
 * Each end splits the power into the channel at its port into an input and an output energy,
 * both >= 0, over the samples it sees at the communication points (rectangle sums, each point
 * weighted by the step that ended there; nothing at the first point):
 *
 *   E_in  = sum h kappa o^2    (o: the wave this end sends into the channel)
 *   E_out = sum h kappa (x - m)^2    (x: what the channel delivers to this end, m: the value
 *                                     that carries no energy out, a matched termination)
 *
 * with o^2 - (x - m)^2 = (power into the channel) / kappa at every point. lanes = "wave": the
 * lanes are standard wave variables (m = 0, kappa = 1/2, o = the wave sent); lanes =
 * "velocity_force": the HSI side sends its velocity v and receives a force f (m = b v,
 * kappa = 1/(4b), o = f + b v), the teleoperator side sends its force f and receives a velocity
 * command v (m = -f/b, kappa = b/4, o = v - f/b): the waves of impedance b of the port.
 *
 * Each end keeps R, the largest input energy of the other end that the packets have brought,
 * and its controller limits what it gives out to it: when E_out + h kappa (x - m)^2 > R it
 * delivers m + clip(x - m, +-y) with h kappa y^2 = R - E_out (rounded towards m until the sum
 * is <= R), so E_out <= R at every point, exactly in floating point. The removed energy
 * h kappa ((x - m)^2 - (x' - m)^2) >= 0 is E_pc. A packet can only carry an input energy the
 * sender already had (delays >= 0, interpolation between non-decreasing samples, loss holding
 * an older packet), so E_in(t) of each end >= what the other end holds, and the channel's
 * observed energy E_obs = E_in,l + E_in,r - E_out,l - E_out,r >= W_l + W_r >= 0 however the
 * delay varies. See docs/components.md (TdpaChannel). */
#include <math.h>
#include <string.h>

#include "runtime.h"

enum { LEFT, RIGHT }; /* the ends; lanes is LANES_WAVE or LANES_VELOCITY_FORCE of vr.h */

/* one end at the current point */
typedef struct {
    double out;                   /* delivered to this end's side */
    double E_in, E_out, R, E_pc;  /* the end's observer including this point */
    double gamma;                 /* (out - m) / (x - m): the passed fraction of the wave */
} EndPoint;

/* m and kappa of an end that sends s (module comment) */
static void port_of(const Component *c, int side, double s, double *m, double *kappa) {
    if (c->m.lanes == LANES_WAVE) {
        *m = 0.0;
        *kappa = 0.5;
    } else if (side == LEFT) { /* s = v, x = f: f - b v is the incoming wave (force units) */
        *m = R(b) * s;
        *kappa = 0.25 / R(b);
    } else { /* s = f, x = v: v + f/b is the incoming wave (velocity units) */
        *m = -s / R(b);
        *kappa = 0.25 * R(b);
    }
}

/* the observer and controller of end `side`, which sends s and is delivered x with the other
 * end's input energy E_recv */
static EndPoint end_point(const Component *c, int side, double s, double x, double E_recv) {
    const TdpaEnd *e = &c->m.end[side];
    const double h = c->m.h;
    double m, kappa, raw, given, o;
    EndPoint q;
    port_of(c, side, s, &m, &kappa);
    raw = h * kappa * (x - m) * (x - m);
    q.R = E_recv > e->R ? E_recv : e->R;
    if (!(h > 0.0)) {
        q.out = m; /* the first point: nothing can have been received yet */
    } else if (e->E_out + raw <= q.R) {
        q.out = x; /* idle */
    } else {
        double y = sqrt((q.R - e->E_out) / (h * kappa)); /* E_out <= R: the root is real */
        q.out = m + fmin(fmax(x - m, -y), y);
        while (e->E_out + h * kappa * (q.out - m) * (q.out - m) > q.R) q.out = nextafter(q.out, m);
    }
    given = h * kappa * (q.out - m) * (q.out - m);
    o = c->m.lanes == LANES_WAVE ? s : q.out + m;
    q.E_in = e->E_in + h * kappa * o * o;
    q.E_out = e->E_out + given;
    q.E_pc = e->E_pc + (raw - given);
    q.gamma = x != m ? (q.out - m) / (x - m) : 1.0;
    return q;
}

/* the input energy an end sends at this point, as far as it is known before the ends are
 * evaluated: with wave lanes the sent wave is an input (exact); with velocity_force lanes it
 * depends on the end's own output, and a packet delivered within the step it is sent (a delay
 * below one step) carries the energy up to the last point (smaller: conservative) */
static double sent_energy(const Component *c, int side, double s) {
    const TdpaEnd *e = &c->m.end[side];
    return c->m.lanes == LANES_WAVE ? e->E_in + c->m.h * 0.5 * s * s : e->E_in;
}

/* both ends at the current point; now_*: the packets as known before the ends are evaluated */
static void evaluate(const Component *c, EndPoint *left, EndPoint *right, double *now_fwd,
                     double *now_bwd) {
    double fwd[2], bwd[2];
    now_fwd[0] = R(u_l);
    now_fwd[1] = sent_energy(c, LEFT, R(u_l));
    now_bwd[0] = R(v_r);
    now_bwd[1] = sent_energy(c, RIGHT, R(v_r));
    delay_line_delivered(c, &c->m.line, DELAY_FWD, now_fwd, fwd);
    delay_line_delivered(c, &c->m.line, DELAY_BWD, now_bwd, bwd);
    *left = end_point(c, LEFT, R(u_l), bwd[0], bwd[1]);
    *right = end_point(c, RIGHT, R(v_r), (fwd[0] + R(d)) + delay_line_disturbance(c, &c->m.line),
                       fwd[1]);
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
    for (side = 0; side < 2; side++) {
        const TdpaEnd *e = &c->m.end[side];
        if (!(e->E_in >= 0.0 && e->E_out >= 0.0 && e->R >= e->E_out && e->E_pc >= 0.0) ||
            !isfinite(e->E_in + e->E_out + e->R + e->E_pc))
            return state_invalid(c, "the observer of end %d is malformed (energies must be finite, "
                                 ">= 0, E_out <= R)", side);
    }
    return 1;
}

int model_outputs(Component *c) {
    EndPoint left, right;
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
    EndPoint q[2];
    double now_fwd[2], now_bwd[2], sent_fwd[2], sent_bwd[2];
    int side;
    if (!(h > 0.0)) return 0; /* a zero step changes nothing */
    evaluate(c, &q[LEFT], &q[RIGHT], now_fwd, now_bwd);
    for (side = 0; side < 2; side++) {
        TdpaEnd *e = &c->m.end[side];
        e->E_in = q[side].E_in;
        e->E_out = q[side].E_out;
        e->R = q[side].R;
        e->E_pc = q[side].E_pc;
    }
    sent_fwd[0] = R(u_l);
    sent_fwd[1] = q[LEFT].E_in;
    sent_bwd[0] = R(v_r);
    sent_bwd[1] = q[RIGHT].E_in;
    if (delay_line_step(c, &c->m.line, t, h, now_fwd, now_bwd, sent_fwd, sent_bwd) != 0) return 1;
    c->m.h = h;
    return 0;
}
