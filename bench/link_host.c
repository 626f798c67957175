/* Times the standalone TAFF FMU as a native host drives it: start-up (fmi2Instantiate to the end of
 * fmi2ExitInitializationMode) and the wall time of every fmi2DoStep, on a monotonic clock.
 *
 *   cc -O2 -o link_host bench/link_host.c -ldl
 *   unzip -q fmus/taff-standalone.fmu -d sa
 *   ./link_host sa GUID STEPS [ADDRESS]     # ADDRESS: tcp://HOST:PORT of a running taff target
 *
 * Prints one line per figure ("startup_s 0.41", "step_us_median 95.2", "step_us_p99 180.0") and the
 * per-step times to stdout as "step_us <value>" lines when TIMES=1 is set.  The inputs are the FMU's
 * start values (no navigation solution: the flight core's shortest path); bench/bench_link.py
 * subtracts the flight software's own CPU time for the same inputs.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name, status, category);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define LOOKUP(name) name##_t name = (name##_t)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 1; }
typedef fmi2Component (*fmi2Instantiate_t)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*fmi2SetupExperiment_t)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*fmi2EnterInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2ExitInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2SetString_t)(fmi2Component, const fmi2ValueReference *, size_t, const char *const *);
typedef fmi2Status (*fmi2DoStep_t)(fmi2Component, double, double, int);
typedef fmi2Status (*fmi2Terminate_t)(fmi2Component);
typedef void (*fmi2FreeInstance_t)(fmi2Component);

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s FMU_DIR GUID STEPS [ADDRESS]\n", argv[0]);
        return 65;
    }
    char path[8192], resources[8192];
    snprintf(path, sizeof path, "%s/binaries/linux64/taff_standalone.so", argv[1]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    long steps = atol(argv[3]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    LOOKUP(fmi2Instantiate) LOOKUP(fmi2SetupExperiment) LOOKUP(fmi2EnterInitializationMode) LOOKUP(fmi2ExitInitializationMode)
    LOOKUP(fmi2SetString) LOOKUP(fmi2DoStep) LOOKUP(fmi2Terminate) LOOKUP(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double t0 = now_s();
    fmi2Component c = fmi2Instantiate("taff", 1, argv[2], resources, &cb, 0, 0);
    if (!c) return 2;
    if (fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) > 1 || fmi2EnterInitializationMode(c) > 1) return 3;
    if (argc > 4) {
        fmi2ValueReference vr = 78; /* target_address, after the 78 variables of taff.fmu */
        const char *value = argv[4];
        if (fmi2SetString(c, &vr, 1, &value) > 1) return 3;
    }
    if (fmi2ExitInitializationMode(c) > 1) return 3;
    double startup = now_s() - t0;
    double *us = malloc(sizeof(double) * (size_t)steps);
    for (long k = 0; k < steps; k++) {
        double s0 = now_s();
        if (fmi2DoStep(c, 10.0 * (double)k, 10.0, 1) > 1) return 3;
        us[k] = 1e6 * (now_s() - s0);
    }
    if (getenv("TIMES"))
        for (long k = 0; k < steps; k++) printf("step_us %.3f\n", us[k]);
    qsort(us, (size_t)steps, sizeof(double), compare);
    printf("startup_s %.4f\nstep_us_median %.2f\nstep_us_p99 %.2f\n", startup, us[steps / 2], us[(long)(0.99 * (double)steps)]);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    free(us);
    return 0;
}
