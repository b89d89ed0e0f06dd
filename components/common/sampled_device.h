/* telecosim: a mass behind a zero-order-hold DAC, read by an encoder and a velocity estimate at
 * the sample instants: the physical haptic device (HSI scheme zoh) and the physical pd slave
 * (Teleoperator mode pd, scheme zoh). See docs/components.md ("The sampled device").
 *
 *   m xddot = u(t) - b xdot,   u = the caller's net force over a step: the DAC's held force
 *                              f_act and an external force, held or linear with its derivative
 *
 * Sample instants: t0 + i T_s (T_s > 0), every communication point (T_s = 0). At a sample the
 * encoder reads x_q = round(x cpm) / cpm (cpm = counts_per_metre > 0; x_q = x for cpm = 0), the
 * velocity estimate is updated, and the DAC latches f_act = clip(f, -f_max, f_max) (f_max > 0;
 * f_act = f for f_max = 0); between samples all three are held. Velocity estimates, with T the
 * sample period (T_s, or the step since the previous sample when T_s = 0):
 *   sampled:    v_k = xdot(t_k)                          (a tachometer)
 *   difference: v_k = d_k = (x_q,k - x_q,k-1) / T
 *   filtered:   v_k = v_k-1 + alpha (d_k - v_k-1),  alpha = 1 - exp(-2 pi f_c T)
 * and at the first sample (k = 0) v_0 = xdot(t0) for every estimate (it starts from the known
 * initial state).
 *
 * A component built with it declares the parameters velocity (items sampled, difference,
 * filtered: DEVICE_* below), f_c, counts_per_metre, f_max and T_s in its spec.toml. */
#ifndef TELECOSIM_SAMPLED_DEVICE_H
#define TELECOSIM_SAMPLED_DEVICE_H

/* the values of the velocity Enumeration (the items' order in the specs; model.c checks) */
#define DEVICE_SAMPLED 1
#define DEVICE_DIFFERENCE 2
#define DEVICE_FILTERED 3

/* a communication point within DEVICE_SNAP T_s of a sample instant is that instant */
#define DEVICE_SNAP 1e-6

typedef struct {
    double m, b;           /* mass, viscous friction */
    int velocity;          /* DEVICE_SAMPLED, DEVICE_DIFFERENCE or DEVICE_FILTERED */
    double f_c, cpm, f_max, T_s;
    double x, v;           /* the true motion at the current communication point */
    double f_act;          /* the DAC's force, held since the last sample */
    double x_meas, v_meas; /* the measurements of the last sample */
    double since;          /* time since the last sample */
    double samples;        /* samples taken (a whole number; double: no overflow) */
} Device;

struct Component;

/* read and check the sensor and DAC parameters (velocity, f_c, counts_per_metre, f_max, T_s),
 * set the mass, friction and initial state; 0 on success, nonzero after logging */
int device_setup(struct Component *c, Device *d, double m, double b, double x0, double v0);
/* nonzero when the sensor or DAC parameters differ from the ideal ones (velocity sampled,
 * counts_per_metre 0, f_max 0, T_s 0); *name is the first such parameter */
int device_options_set(struct Component *c, const char **name);
/* 1 when the communication point t is a sample instant not yet sampled (t0: the start time) */
int device_due(const Device *d, double t0, double t);
/* the measurements at the point: new ones when due, else those of the last sample */
void device_measure(const Device *d, int due, double *x_meas, double *v_meas);
/* take the sample: keep the measurements and latch the DAC's force f (clipped) */
void device_latch(Device *d, double x_meas, double v_meas, double f);
/* the period that a sample taken now opens, the step h following it: T_s, or h when T_s = 0 */
double device_next_period(const Device *d, double h);
/* advance over [t, t+h] with the net force u0 + u1 s (s in [0, h]); fmi2Error-worthy (nonzero
 * after logging) when the step would pass a sample instant or the state becomes non-finite */
int device_advance(struct Component *c, Device *d, double t0, double t, double h, double u0,
                   double u1);

/* a deserialised state (model_state_valid): 1 when d's velocity estimate is the velocity
 * parameter's, its options and mass are what device_setup accepts and its sample count is a
 * whole number >= 0; else 0 after state_invalid */
int device_state_valid(struct Component *c, const Device *d);

#endif
