/* DelayChannel: forward/backward delays with jitter, packet loss and a disturbance (model.c). */
#include <stdint.h>

#define MODEL_NBUF 2 /* received samples (t, value) interleaved: buf[0] forward u_l, buf[1] backward v_r */

typedef struct {
    int d_kind;                     /* index into the disturbance names of model.c */
    uint64_t rng[3];                /* splitmix64 states: forward, backward, noise */
    double jit[2];                  /* extra delay drawn for the current point (fwd, bwd) */
    int lost[2];                    /* the current point's packet is lost (fwd, bwd) */
    double held[2];                 /* last delivered value, kept while packets are lost */
    double noise;                   /* built-in noise disturbance at the current point */
} ModelData;
