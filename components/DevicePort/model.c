/* DevicePort: the HSI's interface (inputs f_m, f_h; outputs x_m, xdot_m, x_handle,
 * xdot_handle) with the device behind a UDP socket: a lab's driver, or `telecosim device-sim`
 * (the HSI model). See docs/deploy.md, "A device port", and docs/components.md.
 *
 * The exchange, in the version-1 packet (components/common/packet.h); seq is the point whose
 * values a packet holds, the port's points k = 0, 1, ... counting its fmi2DoSteps with h > 0
 * (its substeps in a fast group):
 *   port -> device HELLO [t0, the HSI's parameters]; device -> port HELLO (no values), then
 *   DATA seq 0: its measurement at t0;
 *   port -> device DATA seq k [t, h, f_m, f_h] (the command of point k, held over [t, t + h]);
 *   device -> port DATA seq k + 1: its measurement at t + h;
 *   BYE either way: the sender stops (the port's at fmi2FreeInstance or fmi2Reset).
 * Both ends hash the identity string (PROTOCOL, then the names of the three layouts) into every
 * packet, so a device that speaks another layout is refused at the HELLO.
 *
 * The session opens at the first point that needs the device (its first outputs), not in
 * fmi2ExitInitializationMode: the parameters are checked there (as the HSI checks them, with its
 * own code for the sensors and the DAC), the device is reached when the run starts; an instance
 * terminated before it ever needed the device does not reach for it (model_terminate).
 * mode lockstep: each step waits for its answer (peer_timeout); realtime: a step sends and goes
 * on, and the first output read of the next point takes the newest answer that has arrived
 * (the last one held when none has; older ones dropped). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "runtime.h"
#include "sampled_device.h"

#define PROTOCOL "DevicePort/1"
#define COMMAND "t,h,f_m,f_h"
#define MEASUREMENT "x_m,xdot_m,x_handle,xdot_handle"
#define PORT_COMMAND 4

static const char *NAMES_REAL[N_R + 1] = NAMES_R;
static const char *NAMES_INT[N_I + 1] = NAMES_I;
static const char *NAMES_BOOL[N_B + 1] = NAMES_B;
static const int CAUSES_REAL[N_R + 1] = CAUSALITY_R;
static const int CAUSES_INT[N_I + 1] = CAUSALITY_I;
static const int CAUSES_BOOL[N_B + 1] = CAUSALITY_B;

/* the port's own parameters; every other parameter is the device's (the HSI's) */
static int own_real(int vr) { return vr == VR_connect_timeout || vr == VR_peer_timeout; }
static int own_int(int vr) { return vr == VR_peer_port || vr == VR_local_port || vr == VR_mode; }

/* the device's parameters in the HELLO's order (Real, then Integer and Enumeration, then
 * Boolean; each in value-reference order) after t0: their count, values into v (may be NULL)
 * and names appended to the identity text (may be NULL) */
static int device_parameters(const Component *c, double *v, char *names, size_t size) {
    int k, n = 0;
#define ADD(value, name)                                                         \
    do {                                                                         \
        if (v) v[n] = (value);                                                   \
        if (names) snprintf(names + strlen(names), size - strlen(names), ",%s", (name)); \
        n++;                                                                     \
    } while (0)
    for (k = 0; k < N_R; k++)
        if (CAUSES_REAL[k] == CAUS_PARAMETER && !own_real(k)) ADD(c->r[k], NAMES_REAL[k]);
    for (k = 0; k < N_I; k++)
        if (CAUSES_INT[k] == CAUS_PARAMETER && !own_int(k)) ADD((double)c->i[k], NAMES_INT[k]);
    for (k = 0; k < N_B; k++)
        if (CAUSES_BOOL[k] == CAUS_PARAMETER) ADD((double)c->b[k], NAMES_BOOL[k]);
#undef ADD
    return n;
}

static uint64_t identity_hash(const Component *c) {
    char text[1024] = PROTOCOL " hello=t0";
    device_parameters(c, NULL, text, sizeof text);
    snprintf(text + strlen(text), sizeof text - strlen(text),
             " command=" COMMAND " measurement=" MEASUREMENT);
    return packet_fnv1a64(text);
}

static void close_session(Component *c) {
    ModelData *m = &c->m;
    packet_link_close(&m->link, m->sent > 0 ? m->sent - 1 : 0);
    m->open = 0;
}

int model_instantiate(Component *c) {
    packet_link_init(&c->m.link);
    return 0;
}

void model_free(Component *c) { close_session(c); }

void model_terminate(Component *c) { c->m.terminated = 1; }

int model_setup(Component *c) {
    Device checked;
    int ok = check_positive(c, "m_d", R(m_d)) & check_nonneg(c, "b_d", R(b_d)) &
             check_positive(c, "connect_timeout", R(connect_timeout)) &
             check_positive(c, "peer_timeout", R(peer_timeout)) &
             check_range(c, "peer_port", I(peer_port), 1, 65535) &
             check_range(c, "local_port", I(local_port), 0, 65535);
    if (!ok) return 1;
    if (device_setup(c, &checked, R(m_d), R(b_d), R(x0), R(v0)) != 0) return 1;
    if (I(scheme) != SCHEME_ZOH) {
        log_error(c, "parameter scheme = trapezoid is the idealised device, whose outputs depend on "
                  "the forces of the same point; a device behind a port answers a command after it "
                  "has held it: set scheme = zoh");
        return 1;
    }
    if (1 + device_parameters(c, NULL, NULL, 0) > PACKET_MAX_VALUES) {
        log_error(c, "the HSI's parameters do not fit a packet of %d values", PACKET_MAX_VALUES);
        return 1;
    }
    close_session(c); /* parameters changed after a session opened: the next point opens another */
    return 0;
}

int model_state_valid(Component *c) { return state_invalid(c, "a DevicePort has no FMU state"); }

/* a DATA packet of the device: its measurement at point p->seq, taken when newer than the one held */
static void take(ModelData *m, const Packet *p) {
    if (p->seq <= m->seq) return; /* stale: an older answer than the one held */
    m->seq = p->seq;
    memcpy(m->measured, p->values, sizeof m->measured);
}

static int link_failed(Component *c, const char *when) {
    log_error(c, "DevicePort %s: %s", when, c->m.link.error);
    return 1;
}

static int device_stopped(Component *c) {
    log_error(c, "the device at %s stopped (BYE after command %lld) while %lld commands were sent: "
              "its log says why (telecosim device-sim prints it)", c->m.link.peer_name,
              (long long)c->m.link.bye_seq, (long long)c->m.sent);
    return 1;
}

/* open the session: HELLO with [t0, the device's parameters] every PACKET_HELLO_EVERY until the
 * device answers and its measurement at t0 (DATA seq 0) has arrived, connect_timeout at most */
static int open_session(Component *c) {
    ModelData *m = &c->m;
    double hello[PACKET_MAX_VALUES], deadline, next;
    int n;
    hello[0] = c->start_time;
    n = 1 + device_parameters(c, hello + 1, NULL, 0);
    if (packet_link_open(&m->link, S(peer_host), I(peer_port), I(local_port), identity_hash(c),
                         PORT_MEASURED) != 0)
        return link_failed(c, "cannot open its socket");
    m->sent = 0;
    m->seq = -1;
    m->missed = 0.0;
    deadline = packet_clock() + R(connect_timeout);
    for (next = packet_clock();;) {
        Packet p;
        double now = packet_clock();
        int rc;
        if (now >= next) {
            if (packet_link_send(&m->link, PACKET_HELLO, 0, hello, n) != 0)
                return link_failed(c, "cannot reach the device");
            next = now + PACKET_HELLO_EVERY;
        }
        rc = packet_link_poll(&m->link, next < deadline ? next : deadline, &p);
        if (rc < 0)
            return link_failed(c, "refused the device's answer to its HELLO (a device speaks the "
                               "layout of docs/deploy.md, \"A device port\", and hashes its identity "
                               "string, as telecosim device-sim does)");
        if (m->link.bye) {
            log_error(c, "the device at %s refused the session (BYE in answer to the HELLO): its "
                      "log says why (telecosim device-sim prints it)", m->link.peer_name);
            return 1;
        }
        if (rc == 1 && p.seq == 0) {
            take(m, &p);
            m->open = 1;
            return 0;
        }
        if (packet_clock() >= deadline) {
            if (!m->link.heard)
                log_error(c, "no device at %s within %g s (connect_timeout): start it (telecosim "
                          "device-sim --port %d, or the lab's driver) or check peer_host and "
                          "peer_port", m->link.peer_name, R(connect_timeout), I(peer_port));
            else
                log_error(c, "the device at %s answered the HELLO but sent no measurement at t0 "
                          "(DATA seq 0) within %g s (connect_timeout)", m->link.peer_name,
                          R(connect_timeout));
            return 1;
        }
    }
}

/* realtime: take every answer that has arrived (the newest wins); a device silent for longer
 * than peer_timeout is a fault */
static int read_arrived(Component *c) {
    ModelData *m = &c->m;
    Packet p;
    int rc;
    int64_t before = m->seq;
    while ((rc = packet_link_poll(&m->link, 0.0, &p)) == 1) take(m, &p);
    if (rc < 0) return link_failed(c, "refused the device's answer");
    if (m->link.bye) return device_stopped(c);
    if (m->seq == before) {
        m->missed += 1.0;
        if (packet_clock() - m->link.last_rx > R(peer_timeout)) {
            log_error(c, "the device at %s is silent: nothing for %g s (peer_timeout) after %lld "
                      "commands", m->link.peer_name, packet_clock() - m->link.last_rx,
                      (long long)m->sent);
            return 1;
        }
    }
    return 0;
}

int model_outputs(Component *c) {
    ModelData *m = &c->m;
    if (!m->open && m->terminated) return 0; /* never reached its device: the start values stay */
    if (!m->open && open_session(c) != 0) return 1;
    if (m->fresh) {
        m->fresh = 0;
        if (read_arrived(c) != 0) return 1;
    }
    R(x_m) = m->measured[0];
    R(xdot_m) = m->measured[1];
    R(x_handle) = m->measured[2];
    R(xdot_handle) = m->measured[3];
    R(age) = (double)(m->sent - m->seq);
    R(missed) = m->missed;
    R(rtt) = isnan(m->link.rtt) ? 0.0 : m->link.rtt;
    return 0;
}

/* lockstep: wait for the answer to command k (the measurement of point k + 1), up to peer_timeout */
static int wait_answer(Component *c, int64_t k, double t) {
    ModelData *m = &c->m;
    double deadline = packet_clock() + R(peer_timeout);
    while (m->seq < k + 1) {
        Packet p;
        int rc = packet_link_poll(&m->link, deadline, &p);
        if (rc < 0) return link_failed(c, "refused the device's answer");
        if (m->link.bye) return device_stopped(c);
        if (rc == 1) {
            take(m, &p);
        } else if (packet_clock() >= deadline) {
            log_error(c, "the device at %s is silent: no answer to command %lld (t = %.17g) within "
                      "%g s (peer_timeout)", m->link.peer_name, (long long)k, t, R(peer_timeout));
            return 1;
        }
    }
    return 0;
}

int model_step(Component *c, double t, double h) {
    ModelData *m = &c->m;
    double command[PORT_COMMAND];
    int64_t k = m->sent;
    if (h == 0.0) return 0; /* no time passes: no command */
    command[0] = t;
    command[1] = h;
    command[2] = R(f_m);
    command[3] = R(f_h);
    if (packet_link_send(&m->link, PACKET_DATA, k, command, PORT_COMMAND) != 0)
        return link_failed(c, "cannot reach the device");
    m->sent = k + 1;
    if (I(mode) == MODE_LOCKSTEP) return wait_answer(c, k, t);
    m->fresh = 1;
    return 0;
}
