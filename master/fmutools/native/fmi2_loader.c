/* The native binary of every FMU of this project: binaries/linux64/<modelIdentifier>.so.
 *
 * pythonfmu 0.7 makes FMUs whose binary runs the FMU's Python code in the CPython of the process
 * that loads it.  That binary does not link libpython (it expects the host to provide the Python
 * symbols; `_Py_NoneStruct` is a data symbol, so dlopen fails in a host without Python), and it
 * has a use-after-free at exit: its static std::shared_ptr<PyState> is destroyed by the C++ static
 * destructors that exit() runs, and afterwards its ELF destructor (onLibraryUnload ->
 * finalizePythonInterpreter()) resets that destroyed shared_ptr, decrementing a count in freed
 * memory.  This loader wraps pythonfmu's unchanged binary, packed beside it as PYTHONFMU_BINARY,
 * and forwards every fmi2 function to it.  At the first fmi2Instantiate it makes sure that a
 * CPython runs in the process:
 *
 *  - pass-through: the process already runs an initialised CPython (fmpy, libcosimpy, Dask
 *    workers, or an earlier FMU of this project): that interpreter is used as it is;
 *  - otherwise it starts one itself: the interpreter named by $TAFF_PYTHON, else the one recorded
 *    when the FMU was built (LOADER_RECORDED_PYTHON), else `python3` on PATH.  That interpreter is
 *    asked (one subprocess, once per process) for its shared libpython, its prefix, its
 *    site-packages and whether it can import the modules this FMU needs (LOADER_REQUIRED_MODULES);
 *    its libpython is loaded RTLD_GLOBAL, initialised with that prefix and program name (no
 *    signal handlers), and its site-packages added.  When something is missing, fmi2Instantiate
 *    logs what and how to fix it, and returns NULL; the host process is left as it was.  (A
 *    started CPython sets the host's LC_CTYPE locale from the environment, as Py_Initialize does.)
 *
 * Clean exit in every host: after pythonfmu's first fmi2Instantiate (which creates its static
 * PyState) the loader registers an atexit handler.  exit() runs atexit handlers and C++ static
 * destructors in reverse order of registration, so the handler runs before pythonfmu's static
 * destructor: it calls pythonfmu's exported finalizePythonInterpreter(), which releases the
 * PyState while it is alive and leaves a null shared_ptr for the later destructors (no invalid
 * read).  Then, if this loader started Python and exit() runs on the thread that started it,
 * the interpreter is finalised (Python's own atexit functions run, its buffers are flushed).
 *
 * Built by master/fmutools/native_loader.py (`taff build`) with the system C compiler; needs no Python
 * headers and no FMI headers (the FMI 2.0 types are declared below).  Linux (glibc) only.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <link.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wchar.h>

#ifndef LOADER_MODEL_IDENTIFIER
#error "LOADER_MODEL_IDENTIFIER (the FMU's modelIdentifier, a C string) must be defined"
#endif
#ifndef LOADER_RECORDED_PYTHON
#define LOADER_RECORDED_PYTHON "" /* the interpreter that built the FMU; "" = none recorded */
#endif
#ifndef LOADER_REQUIRED_MODULES
#define LOADER_REQUIRED_MODULES "" /* space-separated top-level modules the FMU's code imports */
#endif
#ifndef PYTHONFMU_BINARY
#define PYTHONFMU_BINARY "libpythonfmu-export.so"
#endif
#define PYTHON_VARIABLE "TAFF_PYTHON"

#define EXPORT __attribute__((visibility("default")))

extern char **environ;

/* ------------------------------------------------------------------ FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) */

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* Every fmi2 function that returns an fmi2Status: (name, parameters, arguments), the three that take
 * or make an FMU state apart (FMI2_STATE_FUNCTIONS, written out below: a refused state answers fmi2Error).
 * The other four (fmi2GetTypesPlatform, fmi2GetVersion, fmi2Instantiate, fmi2FreeInstance) are written out below too. */
#define FMI2_FORWARDED_FUNCTIONS(X)                                                                                    \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]), (c, on, n, categories)) \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop), \
      (c, tolDefined, tol, start, stopDefined, stop))                                                                  \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c))                                                             \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c))                                                              \
    X(fmi2Terminate, (fmi2Component c), (c))                                                                           \
    X(fmi2Reset, (fmi2Component c), (c))                                                                               \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))           \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))     \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))     \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))       \
    X(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))     \
    X(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v)) \
    X(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v)) \
    X(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v)) \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                                                   \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size))                      \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte data[], size_t size), (c, s, data, size))     \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], \
                                     size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))        \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], \
                                    const fmi2Real v[]), (c, vr, n, order, v))                                          \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], \
                                     fmi2Real v[]), (c, vr, n, order, v))                                               \
    X(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior), (c, t, h, noSetPrior))          \
    X(fmi2CancelStep, (fmi2Component c), (c))                                                                          \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))                             \
    X(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))                           \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))                     \
    X(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))                     \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

#define FMI2_STATE_FUNCTIONS(X)                                                                                        \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                                                    \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))                                                     \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte data[], size_t size, fmi2FMUstate *s), (c, data, size, s))

#define FMI2_STATUS_FUNCTIONS(X) FMI2_FORWARDED_FUNCTIONS(X) FMI2_STATE_FUNCTIONS(X)

/* ------------------------------------------------------------------ state */

#define POINTER(name, params, args) fmi2Status (*name) params;
static struct {
    FMI2_STATUS_FUNCTIONS(POINTER)
    const char *(*fmi2GetTypesPlatform)(void);
    const char *(*fmi2GetVersion)(void);
    fmi2Component (*fmi2Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
    void (*fmi2FreeInstance)(fmi2Component);
    void (*finalizePythonInterpreter)(void);
} inner; /* pythonfmu's functions; all NULL until its binary is loaded */
#undef POINTER

enum python_mode { PYTHON_NONE, PYTHON_PASS_THROUGH, PYTHON_STARTED_HERE };

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static void *inner_handle;
static enum python_mode mode = PYTHON_NONE;
static int (*py_is_initialized)(void);        /* the process's Py_IsInitialized, once known */
static void *(*py_eval_restore_thread)(void *);
static int (*py_finalize_ex)(void);
static void *started_thread_state;           /* PyEval_SaveThread() after we initialised Python */
static pthread_t started_thread;
static int exit_handler_registered;
static volatile int exiting;

/* ------------------------------------------------------------------ messages */

typedef struct {
    char text[8192];
} message;

static void say(message *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void say(message *m, const char *fmt, ...) {
    size_t used = strlen(m->text);
    va_list ap;
    va_start(ap, fmt);
    if (used < sizeof m->text) vsnprintf(m->text + used, sizeof m->text - used, fmt, ap);
    va_end(ap);
}

static void log_to_host(const fmi2CallbackFunctions *f, fmi2String instance, fmi2Status status, const char *category,
                        const char *text) {
    if (f && f->logger)
        f->logger(f->componentEnvironment, instance ? instance : LOADER_MODEL_IDENTIFIER, status, category, "%s", text);
    else if (status >= fmi2Error)
        fprintf(stderr, "%s\n", text);
}

/* ------------------------------------------------------------------ files and paths */

static int is_executable_file(const char *path) {
    struct stat st;
    return path && *path && stat(path, &st) == 0 && S_ISREG(st.st_mode) && access(path, X_OK) == 0;
}

/* `python3` on PATH (the host's PATH), or 0 when there is none; the path goes into out. */
static int python3_on_path(char *out, size_t size) {
    const char *path = getenv("PATH");
    if (!path) return 0;
    while (*path) {
        const char *end = strchr(path, ':');
        size_t len = end ? (size_t)(end - path) : strlen(path);
        if (len > 0 && (size_t)snprintf(out, size, "%.*s/python3", (int)len, path) < size && is_executable_file(out))
            return 1;
        if (!end) break;
        path = end + 1;
    }
    return 0;
}

/* The path of this loader's own file (in binaries/linux64 of the extracted FMU). */
static int own_path(char *out, size_t size) {
    Dl_info info;
    if (!dladdr((void *)&own_path, &info) || !info.dli_fname) return 0;
    return (size_t)snprintf(out, size, "%s", info.dli_fname) < size;
}

/* ------------------------------------------------------------------ which Python (TAFF_PYTHON, recorded, python3 on PATH) */

typedef struct {
    char path[4096];
    const char *why; /* how it was chosen, for messages */
} interpreter;

static const char HOW_TO_FIX[] =
    "Set " PYTHON_VARIABLE " to a python3 executable (3.8 or later, with a shared libpython) that can import the "
    "FMU's modules (" LOADER_REQUIRED_MODULES "), e.g. " PYTHON_VARIABLE "=/path/to/venv/bin/python.";

static int choose_interpreter(interpreter *py, message *m) {
    const char *variable = getenv(PYTHON_VARIABLE);
    if (variable && *variable) {
        snprintf(py->path, sizeof py->path, "%s", variable);
        py->why = "from " PYTHON_VARIABLE;
        if (is_executable_file(variable)) return 1;
        say(m, PYTHON_VARIABLE "=%s is not an executable file (%s). %s", variable,
            access(variable, F_OK) ? "no such file" : "not executable", HOW_TO_FIX);
        return 0;
    }
    if (is_executable_file(LOADER_RECORDED_PYTHON)) {
        snprintf(py->path, sizeof py->path, "%s", LOADER_RECORDED_PYTHON);
        py->why = "the interpreter recorded when the FMU was built; " PYTHON_VARIABLE " is not set";
        return 1;
    }
    if (python3_on_path(py->path, sizeof py->path)) {
        py->why = *LOADER_RECORDED_PYTHON ? "python3 on PATH; " PYTHON_VARIABLE " is not set and the interpreter "
                                            "recorded when the FMU was built (" LOADER_RECORDED_PYTHON ") does not exist"
                                          : "python3 on PATH; " PYTHON_VARIABLE " is not set";
        return 1;
    }
    say(m, "no Python interpreter found: " PYTHON_VARIABLE " is not set, ");
    if (*LOADER_RECORDED_PYTHON) say(m, "the interpreter recorded when the FMU was built (" LOADER_RECORDED_PYTHON ") does not exist, ");
    say(m, "and there is no python3 on PATH (%s). %s", getenv("PATH") ? getenv("PATH") : "PATH is not set", HOW_TO_FIX);
    return 0;
}

/* ------------------------------------------------------------------ asking the interpreter (one subprocess) */

/* Prints tab-separated records; "end" last.  sys.argv[1:] are the modules to look for. */
static const char PROBE[] =
    "import importlib.util, os, site, sys, sysconfig\n"
    "sys.path[:] = [p for p in sys.path if p not in ('', os.getcwd())]\n"
    "def out(key, value): print('%s\\t%s' % (key, value))\n"
    "out('version', '%d.%d.%d' % sys.version_info[:3])\n"
    "out('executable', sys.executable)\n"
    "out('home', sys.base_prefix if sys.base_prefix == sys.base_exec_prefix "
    "else sys.base_prefix + os.pathsep + sys.base_exec_prefix)\n"
    "cv = sysconfig.get_config_var\n"
    "names = [n for n in (cv('INSTSONAME'), cv('LDLIBRARY')) if n and '.so' in n]\n"
    "for d in (cv('LIBDIR'), cv('LIBPL')):\n"
    "    for n in names:\n"
    "        if d and os.path.isfile(os.path.join(d, n)): out('libpython', os.path.join(d, n))\n"
    "for n in names: out('libpython', n)\n"
    "dirs = site.getsitepackages() + ([site.getusersitepackages()] if site.ENABLE_USER_SITE else [])\n"
    "for d in dirs:\n"
    "    if os.path.isdir(d): out('site', d)\n"
    "for m in sys.argv[1:]:\n"
    "    try:\n"
    "        found = importlib.util.find_spec(m) is not None\n"
    "    except Exception:\n"
    "        found = False\n"
    "    if not found: out('missing', m)\n"
    "out('end', '')\n";

#define MAX_ENTRIES 16

typedef struct {
    char output[65536];                  /* everything the probe printed (stdout and stderr) */
    char *version, *executable, *home;
    char *libpython[MAX_ENTRIES], *site[MAX_ENTRIES], *missing[MAX_ENTRIES];
    int n_libpython, n_site, n_missing, complete;
} probe_result;

static int run_probe(const interpreter *py, probe_result *r, message *m) {
    char modules[] = LOADER_REQUIRED_MODULES;
    char *argv[4 + MAX_ENTRIES] = {(char *)py->path, "-c", (char *)PROBE};
    int argc = 3;
    for (char *save = NULL, *tok = strtok_r(modules, " ", &save); tok && argc < 3 + MAX_ENTRIES; tok = strtok_r(NULL, " ", &save))
        argv[argc++] = tok;
    argv[argc] = NULL;

    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) {
        say(m, "cannot start %s (%s): pipe: %s", py->path, py->why, strerror(errno));
        return 0;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    pid_t pid;
    int rc = posix_spawn(&pid, py->path, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        say(m, "cannot run %s (%s): %s. %s", py->path, py->why, strerror(rc), HOW_TO_FIX);
        return 0;
    }
    size_t used = 0;
    for (;;) {
        ssize_t got = read(fds[0], r->output + used, sizeof r->output - 1 - used);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break;
        used += (size_t)got;
        if (used == sizeof r->output - 1) break;
    }
    r->output[used] = '\0';
    close(fds[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    /* (a host that ignores SIGCHLD makes waitpid fail with ECHILD: the "end" record decides) */

    char *save = NULL;
    for (char *line = strtok_r(r->output, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
        char *tab = strchr(line, '\t');
        if (!tab) continue;
        *tab = '\0';
        char *value = tab + 1;
        if (!strcmp(line, "version")) r->version = value;
        else if (!strcmp(line, "executable")) r->executable = value;
        else if (!strcmp(line, "home")) r->home = value;
        else if (!strcmp(line, "libpython") && r->n_libpython < MAX_ENTRIES) r->libpython[r->n_libpython++] = value;
        else if (!strcmp(line, "site") && r->n_site < MAX_ENTRIES) r->site[r->n_site++] = value;
        else if (!strcmp(line, "missing") && r->n_missing < MAX_ENTRIES) r->missing[r->n_missing++] = value;
        else if (!strcmp(line, "end")) r->complete = 1;
        else *tab = '\t';
    }
    if (!r->complete || !r->version || !r->home) {
        const char *tail = used > 600 ? r->output + used - 600 : r->output;
        say(m, "%s (%s) did not answer as a Python 3 interpreter (exit status %d); its output ends: %s. %s", py->path,
            py->why, WIFEXITED(status) ? WEXITSTATUS(status) : -1, *tail ? tail : "(nothing)", HOW_TO_FIX);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ Python in this process */

/* A libpython that is loaded but not in the global scope (a host loaded it RTLD_LOCAL): its name. */
static int find_loaded_libpython(struct dl_phdr_info *info, size_t size, void *data) {
    (void)size;
    const char *name = info->dlpi_name, *base = name ? strrchr(name, '/') : NULL;
    base = base ? base + 1 : name;
    if (base && !strncmp(base, "libpython3", 10) && strstr(base, ".so")) {
        snprintf((char *)data, 4096, "%s", name);
        return 1;
    }
    return 0;
}

/* 1 when an initialised CPython runs in this process (then pass-through), else 0. */
static int attach_running_python(void) {
    int (*is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!is_init) {
        char name[4096] = "";
        if (dl_iterate_phdr(find_loaded_libpython, name) && *name) {
            void *h = dlopen(name, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL); /* promote it to the global scope */
            if (h) is_init = (int (*)(void))dlsym(h, "Py_IsInitialized");
        }
    }
    if (is_init && is_init()) {
        py_is_initialized = is_init;
        return 1;
    }
    return 0;
}

/* Python source for a string literal holding s (every byte but [A-Za-z0-9/._-] as \xNN). */
static void python_literal(message *code, const char *s) {
    say(code, "b'");
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') || strchr("/._-", *p))
            say(code, "%c", *p);
        else
            say(code, "\\x%02x", *p);
    }
    say(code, "'");
}

#define NEED(var, name)                                                                                           \
    do {                                                                                                          \
        *(void **)&var = dlsym(lib, name);                                                                        \
        if (!var) {                                                                                               \
            say(m, "%s (from %s, %s) has no %s, which this loader needs to start Python. %s", libpath, py.path,    \
                py.why, name, HOW_TO_FIX);                                                                        \
            return 0;                                                                                             \
        }                                                                                                         \
    } while (0)

/* Start CPython in this process (module comment); 1 on success, else 0 and what is wrong in m. */
static int start_python(message *m) {
    interpreter py;
    static probe_result r; /* large; only ever used under the lock */
    memset(&r, 0, sizeof r);
    if (!choose_interpreter(&py, m) || !run_probe(&py, &r, m)) return 0;
    int major = 0, minor = 0;
    if (sscanf(r.version, "%d.%d", &major, &minor) != 2 || major != 3 || minor < 8) {
        say(m, "%s (%s) is Python %s; this FMU needs CPython 3.8 or later. %s", py.path, py.why, r.version, HOW_TO_FIX);
        return 0;
    }
    if (r.n_missing) {
        int other = r.executable && strcmp(r.executable, py.path);
        say(m, "%s (Python %s%s%s; %s) cannot import", py.path, r.version, other ? " at " : "", other ? r.executable : "",
            py.why);
        for (int i = 0; i < r.n_missing; i++) say(m, "%s %s", i ? "," : "", r.missing[i]);
        say(m, ", which this FMU's Python code needs. Install %s into that Python (%s -m pip install %s", r.n_missing > 1 ? "them" : "it",
            py.path, r.missing[0]);
        for (int i = 1; i < r.n_missing; i++) say(m, " %s", r.missing[i]);
        say(m, ") or set " PYTHON_VARIABLE " to a Python that has %s.", r.n_missing > 1 ? "them" : "it");
        return 0;
    }
    void *lib = NULL;
    const char *libpath = NULL;
    char first_error[1024] = "";
    for (int i = 0; i < r.n_libpython && !lib; i++) {
        lib = dlopen(r.libpython[i], RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
        libpath = r.libpython[i];
        if (!lib && !*first_error) snprintf(first_error, sizeof first_error, "%s", dlerror());
    }
    if (!lib) {
        say(m, "%s (Python %s; %s) has no loadable shared libpython (%s). Use a Python built with --enable-shared "
               "(Debian/Ubuntu: the libpython3.X package). %s",
            py.path, r.version, py.why, *first_error ? first_error : "its sysconfig names none", HOW_TO_FIX);
        return 0;
    }
    int (*is_init)(void), (*initialize_ex)(int), (*run_string)(const char *, void *);
    void (*set_program_name)(const wchar_t *), (*set_home)(const wchar_t *);
    wchar_t *(*decode_locale)(const char *, size_t *);
    void *(*save_thread)(void);
    NEED(is_init, "Py_IsInitialized");
    NEED(decode_locale, "Py_DecodeLocale");
    NEED(set_program_name, "Py_SetProgramName");
    NEED(set_home, "Py_SetPythonHome");
    NEED(initialize_ex, "Py_InitializeEx");
    NEED(run_string, "PyRun_SimpleStringFlags");
    NEED(save_thread, "PyEval_SaveThread");
    NEED(py_eval_restore_thread, "PyEval_RestoreThread");
    NEED(py_finalize_ex, "Py_FinalizeEx");
    int (*global_is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (global_is_init && global_is_init != is_init) {
        Dl_info other;
        say(m, "another libpython (%s) is already loaded in this process but not initialised; set " PYTHON_VARIABLE
               " to the Python it belongs to (now: %s, %s).",
            dladdr((void *)global_is_init, &other) && other.dli_fname ? other.dli_fname : "?", py.path, py.why);
        return 0;
    }
    /* A loader that starts Python owns it until the process ends: never unloaded (its exit handler stays). */
    char self[4096];
    if (!own_path(self, sizeof self) || !dlopen(self, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE)) {
        { const char *why = dlerror(); say(m, "cannot keep this FMU's binary loaded (RTLD_NODELETE): %s", why ? why : "dladdr failed"); }
        return 0;
    }
    /* The strings must outlive the interpreter: never freed. */
    wchar_t *program = decode_locale(r.executable && *r.executable ? r.executable : py.path, NULL);
    wchar_t *home = decode_locale(r.home, NULL);
    if (!program || !home) {
        say(m, "cannot decode the paths of %s in the current locale", py.path);
        return 0;
    }
    set_program_name(program);
    set_home(home);
    initialize_ex(0); /* 0: no signal handlers, the host keeps its own */
    if (!is_init()) {
        say(m, "Py_InitializeEx of %s (%s) failed", libpath, py.path);
        return 0;
    }
    message code = {""};
    say(&code, "import os, site, sys\nfor d in [");
    for (int i = 0; i < r.n_site; i++) {
        python_literal(&code, r.site[i]);
        say(&code, ", ");
    }
    say(&code, "]:\n    d = os.fsdecode(d)\n    if d not in sys.path:\n        site.addsitedir(d)\n");
    int site_failed = run_string(code.text, NULL);
    py_is_initialized = is_init;
    started_thread = pthread_self();
    started_thread_state = save_thread(); /* release the GIL: pythonfmu takes it per call (PyGILState_Ensure) */
    mode = PYTHON_STARTED_HERE;
    if (site_failed) {
        say(m, "Python started from %s, but adding its site-packages failed (traceback on stderr)", py.path);
        return 0;
    }
    return 1;
}
#undef NEED

/* ------------------------------------------------------------------ pythonfmu's binary */

#define LOAD(name, params, args)                                                                                   \
    if (!(*(void **)&inner.name = dlsym(h, #name))) missing = #name;
static int load_pythonfmu(message *m) {
    char path[4096];
    if (!own_path(path, sizeof path)) {
        say(m, "cannot find the directory of this FMU's binary (dladdr failed)");
        return 0;
    }
    char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path + 1) : 0;
    if (dir_len + sizeof PYTHONFMU_BINARY > sizeof path) {
        say(m, "path too long: %s", path);
        return 0;
    }
    memcpy(path + dir_len, PYTHONFMU_BINARY, sizeof PYTHONFMU_BINARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        say(m, "cannot load pythonfmu's binary %s: %s", path, dlerror());
        return 0;
    }
    const char *missing = NULL;
    FMI2_STATUS_FUNCTIONS(LOAD)
    LOAD(fmi2GetTypesPlatform, , )
    LOAD(fmi2GetVersion, , )
    LOAD(fmi2Instantiate, , )
    LOAD(fmi2FreeInstance, , )
    LOAD(finalizePythonInterpreter, , )
    if (missing) {
        memset(&inner, 0, sizeof inner);
        dlclose(h);
        say(m, "%s does not export %s (not pythonfmu 0.7's binary?)", path, missing);
        return 0;
    }
    inner_handle = h;
    return 1;
}
#undef LOAD

/* ------------------------------------------------------------------ exit and unload */

static void release_pythonfmu_state(void) {
    void (*finalize)(void) = inner.finalizePythonInterpreter;
    inner.finalizePythonInterpreter = NULL;
    if (finalize) finalize();
}

static void at_exit(void) {
    exiting = 1;
    release_pythonfmu_state(); /* before pythonfmu's static destructors, registered earlier */
    if (mode == PYTHON_STARTED_HERE && started_thread_state && pthread_equal(pthread_self(), started_thread) &&
        py_is_initialized()) {
        py_eval_restore_thread(started_thread_state);
        started_thread_state = NULL;
        py_finalize_ex();
    }
}

/* dlclose of this loader (never after it started Python: it is then RTLD_NODELETE).  At process exit,
 * at_exit has already run and the dynamic loader unloads pythonfmu's binary itself. */
__attribute__((destructor)) static void on_unload(void) {
    if (exiting) return;
    release_pythonfmu_state();
    if (inner_handle) {
        memset(&inner, 0, sizeof inner);
        dlclose(inner_handle);
        inner_handle = NULL;
    }
}

/* ------------------------------------------------------------------ the FMI functions */

EXPORT const char *fmi2GetTypesPlatform(void) { return inner.fmi2GetTypesPlatform ? inner.fmi2GetTypesPlatform() : "default"; }

EXPORT const char *fmi2GetVersion(void) { return inner.fmi2GetVersion ? inner.fmi2GetVersion() : "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid, fmi2String resourceURI,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    message m = {""};
    int ready;
    pthread_mutex_lock(&lock);
    if (mode == PYTHON_NONE && attach_running_python()) mode = PYTHON_PASS_THROUGH;
    ready = (mode != PYTHON_NONE || start_python(&m)) && (inner_handle || load_pythonfmu(&m));
    pthread_mutex_unlock(&lock);
    if (!ready) {
        message full = {""};
        say(&full, LOADER_MODEL_IDENTIFIER " FMU: fmi2Instantiate failed: %s", m.text);
        log_to_host(functions, instanceName, fmi2Error, "logStatusError", full.text);
        return NULL;
    }
    fmi2Component c = inner.fmi2Instantiate(instanceName, fmuType, guid, resourceURI, functions, visible, loggingOn);
    pthread_mutex_lock(&lock);
    if (!exit_handler_registered) /* pythonfmu's static PyState exists now: run before its destructor */
        exit_handler_registered = atexit(at_exit) == 0;
    pthread_mutex_unlock(&lock);
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    /* After Python was finalised (exit in progress) pythonfmu cannot release the instance: leave it. */
    if (inner.fmi2FreeInstance && c && py_is_initialized && py_is_initialized()) inner.fmi2FreeInstance(c);
}

#define FORWARD(name, params, args)                                                                                \
    EXPORT fmi2Status name params { return inner.name ? inner.name args : fmi2Error; }
FMI2_FORWARDED_FUNCTIONS(FORWARD)
#undef FORWARD

/* ------------------------------------------------------------------ refused FMU states
 *
 * pythonfmu 0.7 turns a Python exception in any call into fmi2Fatal and drops the instance's Python
 * object, and its state functions have no other way to fail.  So the slaves of this project never
 * raise in them: a state they cannot take, read or apply is a state object whose attribute `refused`
 * says why (fmu_support/slave.py, FmuState; pythonfmu's fmi2FMUstate is that Python object).  After
 * fmi2GetFMUstate, fmi2DeSerializeFMUstate and fmi2SetFMUstate the loader looks at it, under the
 * GIL, and answers fmi2Error for a refused state: Get and DeSerialize free it and return NULL
 * (DeSerialize first hands it to fmi2SetFMUstate, where the instance logs why and stays as it was);
 * a refused Set has left the instance as it was (the slave's transaction) and logged why. */

static struct {
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    void *(*get_attr)(void *, const char *);
    int (*is_true)(void *);
    void (*dec_ref)(void *);
    void (*err_clear)(void);
    int resolved; /* 1 found, -1 missing (then no state is seen as refused) */
} py_api;

static int resolve_py_api(void) {
    pthread_mutex_lock(&lock);
    if (!py_api.resolved) {
        *(void **)&py_api.gil_ensure = dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
        *(void **)&py_api.gil_release = dlsym(RTLD_DEFAULT, "PyGILState_Release");
        *(void **)&py_api.get_attr = dlsym(RTLD_DEFAULT, "PyObject_GetAttrString");
        *(void **)&py_api.is_true = dlsym(RTLD_DEFAULT, "PyObject_IsTrue");
        *(void **)&py_api.dec_ref = dlsym(RTLD_DEFAULT, "Py_DecRef");
        *(void **)&py_api.err_clear = dlsym(RTLD_DEFAULT, "PyErr_Clear");
        py_api.resolved = py_api.gil_ensure && py_api.gil_release && py_api.get_attr && py_api.is_true &&
                                  py_api.dec_ref && py_api.err_clear ? 1 : -1;
    }
    pthread_mutex_unlock(&lock);
    return py_api.resolved == 1;
}

/* 1 when the slave marked the state refused (a non-empty `refused`), else 0. */
static int state_refused(fmi2FMUstate s) {
    if (!s || !resolve_py_api()) return 0;
    int gil = py_api.gil_ensure();
    void *why = py_api.get_attr(s, "refused");
    int refused = 0;
    if (why) {
        refused = py_api.is_true(why) == 1;
        py_api.dec_ref(why);
    }
    py_api.err_clear(); /* no attribute (another slave's state) or an error in IsTrue: not refused */
    py_api.gil_release(gil);
    return refused;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!inner.fmi2GetFMUstate) return fmi2Error;
    fmi2Status status = inner.fmi2GetFMUstate(c, s);
    if (status == fmi2OK && state_refused(*s)) { /* the slave logged why */
        inner.fmi2FreeFMUstate(c, s);
        *s = NULL;
        return fmi2Error;
    }
    return status;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    if (!inner.fmi2SetFMUstate) return fmi2Error;
    fmi2Status status = inner.fmi2SetFMUstate(c, s);
    return status == fmi2OK && state_refused(s) ? fmi2Error : status;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size, fmi2FMUstate *s) {
    if (!inner.fmi2DeSerializeFMUstate) return fmi2Error;
    fmi2Status status = inner.fmi2DeSerializeFMUstate(c, data, size, s);
    if (status == fmi2OK && state_refused(*s)) {
        inner.fmi2SetFMUstate(c, *s); /* a refused state changes nothing: the instance logs why */
        inner.fmi2FreeFMUstate(c, s);
        *s = NULL;
        return fmi2Error;
    }
    return status;
}
