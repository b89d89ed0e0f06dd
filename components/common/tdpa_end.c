/* telecosim: one end of a channel under the time-domain passivity approach (tdpa_end.h). */
#include "tdpa_end.h"

#include <math.h>

/* m and kappa of an end that sends s (tdpa_end.h) */
static void port_of(int wave, int side, double b, double s, double *m, double *kappa) {
    if (wave) {
        *m = 0.0;
        *kappa = 0.5;
    } else if (side == TDPA_LEFT) { /* s = v, x = f: f - b v is the incoming wave (force units) */
        *m = b * s;
        *kappa = 0.25 / b;
    } else { /* s = f, x = v: v + f/b is the incoming wave (velocity units) */
        *m = -s / b;
        *kappa = 0.25 * b;
    }
}

TdpaPoint tdpa_end_point(const TdpaEnd *e, int wave, int side, double b, double h, double s,
                         double x, double E_recv) {
    double m, kappa, raw, given, o;
    TdpaPoint q;
    port_of(wave, side, b, s, &m, &kappa);
    raw = h * kappa * (x - m) * (x - m);
    q.R = E_recv > e->R ? E_recv : e->R;
    if (!(h > 0.0)) {
        q.out = m; /* the first point: nothing can have been received yet */
    } else if (e->E_out + raw <= q.R) {
        q.out = x; /* idle */
    } else {
        double y = sqrt((q.R - e->E_out) / (h * kappa)); /* E_out <= R: the root is real */
        q.out = m + fmin(fmax(x - m, -y), y);
        while (e->E_out + h * kappa * (q.out - m) * (q.out - m) > q.R) q.out = nextafter(q.out, m);
    }
    given = h * kappa * (q.out - m) * (q.out - m);
    o = wave ? s : q.out + m;
    q.E_in = e->E_in + h * kappa * o * o;
    q.E_out = e->E_out + given;
    q.E_pc = e->E_pc + (raw - given);
    q.gamma = x != m ? (q.out - m) / (x - m) : 1.0;
    return q;
}

double tdpa_sent_energy(const TdpaEnd *e, int wave, double h, double s) {
    return wave ? e->E_in + h * 0.5 * s * s : e->E_in;
}

void tdpa_end_commit(TdpaEnd *e, const TdpaPoint *q) {
    e->E_in = q->E_in;
    e->E_out = q->E_out;
    e->R = q->R;
    e->E_pc = q->E_pc;
}

int tdpa_end_valid(const TdpaEnd *e) {
    return e->E_in >= 0.0 && e->E_out >= 0.0 && e->R >= e->E_out && e->E_pc >= 0.0 &&
           isfinite(e->E_in + e->E_out + e->R + e->E_pc);
}
