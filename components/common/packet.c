/* telecosim: the datagram and one end of its UDP channel (see packet.h, docs/deploy.md). */
#include "packet.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netdb.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

static const unsigned char MAGIC[4] = {'T', 'C', 'S', 'L'};

/* ------------------------------------------------------------------ byte order */

static void put_u16(unsigned char *p, unsigned v) {
    p[0] = (unsigned char)(v & 0xFF);
    p[1] = (unsigned char)((v >> 8) & 0xFF);
}

static void put_u64(unsigned char *p, uint64_t v) {
    int k;
    for (k = 0; k < 8; k++) p[k] = (unsigned char)((v >> (8 * k)) & 0xFF);
}

static void put_f64(unsigned char *p, double x) {
    uint64_t v;
    memcpy(&v, &x, sizeof v); /* the IEEE 754 bits of x, then written little-endian */
    put_u64(p, v);
}

static unsigned get_u16(const unsigned char *p) { return (unsigned)p[0] | ((unsigned)p[1] << 8); }

static uint64_t get_u64(const unsigned char *p) {
    uint64_t v = 0;
    int k;
    for (k = 7; k >= 0; k--) v = (v << 8) | p[k];
    return v;
}

static double get_f64(const unsigned char *p) {
    uint64_t v = get_u64(p);
    double x;
    memcpy(&x, &v, sizeof x);
    return x;
}

/* ------------------------------------------------------------------ the datagram */

size_t packet_encode(const Packet *p, unsigned char *out) {
    int k;
    memcpy(out, MAGIC, 4);
    put_u16(out + 4, PACKET_VERSION);
    put_u16(out + 6, (unsigned)p->kind);
    put_u64(out + 8, p->hash);
    put_u64(out + 16, (uint64_t)p->seq);
    put_f64(out + 24, p->t_send);
    put_f64(out + 32, p->t_echo);
    put_f64(out + 40, p->t_held);
    put_u16(out + 48, (unsigned)p->n);
    memset(out + 50, 0, 6);
    for (k = 0; k < p->n; k++) put_f64(out + PACKET_HEADER_SIZE + 8 * k, p->values[k]);
    return PACKET_HEADER_SIZE + 8 * (size_t)p->n;
}

int packet_decode(const unsigned char *in, size_t size, Packet *p, char *why, size_t why_size) {
    int k;
    unsigned n;
    if (size < PACKET_HEADER_SIZE) {
        snprintf(why, why_size, "size %zu is below the header's %d bytes", size, PACKET_HEADER_SIZE);
        return -1;
    }
    if (memcmp(in, MAGIC, 4) != 0) {
        snprintf(why, why_size, "magic %02x%02x%02x%02x is not \"TCSL\" (not a telecosim packet)",
                 in[0], in[1], in[2], in[3]);
        return -1;
    }
    if (get_u16(in + 4) != PACKET_VERSION) {
        snprintf(why, why_size, "version %u is not %d", get_u16(in + 4), PACKET_VERSION);
        return -1;
    }
    n = get_u16(in + 48);
    if (size != PACKET_HEADER_SIZE + 8 * (size_t)n) {
        snprintf(why, why_size, "size %zu is not 56 + 8 n for n = %u (%zu)", size, n,
                 PACKET_HEADER_SIZE + 8 * (size_t)n);
        return -1;
    }
    for (k = 50; k < PACKET_HEADER_SIZE; k++)
        if (in[k] != 0) {
            snprintf(why, why_size, "reserved byte %d is %u, not 0 (a later version's flags)", k, in[k]);
            return -1;
        }
    p->kind = (int)get_u16(in + 6);
    if (p->kind < PACKET_HELLO || p->kind > PACKET_BYE) {
        snprintf(why, why_size, "kind %d is not 1 (HELLO), 2 (DATA) or 3 (BYE)", p->kind);
        return -1;
    }
    if (n > PACKET_MAX_VALUES) {
        snprintf(why, why_size, "n = %u values exceed the %d this build carries", n, PACKET_MAX_VALUES);
        return -1;
    }
    p->hash = get_u64(in + 8);
    p->seq = (int64_t)get_u64(in + 16);
    p->t_send = get_f64(in + 24);
    p->t_echo = get_f64(in + 32);
    p->t_held = get_f64(in + 40);
    p->n = (int)n;
    for (k = 0; k < p->n; k++) p->values[k] = get_f64(in + PACKET_HEADER_SIZE + 8 * k);
    return 0;
}

uint64_t packet_fnv1a64(const char *text) {
    uint64_t h = 14695981039346656037ULL;
    const unsigned char *s = (const unsigned char *)text;
    for (; *s; s++) {
        h ^= *s;
        h *= 1099511628211ULL;
    }
    return h;
}

double packet_clock(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------ the emulation */

static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void packet_emulation_draw(const PacketEmulation *e, int64_t seq, int *lost, double *extra) {
    uint64_t state = e->seed + ((uint64_t)seq + 1u) * 0x9E3779B97F4A7C15ULL;
    double u_loss = (double)(splitmix64(&state) >> 11) * 0x1.0p-53;
    double u_jitter = (double)(splitmix64(&state) >> 11) * 0x1.0p-53;
    *lost = e->loss > 0.0 && u_loss < e->loss;
    *extra = e->delay + e->jitter * u_jitter;
}

/* ------------------------------------------------------------------ the link */

void packet_link_init(PacketLink *link) {
    memset(link, 0, sizeof *link);
    link->fd = -1;
    link->last_rx = link->released_at = link->echo_send = link->echo_arrival = NAN;
    link->hello_send = link->hello_arrival = NAN;
    link->offset = link->rtt = NAN;
}

int packet_link_open(PacketLink *link, const char *peer_host, int peer_port, int local_port,
                     uint64_t hash, int n) {
    struct addrinfo hints, *found = NULL;
    struct sockaddr_in local;
    socklen_t len = sizeof local;
    int rc, flags;
    PacketEmulation emu = link->emu;
    packet_link_init(link);
    link->emu = emu;
    link->hash = hash;
    link->n = n;
    if (local_port < 0 || local_port > 65535 || peer_port < 0 || peer_port > 65535) {
        snprintf(link->error, sizeof link->error, "local_port %d or peer_port %d is not a UDP port "
                 "(0 .. 65535): set local_port and peer_port", local_port, peer_port);
        return -1;
    }
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    rc = getaddrinfo(peer_host, NULL, &hints, &found);
    if (rc != 0 || !found) {
        snprintf(link->error, sizeof link->error, "peer_host '%s' does not resolve to an IPv4 "
                 "address (%s): give the other half's IP address or a name this machine resolves",
                 peer_host, gai_strerror(rc));
        if (found) freeaddrinfo(found);
        return -1;
    }
    memcpy(&link->peer, found->ai_addr, sizeof link->peer);
    freeaddrinfo(found);
    link->fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (link->fd < 0) {
        snprintf(link->error, sizeof link->error, "no UDP socket: %s", strerror(errno));
        return -1;
    }
    memset(&local, 0, sizeof local);
    local.sin_family = AF_INET;
    local.sin_addr.s_addr = htonl(INADDR_ANY);
    local.sin_port = htons((uint16_t)local_port);
    if (bind(link->fd, (struct sockaddr *)&local, sizeof local) != 0) {
        int err = errno;
        if (err == EADDRINUSE)
            snprintf(link->error, sizeof link->error, "port %d in use (parameter local_port): another "
                     "program or another link holds it; stop it or choose another local_port",
                     local_port);
        else
            snprintf(link->error, sizeof link->error, "cannot bind port %d (parameter local_port): "
                     "%s", local_port, strerror(err));
        close(link->fd);
        link->fd = -1;
        return -1;
    }
    getsockname(link->fd, (struct sockaddr *)&local, &len);
    link->local_port = ntohs(local.sin_port);
    link->peer.sin_port = htons((uint16_t)(peer_port ? peer_port : link->local_port));
    snprintf(link->peer_name, sizeof link->peer_name, "%s:%d", peer_host,
             peer_port ? peer_port : link->local_port);
    /* connected to the peer: the kernel drops datagrams from any other address, so a stray
     * sender (another program, a half or a device port of an earlier run) cannot stop this end */
    if (connect(link->fd, (const struct sockaddr *)&link->peer, sizeof link->peer) != 0) {
        snprintf(link->error, sizeof link->error, "cannot address the peer %s (parameters peer_host, "
                 "peer_port): %s", link->peer_name, strerror(errno));
        close(link->fd);
        link->fd = -1;
        return -1;
    }
    flags = fcntl(link->fd, F_GETFL, 0);
    fcntl(link->fd, F_SETFL, flags | O_NONBLOCK);
    return 0;
}

int packet_link_send(PacketLink *link, int kind, int64_t seq, const double *values, int n) {
    unsigned char bytes[PACKET_MAX_SIZE];
    Packet p;
    double now = packet_clock();
    size_t size;
    p.kind = kind;
    p.hash = link->hash;
    p.seq = seq;
    p.t_send = now;
    /* a HELLO echoes the peer's HELLO (the handshake), DATA and BYE the peer's DATA (the clock) */
    p.t_echo = kind == PACKET_HELLO ? link->hello_send : link->echo_send;
    p.t_held = kind == PACKET_HELLO ? now - link->hello_arrival : now - link->echo_arrival; /* NaN: none */
    p.n = n;
    if (n) memcpy(p.values, values, (size_t)n * sizeof *values);
    size = packet_encode(&p, bytes);
    if (send(link->fd, bytes, size, 0) < 0 &&
        errno != ECONNREFUSED && errno != EAGAIN && errno != EWOULDBLOCK) {
        /* a peer not up yet (ICMP refused) or a full send buffer loses the packet, as the network may */
        snprintf(link->error, sizeof link->error, "sending to %s failed: %s", link->peer_name,
                 strerror(errno));
        return -1;
    }
    return 0;
}

/* the NTP sample of the DATA packet p released at t4 (RFC 5905, section 8: T1 = t_echo on this
 * clock, T2 = T3 - t_held and T3 = t_send on the peer's, T4 = t4 here): offset ((T2 - T1) + (T3 -
 * T4)) / 2, round trip (T4 - T1) - (T3 - T2); the sample of the smallest round trip is kept. T1 ..
 * T4 are all times of DATA packets at their release from the emulation (the network's delivery):
 * the echo p carries is of this end's DATA as the peer released it, and t4 is p's release here.
 * A HELLO or BYE, which the emulation does not hold back, takes no part: its round trip would be
 * the bare socket's, and an echo of it in DATA would pair an unemulated leg with an emulated one
 * (docs/deploy.md, "The clock offset"). */
static void estimate(PacketLink *link, const Packet *p, double t4) {
    double t1 = p->t_echo, t3 = p->t_send, t2 = t3 - p->t_held, rtt;
    if (!isfinite(t1) || !isfinite(t2) || !isfinite(t3)) return;
    rtt = (t4 - t1) - (t3 - t2);
    if (isnan(link->rtt) || rtt < link->rtt) {
        link->rtt = rtt;
        link->offset = ((t2 - t1) + (t3 - t4)) / 2.0;
    }
}

/* the DATA packet p (of the peer) is delivered at t: the echo and the estimate */
static void delivered(PacketLink *link, const Packet *p, double t) {
    link->echo_send = p->t_send;
    link->echo_arrival = t;
    estimate(link, p, t);
}

static void address_text(const struct sockaddr_in *a, char *out, size_t size) {
    char host[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
    snprintf(out, size, "%s:%u", host, ntohs(a->sin_port));
}

/* read one datagram if there is one: 1 (handled), 0 (none waiting), -1 (refused, error set) */
static int receive_one(PacketLink *link) {
    unsigned char bytes[PACKET_MAX_SIZE + 1];
    struct sockaddr_in from;
    socklen_t len = sizeof from;
    char why[160], sender[64];
    Packet p;
    double now;
    ssize_t got = recvfrom(link->fd, bytes, sizeof bytes, 0, (struct sockaddr *)&from, &len);
    if (got < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == ECONNREFUSED || errno == EINTR) return 0;
        snprintf(link->error, sizeof link->error, "receiving from %s failed: %s", link->peer_name,
                 strerror(errno));
        return -1;
    }
    now = packet_clock();
    address_text(&from, sender, sizeof sender);
    if (packet_decode(bytes, (size_t)got, &p, why, sizeof why) != 0) {
        snprintf(link->error, sizeof link->error, "a datagram from %s (peer %s) is refused: %s; both "
                 "ends must speak telecosim's packet version %d (docs/deploy.md)", sender,
                 link->peer_name, why, PACKET_VERSION);
        return -1;
    }
    if (p.hash != link->hash) {
        /* a HELLO is answered by BYE (no point sent) first, so that the peer refuses this end
         * as clearly (else it would wait out its connect_timeout and say that nobody answered) */
        if (p.kind == PACKET_HELLO) packet_link_send(link, PACKET_BYE, -1, NULL, 0);
        snprintf(link->error, sizeof link->error, "the peer at %s (%s) runs another configuration: "
                 "its identity hash %016llx differs from this end's %016llx; run both halves "
                 "written by one `telecosim split`", sender, link->peer_name,
                 (unsigned long long)p.hash, (unsigned long long)link->hash);
        return -1;
    }
    if (p.n != (p.kind == PACKET_DATA ? link->n : 0)) {
        snprintf(link->error, sizeof link->error, "a datagram from %s (peer %s) is refused: its %s "
                 "carries %d values, this end expects %d", sender, link->peer_name,
                 p.kind == PACKET_DATA ? "DATA" : "HELLO/BYE", p.n, p.kind == PACKET_DATA ? link->n : 0);
        return -1;
    }
    link->heard = 1;
    link->last_rx = now;
    if (p.kind == PACKET_DATA) {
        int k, finite = p.seq >= 0;
        for (k = 0; k < p.n; k++) finite = finite && isfinite(p.values[k]);
        if (!finite) {
            snprintf(link->error, sizeof link->error, "a DATA packet from %s (peer %s) is refused: "
                     "its seq %lld is negative or a value is not finite", sender, link->peer_name,
                     (long long)p.seq);
            return -1;
        }
    }
    if (p.kind == PACKET_HELLO) {
        int answer = isnan(p.t_echo); /* the peer has not heard this end yet */
        link->hello_send = p.t_send;
        link->hello_arrival = now;
        return answer ? (packet_link_send(link, PACKET_HELLO, 0, NULL, 0) == 0 ? 1 : -1) : 1;
    }
    if (p.kind == PACKET_BYE) {
        link->bye = 1;
        link->bye_seq = p.seq;
        return 1;
    }
    {
        int lost = 0;
        double extra = 0.0;
        packet_emulation_draw(&link->emu, p.seq, &lost, &extra);
        if (lost) return 1;
        if (link->queued == PACKET_QUEUE) {
            link->overflowed++; /* the queue is full: the packet is lost */
            return 1;
        }
        link->queue[link->queued].release = now + extra;
        link->queue[link->queued].p = p;
        link->queued++;
    }
    return 1;
}

/* the queued packet due first (the earliest release, the first to arrive among equal ones) */
static int first_due(const PacketLink *link) {
    int k, best = -1;
    for (k = 0; k < link->queued; k++)
        if (best < 0 || link->queue[k].release < link->queue[best].release) best = k;
    return best;
}

/* wait until a datagram arrives or `wait` s (an hour at the most) have passed; 0 or -1 */
static int wait_readable(PacketLink *link, double wait) {
    struct pollfd pfd;
    pfd.fd = link->fd;
    pfd.events = POLLIN;
    pfd.revents = 0;
    if (poll(&pfd, 1, wait < 3600.0 ? (int)ceil(wait * 1e3) : 3600000) < 0 && errno != EINTR) {
        snprintf(link->error, sizeof link->error, "waiting for %s failed: %s", link->peer_name,
                 strerror(errno));
        return -1;
    }
    return 0;
}

int packet_link_poll(PacketLink *link, double until, Packet *out) {
    for (;;) {
        double now, wait;
        int rc, next;
        while ((rc = receive_one(link)) == 1) {}
        if (rc < 0) return -1;
        now = packet_clock();
        next = first_due(link);
        if (next >= 0 && link->queue[next].release <= now) {
            *out = link->queue[next].p;
            link->released_at = link->queue[next].release;
            delivered(link, out, link->released_at);
            link->queued--;
            memmove(link->queue + next, link->queue + next + 1,
                    (size_t)(link->queued - next) * sizeof *link->queue); /* keeps the arrival order */
            return 1;
        }
        if (link->bye && next < 0) return 0; /* the peer has stopped: nothing more will come */
        wait = until - now;
        if (next >= 0 && link->queue[next].release - now < wait) wait = link->queue[next].release - now;
        if (!(wait > 0.0)) return 0;
        if (wait_readable(link, wait) != 0) return -1;
    }
}

int packet_link_hello(PacketLink *link, double timeout) {
    double start = packet_clock(), deadline = start + timeout, next = start;
    for (;;) {
        double now;
        int rc;
        while ((rc = receive_one(link)) == 1) {} /* a DATA packet that came first stays queued */
        if (rc < 0) return -1;
        if (link->heard) return 0;
        now = packet_clock();
        if (now >= deadline) {
            snprintf(link->error, sizeof link->error, "no peer at %s within %g s (connect_timeout): "
                     "start the other half (telecosim run of its config) or check peer_host and "
                     "peer_port", link->peer_name, timeout);
            return -1;
        }
        if (now >= next) {
            if (packet_link_send(link, PACKET_HELLO, 0, NULL, 0) != 0) return -1;
            next = now + PACKET_HELLO_EVERY;
        }
        if (wait_readable(link, (next < deadline ? next : deadline) - now) != 0) return -1;
    }
}

double packet_link_delay(const PacketLink *link, const Packet *p) {
    return link->released_at - (p->t_send - link->offset);
}

void packet_link_close(PacketLink *link, int64_t last_seq) {
    if (link->fd < 0) return;
    if (link->heard) packet_link_send(link, PACKET_BYE, last_seq, NULL, 0);
    close(link->fd);
    link->fd = -1;
}
