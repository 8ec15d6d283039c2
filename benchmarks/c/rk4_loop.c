/* rk4_loop.c: plain C of the scheme in lce_car_ros/core/solvers/rk4.py::rk4_kernel.
 *
 * Same arithmetic, same order of operations, so the final state agrees with the numba
 * kernel to round-off (bitwise when both use the same libm and no FMA contraction:
 * build with -ffp-contract=off).
 *
 * Per step of dt: zone of each tube from θ at the step start (0 <= mod(θ+φ_i, 2π) <= θ0,
 * Python's float modulo), zone-crossing events (ENTER/EXIT, linear crossing fraction),
 * temperatures advanced exactly (e^(−dt/2), e^(−dt)), stiction at rest (START when
 * |M_F| > 2 g δ M), one classical RK4 step of (θ, ω, W_drive, W_damping, W_rolling) with
 * sgn(ω) frozen, stop at the Hermite root of ω (STOP), samples every k steps into a
 * preallocated buffer.
 *
 * Usage:  rk4_loop [REPS [T0 THETA0 GAIN G BETA L0 INERTIA STICTION N R THETA_INIT OMEGA_INIT DT N_STEPS SAMPLE_EVERY]]
 *   GAIN = k_l α/(k_s+k_l), INERTIA = 3 M R², STICTION = 2 g δ M (the packed vector of
 *   lce_car_ros.core.model.pack). With no case given: the lce_car_ros base case
 *   (T0=1, θ0=0.5π, α=0.3, g=10, β=0.01, R=2.5, k_l=10, k_s=10, δ=0.01, M=1, L0=3, n=2,
 *   θ(0)=1.75π, w0=1), t = 0..600 at dt = 1e-3, a sample every 10 steps.
 * Prints key=value lines: the best-of-REPS steps/s and the final state (%.17g).
 */
#define _POSIX_C_SOURCE 199309L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define TWO_PI (2.0 * 3.141592653589793)
enum { ENTER = 0, EXIT = 1, STOP = 2, START = 3 };

typedef struct {
    double t0_lit, zone, gain, gravity, damping, offset, inertia, stiction, radius;
    int n;
} Params;

typedef struct {
    double *samples; /* n_samples x (6 + n) */
    long n_samples;
    double *events; /* capacity x (8 + n) */
    long event_cap;
    long n_events;
    int moving;
    double checksum; /* Σ θ over the samples: keeps the sampling honest */
} Result;

/* Python's float a % b (CPython float_rem / numba). */
static double py_mod(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0)) m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

static double zone_position(double theta, double phase) {
    double psi = py_mod(theta + phase, TWO_PI);
    return psi < TWO_PI ? psi : 0.0;
}

static double gravity_torque(double theta, const double *x, const Params *p) {
    double half_zone = 0.5 * p->zone, total = 0.0;
    for (int i = 0; i < p->n; i++) total += cos(half_zone - theta - TWO_PI * i / p->n) * x[i];
    return p->gravity * total;
}

static double damping_coefficient(const double *x, const Params *p) {
    double total = 0.0;
    for (int i = 0; i < p->n; i++) {
        double r = x[i] + p->offset;
        total += r * r;
    }
    return p->damping * total;
}

static void wheel_rates(double theta, double omega, double direction, const double *x, const Params *p,
                        double out[5]) {
    double drive = gravity_torque(theta, x, p);
    double damp = damping_coefficient(x, p);
    out[0] = omega;
    out[1] = (drive - damp * omega - p->stiction * direction) / p->inertia;
    out[2] = drive * omega;
    out[3] = damp * omega * omega;
    out[4] = p->stiction * direction * omega;
}

static double crossing_fraction(double psi_now, double dtheta, double zone_angle) {
    double edges[3] = {0.0, zone_angle, TWO_PI};
    for (int e = 0; e < 3; e++) {
        double back = psi_now - edges[e];
        if (dtheta != 0.0 && 0.0 <= back / dtheta && back / dtheta <= 1.0) return 1.0 - back / dtheta;
    }
    return 1.0;
}

static double hermite_root(double theta0, double omega0, double theta1, double omega1, double h,
                           double *theta_out) {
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
    s = fmin(1.0, fmax(0.0, s));
    double s2 = s * s, s3 = s2 * s;
    *theta_out = (2 * s3 - 3 * s2 + 1) * theta0 + (s3 - 2 * s2 + s) * h * omega0 + (-2 * s3 + 3 * s2) * theta1 +
                 (s3 - s2) * h * omega1;
    return s;
}

static void push_event(Result *r, int width_ev, double t, int kind, int tube, const double *state) {
    if (r->n_events == r->event_cap) {
        r->event_cap *= 2;
        r->events = realloc(r->events, sizeof(double) * (size_t)(r->event_cap * width_ev));
        if (!r->events) {
            fprintf(stderr, "rk4_loop: out of memory growing the event buffer\n");
            exit(1);
        }
    }
    double *row = r->events + r->n_events * width_ev;
    row[0] = t;
    row[1] = kind;
    row[2] = tube;
    memcpy(row + 3, state, sizeof(double) * (size_t)(width_ev - 3));
    r->n_events++;
}

static void fill_state(double *state, double theta, double omega, double wd, double wm, double wr,
                       const double *temps, int n) {
    state[0] = theta;
    state[1] = omega;
    state[2] = wd;
    state[3] = wm;
    state[4] = wr;
    for (int i = 0; i < n; i++) state[5 + i] = temps[i];
}

static Result rk4_run(const Params *p, double theta_init, double omega_init, double dt, long n_steps,
                      long sample_every) {
    const int n = p->n, width = 6 + n, width_ev = 3 + width - 1;
    const double decay_half = exp(-0.5 * dt), decay_full = exp(-dt);
    double *phases = malloc(sizeof(double) * (size_t)(6 * n + width - 1)); /* one block for the work arrays */
    double *temps = phases + n, *target = temps + n, *x0 = target + n, *xh = x0 + n, *x1 = xh + n;
    double *state = x1 + n; /* θ, ω, W×3, T×n: an event's state */
    int *lit = malloc(sizeof(int) * (size_t)n);
    double k1[5], k2[5], k3[5], k4[5];
    Result r;

    for (int i = 0; i < n; i++) {
        phases[i] = TWO_PI * i / n;
        temps[i] = 0.0;
    }
    double theta = theta_init, omega = omega_init, w_drive = 0.0, w_damp = 0.0, w_roll = 0.0;
    int moving = omega != 0.0;
    double direction = omega >= 0.0 ? 1.0 : -1.0;
    for (int i = 0; i < n; i++) lit[i] = zone_position(theta, phases[i]) <= p->zone;

    r.n_samples = n_steps / sample_every + 1 + (n_steps % sample_every ? 1 : 0);
    r.samples = malloc(sizeof(double) * (size_t)(r.n_samples * width));
    r.event_cap = 64;
    r.events = malloc(sizeof(double) * (size_t)(r.event_cap * width_ev));
    r.n_events = 0;
    if (!phases || !lit || !r.samples || !r.events) {
        fprintf(stderr, "rk4_loop: out of memory\n");
        exit(1);
    }
    r.samples[0] = 0.0;
    r.samples[1] = theta;
    r.samples[2] = omega;
    r.samples[3] = r.samples[4] = r.samples[5] = 0.0;
    for (int i = 0; i < n; i++) r.samples[6 + i] = temps[i];
    long sample_row = 1;
    double theta_prev = theta;

    for (long k = 0; k < n_steps; k++) {
        double t = k * dt;
        if (k > 0) {
            double dtheta = theta - theta_prev;
            for (int i = 0; i < n; i++) {
                double psi = zone_position(theta, phases[i]);
                int now_lit = psi <= p->zone;
                if (now_lit != lit[i]) {
                    lit[i] = now_lit;
                    double frac = crossing_fraction(psi, dtheta, p->zone);
                    fill_state(state, theta, omega, w_drive, w_damp, w_roll, temps, n);
                    push_event(&r, width_ev, t - (1.0 - frac) * dt, now_lit ? ENTER : EXIT, i, state);
                }
            }
        }
        theta_prev = theta;
        for (int i = 0; i < n; i++) {
            target[i] = lit[i] ? p->t0_lit : 0.0;
            x0[i] = p->gain * temps[i];
            xh[i] = p->gain * (target[i] + (temps[i] - target[i]) * decay_half);
            x1[i] = p->gain * (target[i] + (temps[i] - target[i]) * decay_full);
        }
        if (!moving) {
            double drive = gravity_torque(theta, x0, p);
            if (fabs(drive) > p->stiction) {
                moving = 1;
                direction = drive > 0.0 ? 1.0 : -1.0;
                fill_state(state, theta, omega, w_drive, w_damp, w_roll, temps, n);
                push_event(&r, width_ev, t, START, -1, state);
            }
        }
        if (moving) {
            double h = dt;
            wheel_rates(theta, omega, direction, x0, p, k1);
            wheel_rates(theta + 0.5 * h * k1[0], omega + 0.5 * h * k1[1], direction, xh, p, k2);
            wheel_rates(theta + 0.5 * h * k2[0], omega + 0.5 * h * k2[1], direction, xh, p, k3);
            wheel_rates(theta + h * k3[0], omega + h * k3[1], direction, x1, p, k4);
            double theta_new = theta + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
            double omega_new = omega + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
            double d_drive = h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
            double d_damp = h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]);
            double d_roll = h / 6.0 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]);
            if (direction * omega_new <= 0.0) {
                double theta_stop;
                double frac = hermite_root(theta, omega, theta_new, omega_new, h, &theta_stop);
                theta = theta_stop;
                omega = 0.0;
                w_drive += frac * d_drive;
                w_damp += frac * d_damp;
                w_roll += frac * d_roll;
                moving = 0;
                for (int i = 0; i < n; i++) state[5 + i] = target[i] + (temps[i] - target[i]) * exp(-frac * h);
                state[0] = theta;
                state[1] = 0.0;
                state[2] = w_drive;
                state[3] = w_damp;
                state[4] = w_roll;
                push_event(&r, width_ev, t + frac * h, STOP, -1, state);
            } else {
                theta = theta_new;
                omega = omega_new;
                w_drive += d_drive;
                w_damp += d_damp;
                w_roll += d_roll;
            }
        }
        for (int i = 0; i < n; i++) temps[i] = target[i] + (temps[i] - target[i]) * decay_full;

        if ((k + 1) % sample_every == 0 || k + 1 == n_steps) {
            double *row = r.samples + sample_row * width;
            row[0] = (k + 1) * dt;
            row[1] = theta;
            row[2] = omega;
            row[3] = w_drive;
            row[4] = w_damp;
            row[5] = w_roll;
            for (int i = 0; i < n; i++) row[6 + i] = temps[i];
            sample_row++;
        }
    }
    r.n_samples = sample_row;
    r.moving = moving;
    r.checksum = 0.0;
    for (long s = 0; s < sample_row; s++) r.checksum += r.samples[s * width + 1];
    free(phases);
    free(lit);
    return r;
}

static double parse_number(const char *text, const char *name) {
    char *end;
    errno = 0;
    double v = strtod(text, &end);
    if (errno || end == text || *end != '\0' || !isfinite(v)) {
        fprintf(stderr, "rk4_loop: %s: got '%s'; allowed: a finite number\n", name, text);
        exit(2);
    }
    return v;
}

static long parse_count(const char *text, const char *name) {
    char *end;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (errno || end == text || *end != '\0' || v < 1) {
        fprintf(stderr, "rk4_loop: %s: got '%s'; allowed: an integer >= 1\n", name, text);
        exit(2);
    }
    return v;
}

int main(int argc, char **argv) {
    static const char *names[] = {"REPS", "T0", "THETA0", "GAIN", "G", "BETA", "L0", "INERTIA", "STICTION",
                                  "N", "R", "THETA_INIT", "OMEGA_INIT", "DT", "N_STEPS", "SAMPLE_EVERY"};
    const double pi = 3.141592653589793;
    /* The base case, packed as lce_car_ros.core.model.pack(Parameters()) packs it. */
    Params p = {1.0, 0.5 * pi, 10.0 * 0.3 / (10.0 + 10.0), 10.0, 0.01, 3.0, 3.0 * 1.0 * 2.5 * 2.5,
                2.0 * 10.0 * 0.01 * 1.0, 2.5, 2};
    double theta_init = 1.75 * pi, omega_init = 1.0, dt = 1e-3;
    long n_steps = 600000, sample_every = 10, reps = 1;

    if (argc != 1 && argc != 2 && argc != 17) {
        fprintf(stderr, "rk4_loop: got %d arguments; allowed: none, REPS, or REPS and the 15 case values (%s ... %s)\n",
                argc - 1, names[1], names[15]);
        return 2;
    }
    if (argc >= 2) reps = parse_count(argv[1], names[0]);
    if (argc == 17) {
        double v[12];
        for (int a = 0; a < 12; a++) v[a] = parse_number(argv[2 + a], names[1 + a]);
        p.t0_lit = v[0];
        p.zone = v[1];
        p.gain = v[2];
        p.gravity = v[3];
        p.damping = v[4];
        p.offset = v[5];
        p.inertia = v[6];
        p.stiction = v[7];
        p.n = (int)parse_count(argv[10], names[9]);
        p.radius = v[9];
        theta_init = v[10];
        omega_init = v[11];
        dt = parse_number(argv[14], names[13]);
        n_steps = parse_count(argv[15], names[14]);
        sample_every = parse_count(argv[16], names[15]);
        if (!(dt > 0.0)) {
            fprintf(stderr, "rk4_loop: DT: got '%s'; allowed: a finite number > 0\n", argv[14]);
            return 2;
        }
    }

    double best = INFINITY;
    Result r = {0};
    for (long rep = 0; rep < reps; rep++) {
        if (rep) {
            free(r.samples);
            free(r.events);
        }
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        r = rk4_run(&p, theta_init, omega_init, dt, n_steps, sample_every);
        clock_gettime(CLOCK_MONOTONIC, &b);
        double s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (s < best) best = s;
    }
    const int width = 6 + p.n;
    const double *last = r.samples + (r.n_samples - 1) * width;
    printf("steps=%ld\n", n_steps);
    printf("best_s=%.9g\n", best);
    printf("steps_per_s=%.6g\n", (double)n_steps / best);
    printf("t=%.17g\ntheta=%.17g\nomega=%.17g\n", last[0], last[1], last[2]);
    printf("w_drive=%.17g\nw_damping=%.17g\nw_rolling=%.17g\n", last[3], last[4], last[5]);
    for (int i = 0; i < p.n; i++) printf("temperature_%d=%.17g\n", i, last[6 + i]);
    printf("event_count=%ld\nsamples=%ld\nmoving_at_end=%d\ntheta_checksum=%.17g\n", r.n_events, r.n_samples,
           r.moving, r.checksum);
    free(r.samples);
    free(r.events);
    return 0;
}
