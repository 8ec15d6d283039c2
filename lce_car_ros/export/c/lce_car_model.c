/* lce_car_model.c: one step of the paper's rk4 scheme; see lce_car_model.h.
 *
 * Each function names the Python function of lce_car_ros/core/model.py or
 * core/solvers/rk4.py whose operations it repeats in the same order.
 */
#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif
#include <math.h>

#include "lce_car_model.h"

#define LCE_TWO_PI (2.0 * 3.141592653589793) /* model.TWO_PI = 2.0 * math.pi */

double lce_py_mod(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0)) m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

/* model.zone_position */
static double zone_position(double theta, double phase) {
    double psi = lce_py_mod(theta + phase, LCE_TWO_PI);
    return psi < LCE_TWO_PI ? psi : 0.0;
}

/* model.phased_gravity_torque */
static double phased_gravity_torque(double theta, const double *x, const double *phases, int n, double half_zone,
                                    double gravity) {
    double total = 0.0;
    for (int i = 0; i < n; i++) total += cos(half_zone - theta - phases[i]) * x[i];
    return gravity * total;
}

/* model.damping_coefficient */
static double damping_coefficient(const double *x, int n, const lce_params *p) {
    double total = 0.0;
    for (int i = 0; i < n; i++) {
        double r = x[i] + p->offset;
        total += r * r;
    }
    return p->damping * total;
}

/* model.sliding_rates */
static void sliding_rates(double omega, double direction, double drive, double damp, double inertia, double stiction,
                          double *a, double *p_, double *q, double *r) {
    *a = (drive - damp * omega - stiction * direction) / inertia;
    *p_ = drive * omega;
    *q = damp * omega * omega;
    *r = stiction * direction * omega;
}

/* Python's max(0.0, s) then min(1.0, .): the first argument unless the second is larger (smaller). */
static double clamp_unit(double s) {
    double lo = 0.0;
    if (s > lo) lo = s;
    double hi = 1.0;
    if (lo < hi) hi = lo;
    return hi;
}

/* model.hermite_stop: the fraction of the step at which the Hermite cubic's slope is zero, and theta there. */
static double hermite_stop(double theta0, double omega0, double theta1, double omega1, double h, double *theta_out) {
    double s = omega0 != omega1 ? omega0 / (omega0 - omega1) : 1.0;
    double a = 6.0 * (theta0 - theta1) + 3.0 * h * (omega0 + omega1);
    double b = 6.0 * (theta1 - theta0) - h * (4.0 * omega0 + 2.0 * omega1);
    double c = h * omega0;
    for (int it = 0; it < 4; it++) {
        double f = (a * s + b) * s + c;
        double df = 2.0 * a * s + b;
        if (df == 0.0) break;
        double step = f / df;
        s -= step;
        if (fabs(step) < 1e-15) break;
    }
    s = clamp_unit(s);
    double s2 = s * s;
    double s3 = s2 * s;
    *theta_out = (2 * s3 - 3 * s2 + 1) * theta0 + (s3 - 2 * s2 + s) * h * omega0 + (-2 * s3 + 3 * s2) * theta1 +
                 (s3 - s2) * h * omega1;
    return s;
}

void lce_step_size_init(lce_step_size *s, double h) {
    s->h = h;
    s->half_h = 0.5 * h;
    s->sixth_h = h / 6.0;
    s->decay_half = exp(-0.5 * h);
    s->decay_full = exp(-h);
}

/* rk4.rk4_kernel's set-up */
void lce_state_init(lce_state *st, const lce_params *p, double theta_init, double omega_init) {
    int n = p->n;
    st->n = n;
    for (int i = 0; i < n; i++) {
        st->phases[i] = LCE_TWO_PI * i / n; /* model.tube_phase */
        st->temps[i] = 0.0;
        st->lit[i] = zone_position(theta_init, st->phases[i]) <= p->zone;
    }
    st->theta = theta_init;
    st->omega = omega_init;
    st->w_drive = st->w_damp = st->w_roll = 0.0;
    st->direction = omega_init >= 0.0 ? 1.0 : -1.0;
    st->moving = omega_init != 0.0;
}

/* One pass of rk4._advance's loop. At k = 0 it recomputes the zones that lce_state_init set from
 * the same theta and zone (the same values); at k > 0 _advance sets them the same way. */
int lce_step(lce_state *st, const lce_params *p, const lce_step_size *s) {
    const int n = st->n;
    const double zone = p->zone, half_zone = 0.5 * zone, t0_lit = p->t0_lit, gain = p->gain;
    const double gravity = p->gravity, inertia = p->inertia, stiction = p->stiction;
    const double h = s->h, half_h = s->half_h, sixth_h = s->sixth_h;
    const double decay_half = s->decay_half, decay_full = s->decay_full;
    double target[LCE_MAX_TUBES], x0[LCE_MAX_TUBES], xh[LCE_MAX_TUBES], x1[LCE_MAX_TUBES];
    double theta = st->theta, omega = st->omega, direction = st->direction;
    int moving = st->moving, flags = 0;

    for (int i = 0; i < n; i++) {
        int now_lit = zone_position(theta, st->phases[i]) <= zone;
        if (now_lit != st->lit[i]) {
            st->lit[i] = now_lit;
            flags |= LCE_STEP_ZONE_CHANGED;
        }
    }
    for (int i = 0; i < n; i++) {
        double temp = st->temps[i];
        target[i] = st->lit[i] ? t0_lit : 0.0;
        x0[i] = gain * temp;
        xh[i] = gain * (target[i] + (temp - target[i]) * decay_half);
        x1[i] = gain * (target[i] + (temp - target[i]) * decay_full);
    }

    if (!moving) {
        double drive = phased_gravity_torque(theta, x0, st->phases, n, half_zone, gravity);
        if (fabs(drive) > stiction) {
            moving = 1;
            direction = drive > 0.0 ? 1.0 : -1.0;
            flags |= LCE_STEP_STARTED;
        }
    }

    if (moving) {
        double a1, p1, q1, r1, a2, p2, q2, r2, a3, p3, q3, r3, a4, p4, q4, r4;
        double damp_0 = damping_coefficient(x0, n, p);
        double damp_h = damping_coefficient(xh, n, p);
        double damp_1 = damping_coefficient(x1, n, p);
        double om1 = omega;
        double drive1 = phased_gravity_torque(theta, x0, st->phases, n, half_zone, gravity);
        sliding_rates(om1, direction, drive1, damp_0, inertia, stiction, &a1, &p1, &q1, &r1);
        double om2 = omega + half_h * a1;
        double drive2 = phased_gravity_torque(theta + half_h * om1, xh, st->phases, n, half_zone, gravity);
        sliding_rates(om2, direction, drive2, damp_h, inertia, stiction, &a2, &p2, &q2, &r2);
        double om3 = omega + half_h * a2;
        double drive3 = phased_gravity_torque(theta + half_h * om2, xh, st->phases, n, half_zone, gravity);
        sliding_rates(om3, direction, drive3, damp_h, inertia, stiction, &a3, &p3, &q3, &r3);
        double om4 = omega + h * a3;
        double drive4 = phased_gravity_torque(theta + h * om3, x1, st->phases, n, half_zone, gravity);
        sliding_rates(om4, direction, drive4, damp_1, inertia, stiction, &a4, &p4, &q4, &r4);
        double theta_new = theta + sixth_h * (om1 + 2.0 * om2 + 2.0 * om3 + om4);
        double omega_new = omega + sixth_h * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        double d_drive = sixth_h * (p1 + 2.0 * p2 + 2.0 * p3 + p4);
        double d_damp = sixth_h * (q1 + 2.0 * q2 + 2.0 * q3 + q4);
        double d_roll = sixth_h * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
        if (direction * omega_new <= 0.0) {
            double theta_stop;
            double frac = hermite_stop(theta, omega, theta_new, omega_new, h, &theta_stop);
            theta = theta_stop;
            omega = 0.0;
            st->w_drive += frac * d_drive;
            st->w_damp += frac * d_damp;
            st->w_roll += frac * d_roll;
            moving = 0;
            flags |= LCE_STEP_STOPPED;
        } else {
            theta = theta_new;
            omega = omega_new;
            st->w_drive += d_drive;
            st->w_damp += d_damp;
            st->w_roll += d_roll;
        }
    }

    for (int i = 0; i < n; i++) st->temps[i] = target[i] + (st->temps[i] - target[i]) * decay_full;

    st->theta = theta;
    st->omega = omega;
    st->direction = direction;
    st->moving = moving;
    return flags;
}

/* model.gravity_torque at the state (x_i = gain T_i) */
double lce_driving_torque(const lce_state *st, const lce_params *p) {
    double x[LCE_MAX_TUBES];
    for (int i = 0; i < st->n; i++) x[i] = p->gain * st->temps[i];
    return phased_gravity_torque(st->theta, x, st->phases, st->n, 0.5 * p->zone, p->gravity);
}

/* -model.damping_coefficient times omega at the state */
double lce_damping_torque(const lce_state *st, const lce_params *p) {
    double x[LCE_MAX_TUBES];
    for (int i = 0; i < st->n; i++) x[i] = p->gain * st->temps[i];
    return -damping_coefficient(x, st->n, p) * st->omega;
}
