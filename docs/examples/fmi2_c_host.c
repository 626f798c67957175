/* A minimal native FMI 2.0 co-simulation host (Linux, C99, no FMI headers needed): it replays
 * recorded inputs into one FMU and writes the FMU's outputs after every step.  It is the C host of
 * the tests (tests/test_native_hosts.py runs it on fmus/taff.fmu under an empty environment, and
 * compares its outputs with the fmpy master's), so it cannot go stale.
 *
 *   cc -o fmi2_c_host docs/examples/fmi2_c_host.c -ldl
 *   unzip -q fmus/taff.fmu -d taff_fmu
 *   env -i PATH=/usr/bin:/bin ./fmi2_c_host PLAN INPUTS OUTPUTS
 *
 * PLAN, a text file, one directive a line ('#' starts a comment line):
 *   fmu DIR MODEL_IDENTIFIER GUID      the unzipped FMU (loads DIR/binaries/linux64/MODEL_IDENTIFIER.so)
 *   step H N                           N communication steps of H seconds from t = 0
 *   set TYPE VR VALUE                  a start value, set in initialization mode (TYPE: real, integer,
 *                                      boolean, string; a string VALUE is the rest of the line)
 *   input TYPE VR                      an input set before every step (TYPE: real, integer, boolean)
 *   output TYPE VR                     an output read after every step
 * INPUTS: N lines, line k the values of the inputs (in PLAN order) for the step from t_k = k H
 * ("nan" allowed).  OUTPUTS gets N lines: t_k + H, then the outputs in PLAN order (reals as %.17g,
 * which reads back to the same double).  Value references come from modelDescription.xml.
 *
 * Every FMI call is checked: a status above fmi2Warning stops the run (exit 3) after freeing the
 * instance; fmi2Instantiate returning NULL exits 2 (the FMU's logged messages are on stderr);
 * a binary that does not load exits 1; a bad PLAN or INPUTS exits 65; exit 0 when all steps ran.
 */
#define _POSIX_C_SOURCE 200809L /* strdup */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

enum kind { REAL, INTEGER, BOOLEAN, STRING };
static const char *const KIND_NAMES[] = {"real", "integer", "boolean", "string"};
static const char *const STATUS_NAMES[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

typedef struct {
    enum kind kind;
    fmi2ValueReference vr;
    double real;
    int integer; /* integer and boolean values */
    char *string;
} variable;

#define MAX_VARIABLES 512
static struct {
    char dir[4096], model_identifier[256], guid[256];
    double h;
    long steps;
    variable starts[MAX_VARIABLES], inputs[MAX_VARIABLES], outputs[MAX_VARIABLES];
    int n_starts, n_inputs, n_outputs;
} plan;

static struct {
    fmi2Component (*instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
    fmi2Status (*setup_experiment)(fmi2Component, int, double, double, int, double);
    fmi2Status (*enter_initialization_mode)(fmi2Component);
    fmi2Status (*exit_initialization_mode)(fmi2Component);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, double *);
    fmi2Status (*get_integer)(fmi2Component, const fmi2ValueReference *, size_t, int *);
    fmi2Status (*get_boolean)(fmi2Component, const fmi2ValueReference *, size_t, int *);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    fmi2Status (*set_boolean)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference *, size_t, const char *const *);
    fmi2Status (*do_step)(fmi2Component, double, double, int);
    fmi2Status (*terminate)(fmi2Component);
    void (*free_instance)(fmi2Component);
} fmi;

static void logger(void *env, const char *instance, fmi2Status status, const char *category, const char *message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s] %s %s: ", status <= fmi2Pending ? STATUS_NAMES[status] : "?", instance ? instance : "",
            category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static int parse_kind(const char *word, enum kind *kind, int allow_string) {
    for (int k = 0; k <= (allow_string ? STRING : BOOLEAN); k++)
        if (!strcmp(word, KIND_NAMES[k])) {
            *kind = (enum kind)k;
            return 1;
        }
    return 0;
}

static int read_plan(const char *path) {
    FILE *f = fopen(path, "r");
    if (!f) {
        perror(path);
        return 0;
    }
    char line[8192], word[32], type[32];
    int lineno = 0, ok = 1;
    while (ok && fgets(line, sizeof line, f)) {
        lineno++;
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '#' || sscanf(line, "%31s", word) != 1) continue;
        variable v = {0};
        int used = 0;
        if (!strcmp(word, "fmu")) {
            ok = sscanf(line, "fmu %4095s %255s %255s", plan.dir, plan.model_identifier, plan.guid) == 3;
        } else if (!strcmp(word, "step")) {
            ok = sscanf(line, "step %lf %ld", &plan.h, &plan.steps) == 2 && plan.h > 0 && plan.steps >= 0;
        } else if (!strcmp(word, "set") && plan.n_starts < MAX_VARIABLES) {
            ok = sscanf(line, "set %31s %u %n", type, &v.vr, &used) == 2 && used > 0 && parse_kind(type, &v.kind, 1);
            if (ok && v.kind == REAL) ok = sscanf(line + used, "%lf", &v.real) == 1;
            if (ok && (v.kind == INTEGER || v.kind == BOOLEAN)) ok = sscanf(line + used, "%d", &v.integer) == 1;
            if (ok && v.kind == STRING) ok = (v.string = strdup(line + used)) != NULL;
            plan.starts[plan.n_starts++] = v;
        } else if ((!strcmp(word, "input") && plan.n_inputs < MAX_VARIABLES) ||
                   (!strcmp(word, "output") && plan.n_outputs < MAX_VARIABLES)) {
            ok = sscanf(line, "%*s %31s %u", type, &v.vr) == 2 && parse_kind(type, &v.kind, 0);
            if (word[0] == 'i') plan.inputs[plan.n_inputs++] = v;
            else plan.outputs[plan.n_outputs++] = v;
        } else {
            ok = 0;
        }
        if (!ok) fprintf(stderr, "%s:%d: cannot read \"%s\"\n", path, lineno, line);
    }
    fclose(f);
    if (ok && !*plan.dir) fprintf(stderr, "%s: no 'fmu' line\n", path);
    return ok && *plan.dir;
}

static void *need(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) fprintf(stderr, "the FMU's binary has no %s\n", name);
    return p;
}

static fmi2Component instance;

/* Stop the run when an FMI call returned more than fmi2Warning: free the instance, exit 3. */
static void check(fmi2Status status, const char *call, double t) {
    if (status <= fmi2Warning) return;
    fprintf(stderr, "%s at t = %.1f s returned fmi2%s\n", call, t, status <= fmi2Pending ? STATUS_NAMES[status] : "?");
    fmi.free_instance(instance);
    exit(3);
}

/* Set (input) or get (output) one variable. */
static fmi2Status transfer(variable *v, int set) {
    if (v->kind == REAL) return set ? fmi.set_real(instance, &v->vr, 1, &v->real) : fmi.get_real(instance, &v->vr, 1, &v->real);
    if (v->kind == INTEGER)
        return set ? fmi.set_integer(instance, &v->vr, 1, &v->integer) : fmi.get_integer(instance, &v->vr, 1, &v->integer);
    if (v->kind == BOOLEAN)
        return set ? fmi.set_boolean(instance, &v->vr, 1, &v->integer) : fmi.get_boolean(instance, &v->vr, 1, &v->integer);
    const char *s = v->string;
    return fmi.set_string(instance, &v->vr, 1, &s);
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s PLAN INPUTS OUTPUTS (see the comment at the top of fmi2_c_host.c)\n", argv[0]);
        return 64;
    }
    if (!read_plan(argv[1])) return 65;
    FILE *in = fopen(argv[2], "r"), *out = fopen(argv[3], "w");
    if (!in || !out) {
        perror(!in ? argv[2] : argv[3]);
        return 65;
    }
    char binary[8192], resources[8192];
    snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", plan.dir, plan.model_identifier);
    snprintf(resources, sizeof resources, "file://%s/resources", plan.dir);
    void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
#define LOAD(field, name) \
    if (!(*(void **)&fmi.field = need(lib, name))) return 1;
    LOAD(instantiate, "fmi2Instantiate")
    LOAD(setup_experiment, "fmi2SetupExperiment")
    LOAD(enter_initialization_mode, "fmi2EnterInitializationMode")
    LOAD(exit_initialization_mode, "fmi2ExitInitializationMode")
    LOAD(get_real, "fmi2GetReal")
    LOAD(get_integer, "fmi2GetInteger")
    LOAD(get_boolean, "fmi2GetBoolean")
    LOAD(set_real, "fmi2SetReal")
    LOAD(set_integer, "fmi2SetInteger")
    LOAD(set_boolean, "fmi2SetBoolean")
    LOAD(set_string, "fmi2SetString")
    LOAD(do_step, "fmi2DoStep")
    LOAD(terminate, "fmi2Terminate")
    LOAD(free_instance, "fmi2FreeInstance")
#undef LOAD

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    instance = fmi.instantiate("instance", 1 /* fmi2CoSimulation */, plan.guid, resources, &callbacks, 0, 1);
    if (!instance) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 2;
    }
    double t_end = plan.h * (double)plan.steps;
    check(fmi.setup_experiment(instance, 0, 0.0, 0.0, 1, t_end), "fmi2SetupExperiment", 0.0);
    check(fmi.enter_initialization_mode(instance), "fmi2EnterInitializationMode", 0.0);
    for (int i = 0; i < plan.n_starts; i++) check(transfer(&plan.starts[i], 1), "fmi2Set (start value)", 0.0);
    check(fmi.exit_initialization_mode(instance), "fmi2ExitInitializationMode", 0.0);
    for (long k = 0; k < plan.steps; k++) {
        double t = plan.h * (double)k; /* from the step counter, never by adding steps */
        for (int i = 0; i < plan.n_inputs; i++) {
            variable *v = &plan.inputs[i];
            int read = v->kind == REAL ? fscanf(in, "%lf", &v->real) : fscanf(in, "%d", &v->integer);
            if (read != 1) {
                fprintf(stderr, "%s: step %ld: input %d missing or unreadable\n", argv[2], k, i + 1);
                fmi.free_instance(instance);
                return 65;
            }
            check(transfer(v, 1), "fmi2Set (input)", t);
        }
        check(fmi.do_step(instance, t, plan.h, 1), "fmi2DoStep", t);
        fprintf(out, "%.17g", t + plan.h);
        for (int i = 0; i < plan.n_outputs; i++) {
            variable *v = &plan.outputs[i];
            check(transfer(v, 0), "fmi2Get (output)", t + plan.h);
            if (v->kind == REAL) fprintf(out, " %.17g", v->real);
            else fprintf(out, " %d", v->integer);
        }
        fputc('\n', out);
    }
    check(fmi.terminate(instance), "fmi2Terminate", t_end);
    fmi.free_instance(instance);
    dlclose(lib);
    if (fclose(out) != 0) {
        perror(argv[3]);
        return 65;
    }
    fclose(in);
    return 0;
}
