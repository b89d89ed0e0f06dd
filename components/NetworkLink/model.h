/* NetworkLink: one end of the channel split over a network (model.c). */
#include "packet.h"
#include "tdpa_end.h"

typedef struct {
    PacketLink link;      /* the UDP end (fd -1: not connected) */
    int end;              /* TDPA_LEFT or TDPA_RIGHT */
    int nv;               /* values per packet: the wave, and the input energy under TDPA */
    int peer_steps;       /* the peer's delay_steps (peer_delay_steps, or 0: this end's) */
    long long k;          /* the current communication point */
    double h;             /* the step that ended at it (0 at the first point) */
    TdpaEnd obs;          /* this end's observer (tdpa != none) */
    int have;             /* a packet has been delivered */
    long long seq;        /* the delivered packet's point */
    double value, energy; /* its wave and the peer's input energy */
    double delay;         /* its one-way delay */
    double received, lost, stale; /* counts (doubles: a peer's seq cannot overflow them) */
    long long k_heard;    /* the point at which the peer was last heard */
    double *ring;         /* lockstep: slots of (seq, wave, energy) for the window of points */
    long long slots;
} ModelData;
