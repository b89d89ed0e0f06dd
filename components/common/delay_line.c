/* telecosim: the communication channel shared by DelayChannel and TdpaChannel (see
 * delay_line.h and docs/components.md, DelayChannel). */
#include <math.h>
#include <string.h>

#include "runtime.h"

#define SNAP 1e-9 /* interpolation weights this close to 0 or 1 return the stored sample exactly */

/* d_kind's item minus 1 (D_KIND_NONE .. D_KIND_NOISE of vr.h, in the same order) */
enum { D_NONE, D_STEP, D_SINE, D_NOISE, D_COUNT };
enum { NOISE = 2 }; /* the third random stream */

/* ------------------------------------------------------------------ random numbers */

static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* uniform in [0, 1) with 53 random bits */
static double uniform(uint64_t *state) { return (double)(splitmix64(state) >> 11) * 0x1.0p-53; }

/* draw the jitter, loss flags and noise of the coming communication point; only what is
 * switched on is drawn (each stream still depends on its seed alone) */
static void draw_point(const Component *c, DelayLine *d) {
    d->jit[DELAY_FWD] = R(jitter1) > 0.0 ? R(jitter1) * uniform(&d->rng[DELAY_FWD]) : 0.0;
    d->lost[DELAY_FWD] = R(loss1) > 0.0 && uniform(&d->rng[DELAY_FWD]) < R(loss1);
    d->jit[DELAY_BWD] = R(jitter2) > 0.0 ? R(jitter2) * uniform(&d->rng[DELAY_BWD]) : 0.0;
    d->lost[DELAY_BWD] = R(loss2) > 0.0 && uniform(&d->rng[DELAY_BWD]) < R(loss2);
    d->noise = d->d_kind == D_NOISE ? R(d_amplitude) * (2.0 * uniform(&d->rng[NOISE]) - 1.0) : 0.0;
}

/* ------------------------------------------------------------------ sample buffers */

/* time of stored packet k of n + 1: the n stored ones, then the current input */
static double sample_t(const Component *c, const DynBuf *b, int stride, size_t k) {
    return (size_t)stride * k < b->len ? b->data[(size_t)stride * k] : c->time;
}

/* lane `lane` of packet k (the current input `now` for k = n) */
static double sample_y(const DynBuf *b, int stride, size_t k, int lane, const double *now) {
    return (size_t)stride * k < b->len ? b->data[(size_t)stride * k + 1 + (size_t)lane] : now[lane];
}

/* the received packet at time tau = now - delay (0 before the first sample arrived) */
static void delayed(const Component *c, const DynBuf *b, int lanes, const double *now,
                    double delay, double *out) {
    const int stride = 1 + lanes;
    double tau = c->time - delay, t_lo, t_hi, w;
    size_t n = b->len / (size_t)stride, lo = 0, hi = n, pick;
    int i;
    if (!(delay > 0.0)) { /* no delay: the current input */
        for (i = 0; i < lanes; i++) out[i] = now[i];
        return;
    }
    if (n == 0) { /* at the first point any positive delay reaches before the start */
        for (i = 0; i < lanes; i++) out[i] = 0.0;
        return;
    }
    t_lo = sample_t(c, b, stride, 0);
    if (tau < t_lo) { /* before the first sample: within rounding of it, or nothing yet */
        int first = t_lo - tau <= SNAP * (sample_t(c, b, stride, 1) - t_lo);
        for (i = 0; i < lanes; i++) out[i] = first ? sample_y(b, stride, 0, i, now) : 0.0;
        return;
    }
    while (hi - lo > 1) { /* invariant: t[lo] <= tau < t[hi] (t[n] is the current time) */
        size_t mid = lo + (hi - lo) / 2;
        if (sample_t(c, b, stride, mid) <= tau) lo = mid;
        else hi = mid;
    }
    t_lo = sample_t(c, b, stride, lo);
    t_hi = sample_t(c, b, stride, hi);
    if (!(t_hi > t_lo)) pick = hi;
    else {
        w = (tau - t_lo) / (t_hi - t_lo);
        if (w <= SNAP) pick = lo;
        else if (w >= 1.0 - SNAP) pick = hi;
        else {
            for (i = 0; i < lanes; i++)
                out[i] = (1.0 - w) * sample_y(b, stride, lo, i, now) + w * sample_y(b, stride, hi, i, now);
            return;
        }
    }
    for (i = 0; i < lanes; i++) out[i] = sample_y(b, stride, pick, i, now);
}

/* forget the packets no delay from time t_next on can reach: keep the last one at or before
 * t_next - max_delay and one more before it; drop in halves so the cost is amortised O(1) */
static void drop_old(DynBuf *b, int stride, double t_next, double max_delay) {
    double oldest = t_next - max_delay;
    size_t n = b->len / (size_t)stride, lo = 0, hi = n;
    if (n == 0 || b->data[0] > oldest) return;
    while (hi - lo > 1) { /* invariant: t[lo] <= oldest < t[hi] (t[n] beyond the stored ones) */
        size_t mid = lo + (hi - lo) / 2;
        if (b->data[(size_t)stride * mid] <= oldest) lo = mid;
        else hi = mid;
    }
    if (lo > 1 && 2 * (lo - 1) >= n) buf_drop_front(b, (size_t)stride * (lo - 1));
}

/* ------------------------------------------------------------------ the channel */

int delay_line_setup(Component *c, DelayLine *d, int lanes) {
    int k, ok = check_nonneg(c, "T1", R(T1)) & check_nonneg(c, "T2", R(T2)) &
                check_nonneg(c, "jitter1", R(jitter1)) & check_nonneg(c, "jitter2", R(jitter2)) &
                check_range(c, "loss1", R(loss1), 0.0, 1.0) & check_range(c, "loss2", R(loss2), 0.0, 1.0);
    if (!ok) return 1;
    memset(d, 0, sizeof *d);
    d->lanes = lanes;
    d->d_kind = I(d_kind) - D_KIND_NONE; /* an item: fmi2SetInteger checks the range */
    for (k = 0; k < 3; k++) { /* stream k starts from the seed mixed with k */
        uint64_t s = (uint64_t)(int64_t)I(seed) + ((uint64_t)k << 32);
        d->rng[k] = splitmix64(&s);
    }
    buf_clear(&c->buf[DELAY_FWD]);
    buf_clear(&c->buf[DELAY_BWD]);
    draw_point(c, d);
    return 0;
}

void delay_line_delivered(const Component *c, const DelayLine *d, int dir, const double *now,
                          double *out) {
    int i;
    if (d->lost[dir]) {
        for (i = 0; i < d->lanes; i++) out[i] = d->held[dir][i];
        return;
    }
    delayed(c, &c->buf[dir], d->lanes, now, dir == DELAY_FWD ? R(T1) + d->jit[DELAY_FWD]
                                                             : R(T2) + d->jit[DELAY_BWD], out);
}

double delay_line_disturbance(const Component *c, const DelayLine *d) {
    double tau = c->time - R(d_start);
    if (tau < 0.0) return 0.0;
    switch (d->d_kind) {
    case D_STEP: return R(d_amplitude);
    case D_SINE: return R(d_amplitude) * sin(R(d_frequency) * tau);
    case D_NOISE: return d->noise;
    default: return 0.0;
    }
}

int delay_line_step(Component *c, DelayLine *d, double t, double h, const double *now_fwd,
                    const double *now_bwd, const double *sent_fwd, const double *sent_bwd) {
    const double *now[2] = {now_fwd, now_bwd}, *sent[2] = {sent_fwd, sent_bwd};
    double held[2][DELAY_LINE_LANES] = {{0.0}};
    int dir, i;
    if (!(h > 0.0)) return 0; /* a zero step delivers nothing new */
    for (dir = 0; dir < 2; dir++) delay_line_delivered(c, d, dir, now[dir], held[dir]);
    memcpy(d->held, held, sizeof held);
    for (dir = 0; dir < 2; dir++) {
        if (!buf_push(c, &c->buf[dir], c->time)) return 1;
        for (i = 0; i < d->lanes; i++)
            if (!buf_push(c, &c->buf[dir], sent[dir][i])) return 1;
    }
    drop_old(&c->buf[DELAY_FWD], 1 + d->lanes, t + h, R(T1) + R(jitter1));
    drop_old(&c->buf[DELAY_BWD], 1 + d->lanes, t + h, R(T2) + R(jitter2));
    draw_point(c, d);
    return 0;
}

int delay_line_state_valid(Component *c, const DelayLine *d, int lanes) {
    int dir;
    if (d->lanes != lanes)
        return state_invalid(c, "the channel sends %d values per packet, this one %d", d->lanes, lanes);
    if (d->d_kind != I(d_kind) - D_KIND_NONE)
        return state_invalid(c, "disturbance %d differs from the d_kind parameter's", d->d_kind);
    for (dir = 0; dir < 2; dir++) {
        const DynBuf *b = &c->buf[dir];
        size_t k, stride = 1 + (size_t)lanes;
        if ((unsigned)d->lost[dir] > 1 || !(d->jit[dir] >= 0.0) || !isfinite(d->jit[dir]))
            return state_invalid(c, "the jitter or loss drawn in direction %d is malformed", dir);
        if (b->len % stride != 0)
            return state_invalid(c, "buffer %d holds %zu values, not whole packets of %zu", dir,
                                 b->len, stride);
        for (k = 0; k < b->len; k += stride)
            if (!isfinite(b->data[k]) || (k && b->data[k] < b->data[k - stride]))
                return state_invalid(c, "buffer %d: the packet times are not finite and non-decreasing",
                                     dir);
    }
    return 1;
}
