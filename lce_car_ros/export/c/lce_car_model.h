/* lce_car_model.h: one step of the paper's rk4 scheme (lce_car_ros/core/solvers/rk4.py), in C.
 *
 * The arithmetic of rk4.py's _advance, operation for operation and in the same order, so that
 * a run of lce_step at a fixed step dt reproduces the package's rk4 kernel bit for bit (same
 * libm, no FMA contraction: build with -ffp-contract=off; test/export/test_model_c.py checks
 * it). The zone-crossing event rows the package records are not made here; the state a step
 * leaves is the same.
 *
 * Dimensionless throughout (the paper's units: time in tau, lengths in L_i, temperatures as
 * rises in T_e). Part of the lce_car_ros FMU's sources (lce-car fmu).
 */
#ifndef LCE_CAR_MODEL_H
#define LCE_CAR_MODEL_H

#define LCE_MAX_TUBES 64 /* the schema's tube_count range is [1, 64] */

/* The packed parameter vector of lce_car_ros.core.model.pack. */
typedef struct {
    double t0_lit;   /* limit temperature T0 of a lit rope */
    double zone;     /* illumination angle theta0 [rad] */
    double gain;     /* k_l alpha / (k_s + k_l) */
    double gravity;  /* g */
    double damping;  /* beta */
    double offset;   /* L0 */
    double inertia;  /* 3 M R^2 */
    double stiction; /* 2 g delta M */
    int n;           /* tube count, 1..LCE_MAX_TUBES */
} lce_params;

/* The constants of one step of length h, as _advance computes them for dt. */
typedef struct {
    double h, half_h, sixth_h, decay_half, decay_full;
} lce_step_size;

/* The scheme's state between two steps. */
typedef struct {
    int n;
    int moving;       /* sliding (1) or at rest under stiction (0) */
    double theta;     /* wheel angle [rad] */
    double omega;     /* angular velocity [1/tau] */
    double w_drive;   /* work of the driving torque */
    double w_damp;    /* work of the damping torque */
    double w_roll;    /* work of rolling resistance */
    double direction; /* sgn(omega) of the current slide */
    double phases[LCE_MAX_TUBES]; /* phi_i = 2 pi i / n */
    double temps[LCE_MAX_TUBES];  /* rope temperature rises T_i */
    int lit[LCE_MAX_TUBES];       /* zone of tube i at the last step start */
} lce_state;

/* What a step did (bit flags of lce_step's return value). */
enum { LCE_STEP_STARTED = 1, LCE_STEP_STOPPED = 2, LCE_STEP_ZONE_CHANGED = 4 };

void lce_step_size_init(lce_step_size *s, double h);

/* The state at t = 0: cold ropes, zones by the paper's rule at theta_init. */
void lce_state_init(lce_state *st, const lce_params *p, double theta_init, double omega_init);

/* One step of s->h: zones from theta at the step start, exact temperature relaxation, classical
 * RK4 of (theta, omega, works) with sgn(omega) frozen, stop at the Hermite root of omega,
 * stiction at rest. Returns LCE_STEP_* flags. */
int lce_step(lce_state *st, const lce_params *p, const lce_step_size *s);

/* The driving (gravity) torque sum_i g cos(theta0/2 - theta - phi_i) x_i at the state. */
double lce_driving_torque(const lce_state *st, const lce_params *p);

/* The damping torque -beta sum_i (x_i + L0)^2 omega at the state. */
double lce_damping_torque(const lce_state *st, const lce_params *p);

/* Python's float modulo a % b (CPython's float_rem, numba's), for the zone rule. */
double lce_py_mod(double a, double b);

#endif
