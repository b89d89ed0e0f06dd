/* telecosim: one end of a channel under the time-domain passivity approach (a passivity
 * observer and controller at the port), after Ryu, Kwon and Hannaford (two-port TDPA) and
 * Artigas et al. (the time-delay power network: each end observes its own port, the other end's
 * input energy travels with the delayed packets). Shared by TdpaChannel (both ends in one FMU)
 * and NetworkLink (one end, the other across a network).
 *
 * An end splits the power into the channel at its port into an input and an output energy,
 * both >= 0, over the samples it sees at the communication points (rectangle sums, each point
 * weighted by the step h that ended there; nothing at the first point, h = 0):
 *
 *   E_in  = sum h kappa o^2    (o: the wave this end sends into the channel)
 *   E_out = sum h kappa (x - m)^2    (x: what the channel delivers to this end, m: the value
 *                                     that carries no energy out, a matched termination)
 *
 * with o^2 - (x - m)^2 = (power into the channel) / kappa at every point. Wave lanes: the lanes
 * are standard wave variables (m = 0, kappa = 1/2, o = the wave sent); velocity_force lanes: the
 * left (HSI) end sends its velocity v and receives a force f (m = b v, kappa = 1/(4b),
 * o = f + b v), the right (teleoperator) end sends its force f and receives a velocity command v
 * (m = -f/b, kappa = b/4, o = v - f/b): the waves of impedance b of the port.
 *
 * An end keeps R, the largest input energy of the other end that the packets have brought, and
 * its controller limits what it gives out to it: when E_out + h kappa (x - m)^2 > R it delivers
 * m + clip(x - m, +-y) with h kappa y^2 = R - E_out (rounded towards m until the sum is <= R),
 * so E_out <= R at every point, exactly in floating point. The removed energy
 * h kappa ((x - m)^2 - (x' - m)^2) >= 0 is E_pc. See docs/components.md (TdpaChannel). */
#ifndef TELECOSIM_TDPA_END_H
#define TELECOSIM_TDPA_END_H

enum { TDPA_LEFT, TDPA_RIGHT }; /* the ends: the HSI side, the teleoperator side */

/* one end's passivity observer, committed at the last communication point */
typedef struct {
    double E_in;  /* energy that entered the channel here (rectangle sum over the points) */
    double E_out; /* energy the channel gave out here */
    double R;     /* largest input energy of the other end received so far */
    double E_pc;  /* energy the controller removed from the incoming wave */
} TdpaEnd;

/* one end at the current point */
typedef struct {
    double out;                  /* delivered to this end's side */
    double E_in, E_out, R, E_pc; /* the end's observer including this point */
    double gamma;                /* (out - m) / (x - m): the passed fraction of the wave */
} TdpaPoint;

/* the observer and controller of end `side` (wave: 1 for wave lanes, 0 for velocity_force of
 * impedance b), committed in e, after the step h that ended at this point: it sends s and is
 * delivered x with the other end's input energy E_recv */
TdpaPoint tdpa_end_point(const TdpaEnd *e, int wave, int side, double b, double h, double s,
                         double x, double E_recv);
/* the input energy the end sends at this point, as far as it is known before the end is
 * evaluated: with wave lanes the sent wave is an input (exact); with velocity_force lanes it
 * depends on the end's own output, so a packet delivered within the step it is sent carries the
 * energy up to the last point (smaller: conservative) */
double tdpa_sent_energy(const TdpaEnd *e, int wave, double h, double s);
/* commit the point q into e (the step from it is taken) */
void tdpa_end_commit(TdpaEnd *e, const TdpaPoint *q);
/* 1 when e is an observer some run can have made: finite energies >= 0, E_out <= R */
int tdpa_end_valid(const TdpaEnd *e);

#endif
