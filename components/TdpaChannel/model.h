/* TdpaChannel: the DelayChannel with the time-domain passivity approach at both ends (model.c). */
#include "delay_line.h"
#include "tdpa_end.h"

#define MODEL_NBUF 2 /* received packets (t, value, energy): buf[0] forward, buf[1] backward */

typedef struct {
    DelayLine line;  /* two lanes: the wave variable and the sender's E_in */
    int lanes;       /* the lanes item: LANES_WAVE or LANES_VELOCITY_FORCE (vr.h) */
    TdpaEnd end[2];  /* TDPA_LEFT: HSI side, TDPA_RIGHT: teleoperator side */
    double h;        /* the step that ended at the current point (0 at the first point) */
} ModelData;
