/* telecosim: the communication channel shared by DelayChannel and TdpaChannel.
 *
 *   forward:  packet_r(t) = packet_l(t - T1 - j1(t)),    backward:  packet_l(t) = packet_r(t - T2 - j2(t))
 *
 * A packet is what one side sends at a communication point: DELAY_LINE_LANES values or fewer
 * (DelayChannel: the wave variable; TdpaChannel: the wave variable and the sender's energy),
 * all delayed, jittered and lost together. Every received packet is stored with its time in
 * the component's buffers (buf[0] forward, buf[1] backward: time, then the lanes; part of the
 * FMU state); a delayed packet is interpolated linearly between the stored ones and the current
 * input, with the same weights for every lane. Per communication point and direction a seeded
 * splitmix64 stream draws a jitter uniform in [0, jitter] and a loss flag (probability loss);
 * a lost packet leaves the receiver holding the last packet it delivered. The component's spec
 * must have the parameters T1, T2, jitter1, jitter2, loss1, loss2, seed, d_kind, d_amplitude,
 * d_frequency, d_start. See docs/components.md (DelayChannel). */
#ifndef TELECOSIM_DELAY_LINE_H
#define TELECOSIM_DELAY_LINE_H

#include <stdint.h>

#define DELAY_LINE_LANES 2 /* the most values a packet holds */

enum { DELAY_FWD, DELAY_BWD }; /* the two directions (and buffer indices) */

typedef struct {
    int lanes;                            /* values per packet */
    int d_kind;                           /* built-in disturbance: index into its names */
    uint64_t rng[3];                      /* splitmix64 states: forward, backward, noise */
    double jit[2];                        /* extra delay drawn for the current point */
    int lost[2];                          /* the current point's packet is lost */
    double held[2][DELAY_LINE_LANES];     /* last delivered packet, kept while packets are lost */
    double noise;                         /* built-in noise disturbance at the current point */
} DelayLine;

struct Component;

/* check the channel's parameters (logging each bad one), clear the buffers and seed the
 * streams for packets of `lanes` values; 0 on success */
int delay_line_setup(struct Component *c, DelayLine *d, int lanes);
/* the packet delivered in direction `dir` at the current point; `now` is the packet being
 * sent at this point (a delay below one step interpolates towards it) */
void delay_line_delivered(const struct Component *c, const DelayLine *d, int dir,
                          const double *now, double *out);
/* the built-in disturbance d_b at the current point (added to the forward wave) */
double delay_line_disturbance(const struct Component *c, const DelayLine *d);
/* end the step from the current point by h: hold the packets delivered at this point (with
 * now_* as in delay_line_delivered), store the packets sent at this point, forget what no
 * future delay can reach, draw the next point; 0 on success (a step of size 0 delivers
 * nothing new) */
int delay_line_step(struct Component *c, DelayLine *d, double t, double h, const double *now_fwd,
                    const double *now_bwd, const double *sent_fwd, const double *sent_bwd);
/* a deserialised state (model_state_valid): 1 when d sends packets of `lanes` values (what
 * delay_line_setup gave it), its disturbance is the d_kind parameter's, its flags are 0 or 1
 * and the stored packets are whole (time, lanes) rows with finite, non-decreasing times;
 * else 0 after state_invalid */
int delay_line_state_valid(struct Component *c, const DelayLine *d, int lanes);

#endif
