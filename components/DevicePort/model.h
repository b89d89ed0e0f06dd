/* DevicePort: the HSI's interface with the device behind a UDP socket (see model.c). */
#include <stdint.h>

#include "packet.h"

#define PORT_MEASURED 4 /* x_m, xdot_m, x_handle, xdot_handle */

typedef struct {
    PacketLink link;       /* the socket to the device (fd -1: closed) */
    int open;              /* the session is open: the device answered the HELLO */
    int terminated;        /* fmi2Terminate: a session not open is not opened any more */
    int fresh;             /* realtime: a step was sent since the answers were last read */
    int64_t sent;          /* commands sent: the seq of the next one */
    int64_t seq;           /* the point of the measurement held (0: t0; -1: none yet) */
    double measured[PORT_MEASURED];
    double missed;         /* realtime: points at which no new answer had arrived */
} ModelData;
