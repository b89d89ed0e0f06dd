/* NetworkLink: one end of the teleoperation channel, the other end in another process or on
 * another computer, joined by UDP datagrams of components/common/packet.h.
 *
 * The end sends what its side puts into the channel (end = left: u_l; right: v_r) in
 * fmi2DoStep from point k, as the DATA packet of seq k, and delivers what the peer sent (left:
 * v_l; right: u_r = the delivered wave + d, the DelayChannel's disturbance). No delivered value
 * depends on this end's own input: the loop is broken at the link, as in a deployment.
 *
 *   lockstep: at point k the peer's value of point k - N (N = delay_steps; 0 before point N, as
 *             the DelayChannel before its first sample), waited for up to peer_timeout: the
 *             split loop repeats one process's loop with a DelayChannel of T = N h.
 *   realtime: the packets as they arrive: the newest in sequence is delivered, a lost packet
 *             leaves the last value held, a packet older than the delivered one is stale and
 *             dropped; the optional emulation (emulate_delay, emulate_jitter, emulate_loss, seed)
 *             acts on what arrives.
 *
 * With tdpa = wave | velocity_force the end is the TdpaChannel's end (components/common/
 * tdpa_end.h) and its input energy E_in travels in the packet as a second value: E_out <= R at
 * every point, R the largest input energy of the peer delivered so far.
 *
 * The connection is made in fmi2ExitInitializationMode (the HELLO exchange, connect_timeout),
 * which compares the identity hashes of the ends: FNV-1a 64 of session, step, mode, both
 * directions' delay_steps (the left end's first), tdpa and the value count. fmi2FreeInstance
 * and fmi2Reset send BYE. A link holds the network, which no FMU state can capture: the spec
 * says can_get_fmu_state = false. See docs/components.md (NetworkLink) and docs/deploy.md. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime.h"

#define STRIDE 4 /* a lockstep slot: seq, wave, energy, delay */

static const char *const MODES[] = {"", "lockstep", "realtime"};
static const char *const TDPAS[] = {"", "none", "wave", "velocity_force"};

int model_instantiate(Component *c) {
    packet_link_init(&c->m.link);
    return 0;
}

void model_free(Component *c) {
    packet_link_close(&c->m.link, c->m.k - 1);
    free(c->m.ring);
    c->m.ring = NULL;
}

int model_setup(Component *c) {
    int ok = 1;
    ok &= check_positive(c, "step", R(step));
    ok &= check_positive(c, "b", R(b));
    ok &= check_positive(c, "connect_timeout", R(connect_timeout));
    ok &= check_positive(c, "peer_timeout", R(peer_timeout));
    ok &= check_nonneg(c, "emulate_delay", R(emulate_delay));
    ok &= check_nonneg(c, "emulate_jitter", R(emulate_jitter));
    ok &= check_range(c, "emulate_loss", R(emulate_loss), 0.0, 1.0);
    ok &= check_range(c, "peer_port", I(peer_port), 0, 65535);
    ok &= check_range(c, "local_port", I(local_port), 0, 65535);
    if (I(delay_steps) < 1) {
        log_error(c, "parameter delay_steps = %d is invalid: it must be >= 1 (a value reaches the "
                  "other end one step later at the soonest)", I(delay_steps));
        ok = 0;
    }
    if (I(peer_delay_steps) < 0) {
        log_error(c, "parameter peer_delay_steps = %d is invalid: it must be >= 1, the other end's "
                  "delay_steps (or 0: the same as this end's)", I(peer_delay_steps));
        ok = 0;
    }
    if (I(mode) == MODE_LOCKSTEP &&
        (R(emulate_delay) != 0.0 || R(emulate_jitter) != 0.0 || R(emulate_loss) != 0.0)) {
        log_error(c, "parameters emulate_delay, emulate_jitter, emulate_loss are for mode = realtime: "
                  "in lockstep every value of k - delay_steps is waited for; set them to 0 or the mode "
                  "to realtime");
        ok = 0;
    }
    if (ok && (R(emulate_delay) + R(emulate_jitter)) / R(step) > PACKET_QUEUE - 1) {
        log_error(c, "parameters emulate_delay + emulate_jitter = %g s hold back up to %.0f packets at "
                  "step %g s; the release queue holds %d: lower them", R(emulate_delay) + R(emulate_jitter),
                  ceil((R(emulate_delay) + R(emulate_jitter)) / R(step)) + 1, R(step), PACKET_QUEUE);
        ok = 0;
    }
    if (!ok) return 1;
    c->m.end = I(end) == END_LEFT ? TDPA_LEFT : TDPA_RIGHT;
    c->m.nv = I(tdpa) == TDPA_NONE ? 1 : 2;
    c->m.peer_steps = I(peer_delay_steps) ? I(peer_delay_steps) : I(delay_steps);
    return 0;
}

int model_start(Component *c) {
    ModelData *m = &c->m;
    char identity[1024];
    long long k;
    /* both directions' N, the left end's (what it waits for) first: the two ends' strings are
     * equal only when each waits for what the other expects it to */
    int left_steps = m->end == TDPA_LEFT ? I(delay_steps) : m->peer_steps;
    int right_steps = m->end == TDPA_LEFT ? m->peer_steps : I(delay_steps);
    snprintf(identity, sizeof identity, "%s;step=%.17g;mode=%s;delay_steps=%d,%d;tdpa=%s;values=%d",
             S(session), R(step), MODES[I(mode)], left_steps, right_steps, TDPAS[I(tdpa)], m->nv);
    m->link.emu.delay = R(emulate_delay);
    m->link.emu.jitter = R(emulate_jitter);
    m->link.emu.loss = R(emulate_loss);
    m->link.emu.seed = (uint64_t)(int64_t)I(seed);
    if (packet_link_open(&m->link, S(peer_host), I(peer_port), I(local_port),
                         packet_fnv1a64(identity), m->nv) != 0) {
        log_error(c, "fmi2ExitInitializationMode: %s", m->link.error);
        return 1;
    }
    if (I(mode) == MODE_LOCKSTEP) { /* the peer's packets reach N + N_peer - 1 past the one
                                       waited for (docs/components.md, NetworkLink) */
        m->slots = (long long)I(delay_steps) + m->peer_steps + 1;
        m->ring = malloc((size_t)m->slots * STRIDE * sizeof *m->ring);
        if (!m->ring) {
            log_error(c, "fmi2ExitInitializationMode: out of memory for %lld lockstep slots", m->slots);
            return 1;
        }
        for (k = 0; k < m->slots; k++) m->ring[k * STRIDE] = -1.0;
    }
    if (packet_link_hello(&m->link, R(connect_timeout)) != 0) {
        log_error(c, "fmi2ExitInitializationMode: %s", m->link.error);
        return 1;
    }
    log_event(c, "connected to %s from port %d (identity %016llx: %s)", m->link.peer_name,
              m->link.local_port, (unsigned long long)m->link.hash, identity);
    return 0;
}

/* the value this end sends and the one delivered to it, before its controller */
static void port_values(const Component *c, double *sent, double *incoming) {
    double x = c->m.have ? c->m.value : 0.0;
    *sent = c->m.end == TDPA_LEFT ? R(u_l) : R(v_r);
    *incoming = c->m.end == TDPA_LEFT ? x : x + R(d);
}

/* this end's TDPA point at the current point */
static TdpaPoint observe(const Component *c) {
    double s, x;
    port_values(c, &s, &x);
    return tdpa_end_point(&c->m.obs, I(tdpa) == TDPA_WAVE, c->m.end, R(b), c->m.h, s, x,
                          c->m.have ? c->m.energy : 0.0);
}

int model_outputs(Component *c) {
    double s, out;
    port_values(c, &s, &out);
    R(E_in) = R(E_out) = R(E_pc) = R(W) = 0.0;
    if (I(tdpa) != TDPA_NONE) {
        TdpaPoint q = observe(c);
        out = q.out;
        R(E_in) = q.E_in;
        R(E_out) = q.E_out;
        R(E_pc) = q.E_pc;
        R(W) = q.R - q.E_out;
    }
    R(v_l) = c->m.end == TDPA_LEFT ? out : 0.0;
    R(u_r) = c->m.end == TDPA_RIGHT ? out : 0.0;
    R(delay) = c->m.have && isfinite(c->m.delay) ? c->m.delay : 0.0; /* NaN: no offset yet */
    R(age) = c->m.have ? (double)(c->m.k - c->m.seq) : 0.0;
    R(received) = c->m.received;
    R(lost) = c->m.lost;
    R(stale) = c->m.stale;
    R(offset) = isnan(c->m.link.offset) ? 0.0 : c->m.link.offset;
    R(rtt) = isnan(c->m.link.rtt) ? 0.0 : c->m.link.rtt;
    return 0;
}

static void deliver(ModelData *m, long long seq, double value, double energy, double delay) {
    m->have = 1;
    m->seq = seq;
    m->value = value;
    m->energy = energy;
    m->delay = delay;
    m->received++;
}

/* realtime: the newest in sequence is delivered, an older one is stale */
static void take_realtime(ModelData *m, const Packet *p) {
    if (m->have && p->seq <= m->seq) {
        m->stale++;
        return;
    }
    m->lost += (double)(m->have ? p->seq - m->seq - 1 : p->seq); /* both >= 0: no overflow */
    deliver(m, p->seq, p->values[0], m->nv > 1 ? p->values[1] : 0.0, packet_link_delay(&m->link, p));
}

/* lockstep: keep p in its slot of the window [want, want + slots); 0 or 1 after logging */
static int take_lockstep(Component *c, const Packet *p, long long want) {
    ModelData *m = &c->m;
    double *slot = m->ring + (p->seq % m->slots) * STRIDE;
    if (p->seq < want || slot[0] == (double)p->seq) {
        m->stale++; /* a duplicate or an old one: already delivered */
        return 0;
    }
    if (p->seq >= want + m->slots) {
        log_error(c, "fmi2DoStep: the peer at %s sent its step %lld while this end waits for its step "
                  "%lld: it cannot be that far ahead in lock step (delay_steps = %d, the peer's %d); "
                  "run both halves written by one `telecosim split`", m->link.peer_name,
                  (long long)p->seq, want, I(delay_steps), m->peer_steps);
        return 1;
    }
    slot[0] = (double)p->seq;
    slot[1] = p->values[0];
    slot[2] = m->nv > 1 ? p->values[1] : 0.0;
    slot[3] = packet_link_delay(&m->link, p);
    return 0;
}

static void log_silent(Component *c, double t, const char *waiting) {
    ModelData *m = &c->m;
    log_error(c, "fmi2DoStep: the peer at %s is silent: nothing for %g s (peer_timeout) in the step "
              "to point %lld (t = %g s)%s; silent since point %lld (t = %g s); the rows so far are "
              "kept (check that the other half still runs)", m->link.peer_name, R(peer_timeout), m->k,
              t, waiting, m->k_heard, c->start_time + (double)m->k_heard * R(step));
}

/* lockstep: wait for the peer's packet of point want; 0 or 1 after logging */
static int receive_lockstep(Component *c, double t, long long want) {
    ModelData *m = &c->m;
    double *slot = m->ring + (want % m->slots) * STRIDE;
    while (slot[0] != (double)want) {
        Packet p;
        /* after the peer's BYE only what has already arrived can come */
        int rc = packet_link_poll(&m->link, m->link.bye ? 0.0 : m->link.last_rx + R(peer_timeout), &p);
        if (rc < 0) {
            log_error(c, "fmi2DoStep to point %lld (t = %g s): %s", m->k, t, m->link.error);
            return 1;
        }
        if (rc == 0 && m->link.bye) {
            log_error(c, "fmi2DoStep: the peer at %s stopped (BYE after its step %lld) before sending "
                      "its step %lld, needed at point %lld (t = %g s); run both halves to the same stop "
                      "time", m->link.peer_name, (long long)m->link.bye_seq, want, m->k, t);
            return 1;
        }
        if (rc == 0) {
            char waiting[96];
            snprintf(waiting, sizeof waiting, " waiting for its step %lld", want);
            log_silent(c, t, waiting);
            return 1;
        }
        m->k_heard = m->k;
        if (take_lockstep(c, &p, want) != 0) return 1;
    }
    deliver(m, want, slot[1], slot[2], slot[3]);
    slot[0] = -1.0;
    return 0;
}

/* realtime: take what has arrived; 0 or 1 after logging */
static int receive_realtime(Component *c, double t) {
    ModelData *m = &c->m;
    Packet p;
    int rc;
    while ((rc = packet_link_poll(&m->link, 0.0, &p)) == 1) {
        m->k_heard = m->k;
        take_realtime(m, &p);
    }
    if (rc < 0) {
        log_error(c, "fmi2DoStep to point %lld (t = %g s): %s", m->k, t, m->link.error);
        return 1;
    }
    if (!m->link.bye && packet_clock() - m->link.last_rx > R(peer_timeout)) {
        log_silent(c, t, "");
        return 1;
    }
    return 0;
}

int model_step(Component *c, double t, double h) {
    ModelData *m = &c->m;
    double sent[2] = {0.0, 0.0}, incoming;
    if (!(h > 0.0)) return 0; /* a zero step sends and changes nothing */
    if (fabs(h - R(step)) > 1e-9 * R(step)) {
        log_error(c, "fmi2DoStep: step %g s differs from the link's step parameter %g s: set step to "
                  "the simulation's step in both halves", h, R(step));
        return 1;
    }
    port_values(c, &sent[0], &incoming);
    if (I(tdpa) != TDPA_NONE) {
        TdpaPoint q = observe(c);
        tdpa_end_commit(&m->obs, &q);
        sent[1] = q.E_in;
    }
    if (packet_link_send(&m->link, PACKET_DATA, m->k, sent, m->nv) != 0) {
        log_error(c, "fmi2DoStep to point %lld (t = %g s): %s", m->k, t, m->link.error);
        return 1;
    }
    m->h = h;
    m->k++;
    if (I(mode) == MODE_REALTIME) return receive_realtime(c, t + h);
    return m->k >= I(delay_steps) ? receive_lockstep(c, t + h, m->k - I(delay_steps)) : 0;
}
