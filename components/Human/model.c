/* Human: operator arm impedance tracking an intended motion x_d(t),
 *
 *   f_h = K_h (x_d - x_m) + B_h (xdot_d - xdot_m) + m_h (xddot_d - xddot_m).
 *
 * x_d, xdot_d, xddot_d are analytic functions of time for every profile (csv: piecewise
 * linear, xddot_d = 0). multisine_grid puts its lines on the grid k df, so x_d is periodic
 * with period 1/df (mirrored by orchestrator.identify.grid_multisine). xddot_m is the importer's derivative of the input xdot_m when given,
 * else the backward difference (xdot_m - xdot_m_prev) / h_prev. See docs/components.md. */
#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime.h"

#define PI 3.14159265358979323846
#define MULTISINE_SAMPLES_PER_PERIOD 64.0
#define MULTISINE_MAX_SAMPLES 4194304.0
#define CSV_LINE_MAX 4096

/* the profile's item minus 1 (PROFILE_CONSTANT .. PROFILE_CSV of vr.h, in the same order) */
enum { P_CONSTANT, P_STEP, P_RAMP, P_SINE, P_CHIRP_LIN, P_CHIRP_LOG, P_MULTISINE, P_MULTISINE_GRID,
       P_CSV, P_COUNT };

/* ------------------------------------------------------------------ multisine */

/* frequency and Schroeder phase of component i = 1..n (multisine_grid: the line in buf[0]) */
static void multisine_component(const Component *c, int i, double *w, double *phase) {
    int n = I(n_sines);
    if (c->m.profile == P_MULTISINE_GRID) {
        *w = c->buf[0].data[i - 1];
    } else {
        double s = n > 1 ? (double)(i - 1) / (n - 1) : 0.0;
        *w = R(w0) * exp(s * log(R(w1) / R(w0)));
    }
    *phase = -PI * (double)i * (double)(i - 1) / n;
}

/* unit-amplitude sum of the components at tau, and its first two derivatives */
static void multisine_sum(const Component *c, double tau, double *x, double *dx, double *ddx) {
    int i;
    *x = *dx = *ddx = 0.0;
    for (i = 1; i <= I(n_sines); i++) {
        double w, phase, s, co;
        multisine_component(c, i, &w, &phase);
        s = sin(w * tau + phase);
        co = cos(w * tau + phase);
        *x += s;
        *dx += w * co;
        *ddx -= w * w * s;
    }
}

/* amplitude per component so that the peak over one period of w0 equals `amplitude` */
static double multisine_gain(const Component *c) {
    double window = 2.0 * PI / R(w0);
    double n = ceil(MULTISINE_SAMPLES_PER_PERIOD * R(w1) / R(w0));
    double peak = 0.0, k;
    if (n > MULTISINE_MAX_SAMPLES) n = MULTISINE_MAX_SAMPLES;
    for (k = 0.0; k <= n; k += 1.0) {
        double x, dx, ddx;
        multisine_sum(c, window * k / n, &x, &dx, &ddx);
        if (fabs(x) > peak) peak = fabs(x);
    }
    return peak > 0.0 ? R(amplitude) / peak : 0.0;
}

/* multisine_grid: the lines' frequencies (rad/s) into buf[0]; 0 after logging an error.
 * The band's ends are rounded to grid lines lo, hi; line i = 1..n is the log-spaced target
 * lo (hi/lo)^((i-1)/(n-1)) rounded to the nearest grid line, moved up to the line above its
 * predecessor when it would repeat it, and down so that the n - i lines above it still fit. */
static int grid_lines(Component *c) {
    int n = I(n_sines), i;
    double df = R(df), lo = floor(R(f_min) / df + 0.5), hi = floor(R(f_max) / df + 0.5), k = 0.0;
    DynBuf *lines = &c->buf[0];
    buf_clear(lines);
    if (lo < 1.0) {
        log_error(c, "parameter f_min = %.17g is invalid: it rounds to the grid line 0 Hz (df = %.17g "
                  "Hz); it must be >= df / 2", R(f_min), df);
        return 0;
    }
    if (hi - lo + 1.0 < n) {
        log_error(c, "parameter n_sines = %d is invalid: the band f_min..f_max = %.17g..%.17g Hz holds "
                  "only %.0f lines of the grid df = %.17g Hz", n, R(f_min), R(f_max), hi - lo + 1.0, df);
        return 0;
    }
    for (i = 1; i <= n; i++) {
        double s = n > 1 ? (double)(i - 1) / (n - 1) : 0.0;
        double target = floor(lo * exp(s * log(hi / lo)) + 0.5);
        k = fmin(fmax(target, i > 1 ? k + 1.0 : lo), hi - (n - i));
        if (!buf_push(c, lines, 2.0 * PI * (k * df))) return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ csv table */

/* a relative name is looked up in the FMU's resources folder first, then as given */
static FILE *open_csv(Component *c, char *used, size_t size) {
    const char *name = S(csv_file);
    FILE *f;
    if (name[0] != '/' && c->resources) {
        snprintf(used, size, "%s/%s", c->resources, name);
        f = fopen(used, "r");
        if (f) return f;
    }
    snprintf(used, size, "%s", name);
    return fopen(used, "r");
}

/* parse "number, number" (spaces allowed around both); 1 on success */
static int parse_row(const char *line, double *t, double *x) {
    char *end;
    errno = 0;
    *t = strtod(line, &end);
    if (end == line || errno) return 0;
    while (*end == ' ' || *end == '\t') end++;
    if (*end != ',') return 0;
    line = end + 1;
    *x = strtod(line, &end);
    if (end == line || errno) return 0;
    while (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n') end++;
    return *end == 0 && isfinite(*t) && isfinite(*x);
}

static int blank_or_comment(const char *line) {
    while (*line == ' ' || *line == '\t') line++;
    return *line == 0 || *line == '\n' || *line == '\r' || *line == '#';
}

/* a header is a first content line that starts with a letter or a quote */
static int looks_like_header(const char *line) {
    while (*line == ' ' || *line == '\t') line++;
    return (*line >= 'a' && *line <= 'z') || (*line >= 'A' && *line <= 'Z') || *line == '"';
}

/* read the table (t, x_d) into buf[0], buf[1]; 0 after logging an error */
static int load_csv(Component *c) {
    char path[4096], line[CSV_LINE_MAX];
    DynBuf *times = &c->buf[0], *values = &c->buf[1];
    int lineno = 0, first_content = 1, ok = 1;
    FILE *f;
    locale_t numeric, previous = (locale_t)0;
    buf_clear(times);
    buf_clear(values);
    if (!S(csv_file)[0]) {
        log_error(c, "parameter csv_file is empty: profile 'csv' needs a CSV file with columns t, x_d");
        return 0;
    }
    f = open_csv(c, path, sizeof path);
    if (!f) {
        log_error(c, "parameter csv_file = '%s': cannot open the file (looked in the FMU's resources "
                  "folder, then at the path as given)", S(csv_file));
        return 0;
    }
    /* strtod reads a decimal point whatever locale the importer set (this thread only) */
    numeric = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
    if (numeric) previous = uselocale(numeric);
    while (ok && fgets(line, sizeof line, f)) {
        double t, x;
        lineno++;
        if (!strchr(line, '\n') && !feof(f)) {
            log_error(c, "parameter csv_file = '%s': line %d is longer than %d characters", path,
                      lineno, CSV_LINE_MAX - 2);
            ok = 0;
        } else if (blank_or_comment(line)) {
            continue;
        } else if (parse_row(line, &t, &x)) {
            if (times->len && !(t > times->data[times->len - 1])) {
                log_error(c, "parameter csv_file = '%s': times must increase strictly, but t = %.17g "
                          "on line %d follows t = %.17g", path, t, lineno, times->data[times->len - 1]);
                ok = 0;
            } else {
                ok = buf_push(c, times, t) && buf_push(c, values, x);
            }
        } else if (!(first_content && looks_like_header(line))) {
            log_error(c, "parameter csv_file = '%s': line %d is malformed: expected two finite numbers "
                      "'t, x_d' separated by a comma", path, lineno);
            ok = 0;
        }
        first_content = 0;
    }
    if (numeric) {
        uselocale(previous);
        freelocale(numeric);
    }
    if (ok && ferror(f)) {
        log_error(c, "parameter csv_file = '%s': read error", path);
        ok = 0;
    }
    fclose(f);
    if (ok && times->len == 0) {
        log_error(c, "parameter csv_file = '%s': the file holds no data rows 't, x_d'", path);
        ok = 0;
    }
    return ok;
}

/* the table at tau: linear interpolation, held at its first/last value outside its range */
static void csv_eval(const Component *c, double tau, double *x, double *dx) {
    const DynBuf *times = &c->buf[0], *values = &c->buf[1];
    size_t lo = 0, hi = times->len - 1;
    *dx = 0.0;
    if (tau <= times->data[0]) {
        *x = values->data[0];
        return;
    }
    if (tau >= times->data[hi]) {
        *x = values->data[hi];
        return;
    }
    while (hi - lo > 1) { /* invariant: times[lo] < tau < times[hi] or tau == times[lo] */
        size_t mid = lo + (hi - lo) / 2;
        if (times->data[mid] <= tau) lo = mid;
        else hi = mid;
    }
    *dx = (values->data[hi] - values->data[lo]) / (times->data[hi] - times->data[lo]);
    *x = values->data[lo] + *dx * (tau - times->data[lo]);
}

/* ------------------------------------------------------------------ profiles */

/* phase, instantaneous frequency and its rate of a chirp at tau >= 0 (sine at w1 after) */
static void chirp_phase(const Component *c, int logarithmic, double tau, double *phase, double *w,
                        double *dw) {
    double D = R(duration), w0 = R(w0), w1 = R(w1);
    double s = tau < D ? tau : D;
    if (logarithmic) {
        double k = log(w1 / w0) / D;
        *w = w0 * exp(k * s);
        *phase = k != 0.0 ? w0 * expm1(k * s) / k : w0 * s;
        *dw = k * *w;
    } else {
        double rate = (w1 - w0) / D;
        *w = w0 + rate * s;
        *phase = w0 * s + 0.5 * rate * s * s;
        *dw = rate;
    }
    if (tau > D) {
        *phase += w1 * (tau - D);
        *dw = 0.0;
    }
}

/* intended motion relative to offset, at tau = t - t_start */
static void profile_eval(const Component *c, double tau, double *x, double *dx, double *ddx) {
    double A = R(amplitude);
    *x = *dx = *ddx = 0.0;
    if (c->m.profile == P_CSV) {
        csv_eval(c, tau, x, dx);
        return;
    }
    if (tau < 0.0) return;
    switch (c->m.profile) {
    case P_STEP:
        *x = A;
        break;
    case P_RAMP:
        if (tau < R(duration)) {
            *dx = A / R(duration);
            *x = *dx * tau;
        } else {
            *x = A;
        }
        break;
    case P_SINE: {
        double w = R(frequency);
        *x = A * sin(w * tau);
        *dx = A * w * cos(w * tau);
        *ddx = -w * w * *x;
        break;
    }
    case P_CHIRP_LIN:
    case P_CHIRP_LOG: {
        double phase, w, dw;
        chirp_phase(c, c->m.profile == P_CHIRP_LOG, tau, &phase, &w, &dw);
        *x = A * sin(phase);
        *dx = A * w * cos(phase);
        *ddx = A * (dw * cos(phase) - w * w * sin(phase));
        break;
    }
    case P_MULTISINE:
    case P_MULTISINE_GRID:
        multisine_sum(c, tau, x, dx, ddx);
        *x *= c->m.ms_gain;
        *dx *= c->m.ms_gain;
        *ddx *= c->m.ms_gain;
        break;
    default: /* P_CONSTANT */
        break;
    }
}

/* ------------------------------------------------------------------ hooks */

static int check_profile_parameters(Component *c) {
    int p = c->m.profile;
    int ok = 1;
    if (p == P_RAMP || p == P_CHIRP_LIN || p == P_CHIRP_LOG) ok &= check_positive(c, "duration", R(duration));
    if (p == P_SINE) ok &= check_nonneg(c, "frequency", R(frequency));
    if (p == P_CHIRP_LIN) ok &= check_nonneg(c, "w0", R(w0)) & check_nonneg(c, "w1", R(w1));
    if (p == P_CHIRP_LOG || p == P_MULTISINE) ok &= check_positive(c, "w0", R(w0)) & check_positive(c, "w1", R(w1));
    /* the grid's and the sines' own ranges, whatever the profile (spec.toml declares them:
     * the config validation refuses the same values) */
    ok &= check_positive(c, "df", R(df)) & check_positive(c, "f_min", R(f_min)) &
          check_positive(c, "f_max", R(f_max)) & check_nonneg(c, "rms", R(rms));
    if (I(n_sines) < 1) {
        log_error(c, "parameter n_sines = %d is invalid: it must be >= 1", I(n_sines));
        ok = 0;
    }
    if (p == P_MULTISINE_GRID && !(R(f_max) >= R(f_min))) {
        log_error(c, "parameter f_max = %.17g is invalid: it must be >= f_min = %.17g", R(f_max), R(f_min));
        ok = 0;
    }
    return ok;
}

int model_setup(Component *c) {
    int p;
    if (!(check_nonneg(c, "K_h", R(K_h)) & check_nonneg(c, "B_h", R(B_h)) & check_nonneg(c, "m_h", R(m_h))))
        return 1;
    p = I(profile) - PROFILE_CONSTANT; /* an item: fmi2SetInteger checks the range */
    memset(&c->m, 0, sizeof c->m);
    c->m.profile = p;
    if (!check_profile_parameters(c)) return 1;
    if (p == P_MULTISINE) c->m.ms_gain = multisine_gain(c);
    if (p == P_MULTISINE_GRID) {
        if (!grid_lines(c)) return 1;
        c->m.ms_gain = R(rms) * sqrt(2.0 / I(n_sines)); /* RMS of n equal sines on distinct lines */
    }
    if (p == P_CSV && !load_csv(c)) return 1;
    return 0;
}

int model_state_valid(Component *c) {
    const ModelData *m = &c->m;
    const DynBuf *first = &c->buf[0], *second = &c->buf[1];
    if (m->profile != I(profile) - PROFILE_CONSTANT)
        return state_invalid(c, "profile %d differs from the profile parameter's", m->profile);
    if ((unsigned)m->has_prev > 1 || (unsigned)m->cached > 1)
        return state_invalid(c, "a flag is neither 0 nor 1");
    if (m->profile == P_MULTISINE_GRID && (I(n_sines) < 1 || first->len != (size_t)I(n_sines)))
        return state_invalid(c, "the grid holds %zu lines for n_sines = %d", first->len, I(n_sines));
    if (m->profile == P_CSV && (first->len == 0 || second->len != first->len))
        return state_invalid(c, "the table holds %zu times and %zu positions (it needs as many, "
                             "at least one)", first->len, second->len);
    return 1;
}

int model_outputs(Component *c) {
    double x, dx, ddx, accel_m = 0.0;
    /* the profile depends on time only: evaluate it once per communication point, however
     * often a master's loop solver changes x_m and xdot_m there */
    if (!c->m.cached || c->m.cache_t != c->time) {
        profile_eval(c, c->time - R(t_start), &c->m.desired[0], &c->m.desired[1], &c->m.desired[2]);
        c->m.cache_t = c->time;
        c->m.cached = 1;
    }
    x = c->m.desired[0];
    dx = c->m.desired[1];
    ddx = c->m.desired[2];
    if (HAS_DER(xdot_m)) accel_m = DER(xdot_m);
    else if (c->m.has_prev) accel_m = (R(xdot_m) - c->m.v_prev) / c->m.h_prev;
    R(x_d) = R(offset) + x;
    R(xdot_d) = dx;
    R(f_h) = R(K_h) * (R(x_d) - R(x_m)) + R(B_h) * (dx - R(xdot_m)) + R(m_h) * (ddx - accel_m);
    return 0;
}

int model_step(Component *c, double t, double h) {
    (void)t;
    if (h > 0.0) { /* a zero step keeps the previous point for the backward difference */
        c->m.v_prev = R(xdot_m);
        c->m.h_prev = h;
        c->m.has_prev = 1;
    }
    return 0;
}
