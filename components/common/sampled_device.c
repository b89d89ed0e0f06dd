/* telecosim: a mass behind a DAC, read by an encoder and a velocity estimate at the sample
 * instants (see sampled_device.h). */
#include <math.h>

#include "runtime.h"
#include "sampled_device.h"

#define TWO_PI 6.283185307179586476925286766559

#if VELOCITY_SAMPLED != DEVICE_SAMPLED || VELOCITY_DIFFERENCE != DEVICE_DIFFERENCE || \
    VELOCITY_FILTERED != DEVICE_FILTERED
#error "the velocity items of spec.toml must be sampled, difference, filtered in this order"
#endif

int device_setup(Component *c, Device *d, double m, double b, double x0, double v0) {
    if (!(check_positive(c, "f_c", R(f_c)) & check_nonneg(c, "counts_per_metre", R(counts_per_metre)) &
          check_nonneg(c, "f_max", R(f_max)) & check_nonneg(c, "T_s", R(T_s))))
        return 1;
    d->m = m;
    d->b = b;
    d->velocity = I(velocity); /* an item: fmi2SetInteger checks the range */
    d->f_c = R(f_c);
    d->cpm = R(counts_per_metre);
    d->f_max = R(f_max);
    d->T_s = R(T_s);
    d->x = x0;
    d->v = v0;
    d->f_act = d->x_meas = d->v_meas = d->since = d->samples = 0.0;
    return 0;
}

int device_options_set(Component *c, const char **name) {
    *name = I(velocity) != DEVICE_SAMPLED ? "velocity"
            : R(counts_per_metre) != 0.0  ? "counts_per_metre"
            : R(f_max) != 0.0             ? "f_max"
            : R(T_s) != 0.0               ? "T_s"
                                          : NULL;
    return *name != NULL;
}

/* the sample instant number d->samples, the next one to be taken */
static double next_instant(const Device *d, double t0) { return t0 + d->samples * d->T_s; }

int device_due(const Device *d, double t0, double t) {
    if (d->T_s == 0.0) return 1; /* every point; a point is left only by a step h > 0, which samples */
    return fabs(t - next_instant(d, t0)) <= DEVICE_SNAP * d->T_s;
}

/* the encoder: round half away from zero (C round), unbiased and odd: |error| <= 1/(2 cpm) */
static double encoder(const Device *d, double x) { return d->cpm > 0.0 ? round(x * d->cpm) / d->cpm : x; }

void device_measure(const Device *d, int due, double *x_meas, double *v_meas) {
    double x, rate, alpha, T;
    if (!due) {
        *x_meas = d->x_meas;
        *v_meas = d->v_meas;
        return;
    }
    x = encoder(d, d->x);
    *x_meas = x;
    if (d->velocity == DEVICE_SAMPLED || d->samples == 0.0) { /* k = 0: the initial velocity */
        *v_meas = d->v;
        return;
    }
    T = d->T_s > 0.0 ? d->T_s : d->since;
    rate = (x - d->x_meas) / T;
    if (d->velocity == DEVICE_DIFFERENCE) {
        *v_meas = rate;
        return;
    }
    alpha = -expm1(-TWO_PI * d->f_c * T);
    *v_meas = d->v_meas + alpha * (rate - d->v_meas);
}

void device_latch(Device *d, double x_meas, double v_meas, double f) {
    d->x_meas = x_meas;
    d->v_meas = v_meas;
    d->f_act = d->f_max > 0.0 ? fmin(fmax(f, -d->f_max), d->f_max) : f;
    d->since = 0.0;
    d->samples += 1.0;
}

double device_next_period(const Device *d, double h) { return d->T_s > 0.0 ? d->T_s : h; }

/* phi_1..phi_3 of z (series for small |z|, closed forms otherwise) */
static void phi123(double z, double *p1, double *p2, double *p3) {
    if (fabs(z) < 1.0) {
        /* phi_k(z) = sum_j z^j/(j+k)!, evaluated by Horner; 26 terms (z^0..z^25) reach rounding level */
        int k;
        double f[4] = {0.0, 0.0, 0.0, 0.0};
        for (k = 1; k <= 3; k++) {
            int j;
            double s = 0.0;
            for (j = 25; j >= 0; j--) s = 1.0 + s * z / (double)(j + k + 1);
            /* s = sum_j z^j k!/(j+k)!; divide by k! */
            f[k] = s / (k == 1 ? 1.0 : k == 2 ? 2.0 : 6.0);
        }
        *p1 = f[1];
        *p2 = f[2];
        *p3 = f[3];
    } else {
        double e = expm1(z);
        *p1 = e / z;
        *p2 = (e - z) / (z * z);
        *p3 = (e - z - 0.5 * z * z) / (z * z * z);
    }
}

/* The exact step of the linear mass (exponential integrator, a = b/m):
 *   v(h) = e^{-ah} v + h phi1(-ah) u0/m + h^2 phi2(-ah) u1/m
 *   x(h) = x + h phi1(-ah) v + h^2 phi2(-ah) u0/m + h^3 phi3(-ah) u1/m
 * with phi_k(z) = sum_j z^j / (j+k)!, finite and accurate for a = 0 (b = 0). */
int device_advance(Component *c, Device *d, double t0, double t, double h, double u0, double u1) {
    double z = -d->b / d->m * h, p1, p2, p3, g0 = u0 / d->m, g1 = u1 / d->m, v = d->v;
    if (d->T_s > 0.0) {
        double next = next_instant(d, t0);
        if (t + h > next + DEVICE_SNAP * d->T_s) {
            log_error(c, "fmi2DoStep: the step from t = %.17g by h = %g passes the sample instant "
                      "%.17g of T_s = %g: step to every sample instant (h a whole fraction of T_s)",
                      t, h, next, d->T_s);
            return 1;
        }
    }
    phi123(z, &p1, &p2, &p3);
    d->v = exp(z) * v + h * p1 * g0 + h * h * p2 * g1;
    d->x += h * p1 * v + h * h * p2 * g0 + h * h * h * p3 * g1;
    d->since += h;
    if (!isfinite(d->x) || !isfinite(d->v)) {
        log_error(c, "the state became non-finite at t = %g: forces too large", t + h);
        return 1;
    }
    return 0;
}

int device_state_valid(Component *c, const Device *d) {
    if (d->velocity != I(velocity))
        return state_invalid(c, "velocity estimate %d differs from the velocity parameter's", d->velocity);
    if (!(d->m > 0.0) || !(d->b >= 0.0) || !(d->f_c >= 0.0) || !(d->cpm >= 0.0) || !(d->f_max >= 0.0) ||
        !(d->T_s >= 0.0) || !isfinite(d->m + d->b + d->f_c + d->cpm + d->f_max + d->T_s))
        return state_invalid(c, "the device's mass, friction or options are out of their ranges");
    if (!(d->samples >= 0.0) || d->samples != floor(d->samples) || !isfinite(d->samples) ||
        !(d->since >= 0.0) || !isfinite(d->since))
        return state_invalid(c, "the device's sample count %g or time since a sample %g is malformed",
                             d->samples, d->since);
    return 1;
}
