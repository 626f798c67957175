/* libcosim's C library (libcosimc, shipped in the libcosimpy wheel) as a native SSP host: load an
 * SSP file with libcosim's own SSP importer, step it, print chosen variables as JSON.  The C twin
 * of tests/libcosim_ssp_host.py (same arguments, same output), compiled and run by
 * tests/test_native_hosts.py.
 *
 *   cc -o libcosim_ssp_host tests/native/libcosim_ssp_host.c -L DIR -l:libcosimc.so -Wl,-rpath,DIR
 *   ./libcosim_ssp_host FILE.ssp STEPS UNIT:VARIABLE...
 *
 * Prints {"slaves": [...], "time_s": t, "values": {"unit:variable": value}} on one line (reals as
 * %.17g, which reads back to the same double); exit 0, or 1 with libcosim's message on stderr.
 * The wheel has no headers: the few declarations needed are below (libcosimc's cosim.h; the
 * struct layouts are those libcosimpy 0.0.6 declares for the library it ships).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SLAVE_NAME_MAX_SIZE 1024
typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
typedef int cosim_slave_index;
typedef uint32_t cosim_value_reference;
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_slave_index index;
} cosim_slave_info;
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_value_reference reference;
    int type; /* 0 real, 1 integer, 2 string, 3 boolean */
    int causality;
    int variability;
} cosim_variable_description;
typedef struct {
    int64_t current_time; /* ns */
    int state;
    int error_code;
    double total_average_real_time_factor, rolling_average_real_time_factor, real_time_factor_target;
    int is_real_time_simulation;
    int steps_to_monitor;
} cosim_execution_status;

const char *cosim_last_error_message(void);
void cosim_log_set_output_level(int level);
int cosim_log_setup_simple_console_logging(void);
cosim_execution *cosim_ssp_execution_create(const char *ssp, bool start_time_defined, int64_t start_time);
int cosim_execution_destroy(cosim_execution *execution);
int cosim_execution_get_num_slaves(cosim_execution *execution);
int cosim_execution_get_slave_infos(cosim_execution *execution, cosim_slave_info infos[], size_t n);
int cosim_slave_get_num_variables(cosim_execution *execution, cosim_slave_index slave);
int cosim_slave_get_variables(cosim_execution *execution, cosim_slave_index slave, cosim_variable_description v[], size_t n);
int cosim_execution_step(cosim_execution *execution, size_t steps);
int cosim_execution_get_status(cosim_execution *execution, cosim_execution_status *status);
cosim_observer *cosim_last_value_observer_create(void);
int cosim_execution_add_observer(cosim_execution *execution, cosim_observer *observer);
int cosim_observer_destroy(cosim_observer *observer);
int cosim_observer_slave_get_real(cosim_observer *o, cosim_slave_index s, const cosim_value_reference vr[], size_t n, double v[]);
int cosim_observer_slave_get_integer(cosim_observer *o, cosim_slave_index s, const cosim_value_reference vr[], size_t n, int v[]);
int cosim_observer_slave_get_boolean(cosim_observer *o, cosim_slave_index s, const cosim_value_reference vr[], size_t n, bool v[]);

#define WARNING 3 /* libcosim's log level, as tests/libcosim_ssp_host.py sets it */

static int fail(const char *what) {
    fprintf(stderr, "libcosim_ssp_host: %s: %s\n", what, cosim_last_error_message());
    return 1;
}

static int compare_names(const void *a, const void *b) {
    return strcmp(((const cosim_slave_info *)a)->name, ((const cosim_slave_info *)b)->name);
}

/* Print one variable's last value as JSON; 0 when the unit or the variable does not exist. */
static int print_value(cosim_execution *execution, cosim_observer *observer, const cosim_slave_info *slaves, int n_slaves,
                       const char *item) {
    const char *colon = strchr(item, ':');
    if (!colon) return 0;
    size_t unit_len = (size_t)(colon - item);
    for (int s = 0; s < n_slaves; s++) {
        if (strlen(slaves[s].name) != unit_len || strncmp(slaves[s].name, item, unit_len)) continue;
        int n = cosim_slave_get_num_variables(execution, slaves[s].index);
        cosim_variable_description *vars = calloc((size_t)(n > 0 ? n : 1), sizeof *vars);
        if (n < 0 || !vars || cosim_slave_get_variables(execution, slaves[s].index, vars, (size_t)n) < 0) return 0;
        for (int i = 0; i < n; i++) {
            if (strcmp(vars[i].name, colon + 1)) continue;
            cosim_value_reference vr = vars[i].reference;
            int ok = 0;
            if (vars[i].type == 0) {
                double x;
                ok = cosim_observer_slave_get_real(observer, slaves[s].index, &vr, 1, &x) == 0;
                if (isnan(x)) printf("NaN");
                else if (isinf(x)) printf(x > 0 ? "Infinity" : "-Infinity");
                else printf("%.17g", x);
            } else if (vars[i].type == 1) {
                int k;
                ok = cosim_observer_slave_get_integer(observer, slaves[s].index, &vr, 1, &k) == 0;
                printf("%d", k);
            } else if (vars[i].type == 3) {
                bool b;
                ok = cosim_observer_slave_get_boolean(observer, slaves[s].index, &vr, 1, &b) == 0;
                printf(b ? "true" : "false");
            }
            free(vars);
            return ok;
        }
        free(vars);
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s FILE.ssp STEPS UNIT:VARIABLE...\n", argv[0]);
        return 64;
    }
    cosim_log_setup_simple_console_logging();
    cosim_log_set_output_level(WARNING);
    cosim_execution *execution = cosim_ssp_execution_create(argv[1], false, 0);
    if (!execution) return fail("loading the SSP file");
    cosim_observer *observer = cosim_last_value_observer_create();
    if (!observer || cosim_execution_add_observer(execution, observer) != 0) return fail("adding an observer");
    int n_slaves = cosim_execution_get_num_slaves(execution);
    cosim_slave_info *slaves = calloc((size_t)(n_slaves > 0 ? n_slaves : 1), sizeof *slaves);
    if (n_slaves < 0 || !slaves || cosim_execution_get_slave_infos(execution, slaves, (size_t)n_slaves) != 0)
        return fail("listing the units");
    if (cosim_execution_step(execution, (size_t)strtoull(argv[2], NULL, 10)) != 0) return fail("stepping");
    cosim_execution_status status;
    if (cosim_execution_get_status(execution, &status) != 0) return fail("reading the status");

    qsort(slaves, (size_t)n_slaves, sizeof *slaves, compare_names);
    printf("{\"slaves\": [");
    for (int s = 0; s < n_slaves; s++) printf("%s\"%s\"", s ? ", " : "", slaves[s].name);
    printf("], \"time_s\": %.17g, \"values\": {", (double)status.current_time / 1e9);
    for (int i = 3; i < argc; i++) {
        printf("%s\"%s\": ", i > 3 ? ", " : "", argv[i]);
        if (!print_value(execution, observer, slaves, n_slaves, argv[i])) {
            fflush(stdout);
            fprintf(stderr, "\nlibcosim_ssp_host: no variable %s\n", argv[i]);
            return 1;
        }
    }
    printf("}}\n");
    fflush(stdout);
    cosim_execution_destroy(execution); /* frees every FMU instance */
    cosim_observer_destroy(observer);
    free(slaves);
    return 0;
}
