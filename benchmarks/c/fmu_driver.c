/* fmu_driver.c: drive an FMI 2.0 co-simulation binary from C, as an importing tool would, and time it.
 *
 * Loads the shared object with dlopen, instantiates it (fmi2CoSimulation, the GUID given), sets the
 * real variable DT_VR to DT before initialization, then runs doStep over T_END seconds in communication
 * steps of H seconds, reading the real variable THETA_VR after each (as an importer reads an output).
 * Best of REPS runs; prints key=value lines: best_s (the doStep loop), steps (communication steps),
 * theta (the last one read, %.17g) and theta_checksum (their sum).
 *
 * Usage: fmu_driver LIB.so GUID DT_VR DT THETA_VR H T_END REPS
 * Build: cc -O2 -o fmu_driver fmu_driver.c -ldl     (benchmarks/bench_fmu.py does it)
 * Needs no FMI header: the few signatures it calls are declared here, as FMI 2.0 defines them.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef void *Component;
typedef unsigned int ValueReference;
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocate)(size_t, size_t);
    void (*release)(void *);
    void (*step_finished)(void *, int);
    void *environment;
} Callbacks;

typedef Component (*InstantiateFn)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef int (*SetupFn)(Component, int, double, double, int, double);
typedef int (*ModeFn)(Component);
typedef int (*RealFn)(Component, const ValueReference *, size_t, double *);
typedef int (*SetRealFn)(Component, const ValueReference *, size_t, const double *);
typedef int (*DoStepFn)(Component, double, double, int);
typedef void (*FreeFn)(Component);

static void logger(void *env, const char *name, int status, const char *category, const char *message, ...) {
    (void)env;
    fprintf(stderr, "fmu_driver: [%d] %s %s: %s\n", status, name, category, message);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmu_driver: %s: not in the binary\n", name);
        exit(2);
    }
    return f;
}

static double number(const char *text, const char *name) {
    char *end;
    errno = 0;
    double v = strtod(text, &end);
    if (errno || end == text || *end != '\0' || !isfinite(v)) {
        fprintf(stderr, "fmu_driver: %s: got '%s'; allowed: a finite number\n", name, text);
        exit(2);
    }
    return v;
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "fmu_driver: got %d arguments; allowed: LIB.so GUID DT_VR DT THETA_VR H T_END REPS\n",
                argc - 1);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmu_driver: %s\n", dlerror());
        return 2;
    }
    InstantiateFn instantiate = (InstantiateFn)symbol(lib, "fmi2Instantiate");
    SetupFn setup = (SetupFn)symbol(lib, "fmi2SetupExperiment");
    ModeFn enter = (ModeFn)symbol(lib, "fmi2EnterInitializationMode");
    ModeFn leave = (ModeFn)symbol(lib, "fmi2ExitInitializationMode");
    ModeFn terminate = (ModeFn)symbol(lib, "fmi2Terminate");
    RealFn get_real = (RealFn)symbol(lib, "fmi2GetReal");
    SetRealFn set_real = (SetRealFn)symbol(lib, "fmi2SetReal");
    DoStepFn do_step = (DoStepFn)symbol(lib, "fmi2DoStep");
    FreeFn free_instance = (FreeFn)symbol(lib, "fmi2FreeInstance");

    const ValueReference dt_vr = (ValueReference)number(argv[3], "DT_VR");
    const double dt = number(argv[4], "DT");
    const ValueReference theta_vr = (ValueReference)number(argv[5], "THETA_VR");
    const double h = number(argv[6], "H"), t_end = number(argv[7], "T_END");
    const long reps = (long)number(argv[8], "REPS");
    const long steps = lround(t_end / h);
    Callbacks callbacks = {logger, calloc, free, NULL, NULL};
    double best = INFINITY, theta = NAN, checksum = 0.0;

    for (long rep = 0; rep < reps; rep++) {
        Component c = instantiate("bench", 1 /* fmi2CoSimulation */, argv[2], "", &callbacks, 0, 0);
        if (c == NULL || setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || set_real(c, &dt_vr, 1, &dt) || leave(c)) {
            fprintf(stderr, "fmu_driver: the FMU did not initialize\n");
            return 1;
        }
        struct timespec a, b;
        checksum = 0.0;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long k = 0; k < steps; k++) {
            if (do_step(c, k * h, h, 1) || get_real(c, &theta_vr, 1, &theta)) {
                fprintf(stderr, "fmu_driver: doStep %ld failed\n", k);
                return 1;
            }
            checksum += theta;
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        double s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (s < best) best = s;
        terminate(c);
        free_instance(c);
    }
    printf("best_s=%.9g\nsteps=%ld\ntheta=%.17g\ntheta_checksum=%.17g\n", best, steps, theta, checksum);
    dlclose(lib);
    return 0;
}
