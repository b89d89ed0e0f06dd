/* telecosim: the datagram of a component split over a network, and one end of its UDP channel
 * (shared by NetworkLink and DevicePort; docs/deploy.md, "The packet" and "The link").
 *
 * The datagram (version 1): little-endian, no padding, written and read byte by byte:
 *
 *   offset size field
 *    0     4    magic    "TCSL"
 *    4     2    version  uint16, 1
 *    6     2    kind     uint16: 1 HELLO, 2 DATA, 3 BYE
 *    8     8    hash     uint64: FNV-1a 64 of the sender's identity string
 *   16     8    seq      int64: DATA: the sender's communication point; HELLO 0; BYE the last one
 *   24     8    t_send   float64: the sender's CLOCK_MONOTONIC at sending, s
 *   32     8    t_echo   float64: t_send of the peer's packet the sender received last (NaN: none):
 *                         HELLO: of the peer's HELLO; DATA and BYE: of the peer's DATA
 *   40     8    t_held   float64: from that packet's delivery (DATA: its release from the
 *                         emulation) to this send, s (NaN: none)
 *   48     2    n        uint16: number of values (a NetworkLink's HELLO and BYE: 0; a
 *                         DevicePort's HELLO: its device's parameters, docs/deploy.md)
 *   50     6    reserved zero
 *   56     8n   values   float64[n]
 *
 * One end (PacketLink) binds a local UDP port (IPv4, non-blocking), sends to its peer, refuses
 * every datagram that is not a version-1 packet of its peer's identity with n values, answers the
 * peer's HELLO, estimates the clock offset and round trip as NTP does (RFC 5905, section 8) with
 * the minimum filter (the sample of the smallest round trip seen) from DATA packets only, timed
 * at their release from the emulation on both ends, and can emulate a worse
 * network on what arrives: an added delay, a uniform jitter and a loss probability, drawn per
 * DATA packet from its seq and a seed (same seed, same draws), released from a bounded queue in
 * the order of their release times.
 *
 * Every function that can fail returns nonzero (or -1) with a one-line message in link->error
 * that names the peer or the parameter and the fix. */
#ifndef TELECOSIM_PACKET_H
#define TELECOSIM_PACKET_H

#include <netinet/in.h>
#include <stddef.h>
#include <stdint.h>

#define PACKET_VERSION 1
#define PACKET_HEADER_SIZE 56
#define PACKET_MAX_VALUES 16                                   /* the most values this code carries */
#define PACKET_MAX_SIZE (PACKET_HEADER_SIZE + 8 * PACKET_MAX_VALUES)
#define PACKET_QUEUE 1024      /* the emulation's release queue: packets held back at once */
#define PACKET_HELLO_EVERY 0.02 /* s between the HELLOs of the handshake */

enum { PACKET_HELLO = 1, PACKET_DATA = 2, PACKET_BYE = 3 };

typedef struct {
    int kind;
    uint64_t hash;
    int64_t seq;
    double t_send, t_echo, t_held;
    int n;
    double values[PACKET_MAX_VALUES];
} Packet;

/* the datagram of p (p->n <= PACKET_MAX_VALUES) into out (PACKET_MAX_SIZE bytes); its size */
size_t packet_encode(const Packet *p, unsigned char *out);
/* the packet in the `size` bytes of in: 0, or -1 with why (a phrase: "size 60 is not 56 + 8 n
 * for n = 1") when the size, magic, version, kind or reserved bytes are wrong; the hash and n are
 * the receiver's to check (packet_link_poll does) */
int packet_decode(const unsigned char *in, size_t size, Packet *p, char *why, size_t why_size);
/* FNV-1a 64 of the bytes of text (Fowler, Noll, Vo: offset basis 14695981039346656037, prime
 * 1099511628211) */
uint64_t packet_fnv1a64(const char *text);
/* CLOCK_MONOTONIC, s */
double packet_clock(void);

/* the receive-side emulation (all 0: none) */
typedef struct {
    double delay, jitter, loss; /* s added to every DATA packet, s of uniform jitter, probability */
    uint64_t seed;
} PacketEmulation;

/* the emulation's draws for the DATA packet seq: *lost, and its extra delay (delay + jitter u)
 * with u uniform in [0, 1): u_loss, u_jitter = the first two splitmix64 outputs (53 bits each)
 * from the state seed + (seq + 1) 0x9E3779B97F4A7C15 (docs/deploy.md repeats it for tests) */
void packet_emulation_draw(const PacketEmulation *e, int64_t seq, int *lost, double *extra);

typedef struct {
    double release; /* local clock at which the packet is delivered */
    Packet p;
} PacketPending;

typedef struct {
    int fd;                         /* -1: closed */
    struct sockaddr_in peer;
    char peer_name[96];             /* "host:port" as the user wrote it */
    int local_port;                 /* the port bound (the OS's choice when 0 was asked) */
    uint64_t hash;                  /* this end's identity */
    int n;                          /* values in the peer's DATA packets */
    int heard;                      /* a packet of the peer has arrived */
    int bye;                        /* the peer sent BYE after its point bye_seq */
    int64_t bye_seq;
    double last_rx;                 /* local clock of the last packet's arrival (NaN: none) */
    double released_at;             /* release time of the DATA packet packet_link_poll gave last */
    double echo_send, echo_arrival; /* t_send and release time of that packet (NaN: none) */
    double hello_send, hello_arrival; /* t_send and arrival of the peer's last HELLO (NaN: none) */
    double offset, rtt;             /* the estimate of the smallest round trip of DATA packets
                                       (NaN: none yet): offset = peer clock - local clock */
    PacketEmulation emu;
    PacketPending queue[PACKET_QUEUE];
    int queued;
    int overflowed;                 /* packets the full queue dropped */
    char error[768];
} PacketLink;

/* mark link closed (before any other call) */
void packet_link_init(PacketLink *link);
/* bind local_port (0: a free port the OS picks) on every interface and resolve the peer
 * (peer_port 0: this end's own port, the link looped back to itself); hash: this end's identity,
 * n: the values of the peer's DATA packets; 0 or -1 (error names local_port or peer_host) */
int packet_link_open(PacketLink *link, const char *peer_host, int peer_port, int local_port,
                     uint64_t hash, int n);
/* send HELLOs every PACKET_HELLO_EVERY until the peer is heard, at most `timeout` s; 0 or -1 */
int packet_link_hello(PacketLink *link, double timeout);
/* send a packet of `kind` with seq and n values; 0 or -1 */
int packet_link_send(PacketLink *link, int kind, int64_t seq, const double *values, int n);
/* read what has arrived, waiting until the local clock `until` at the most (<= now: do not
 * wait), and release the next DATA packet that is due into *out: 1, 0 when none is due by then
 * (at once when the peer has sent BYE and nothing is queued), -1 on a refused datagram or a
 * socket error. HELLOs are answered, BYE sets bye. */
int packet_link_poll(PacketLink *link, double until, Packet *out);
/* the one-way delay of the DATA packet packet_link_poll gave last: its release time - (t_send -
 * offset), NaN before an estimate (the first round trip of DATA packets) */
double packet_link_delay(const PacketLink *link, const Packet *p);
/* send BYE with last_seq (the last DATA point sent, -1: none) when the peer was heard, and
 * close; a closed link is left alone */
void packet_link_close(PacketLink *link, int64_t last_seq);

#endif
