/* Minimal non-Python FMI 2.0 co-simulation host for fmus/taff.fmu (Linux): load the shared object,
 * instantiate, initialise, take 3 steps of 10 s with no inputs set, read roe_est_da (vr 50) and
 * nav_flags (vr 71), terminate, free.  It checks that the pythonfmu FMU loads and steps outside
 * Python; it is not a simulation.  See README.md, "Using the TAFF FMU in another simulator".
 *
 *   unzip fmus/taff.fmu -d build/taff_fmu && gcc -o fmi2_c_host docs/examples/fmi2_c_host.c -ldl
 *   GUID=$(grep -o 'guid="[^"]*"' build/taff_fmu/modelDescription.xml | head -1 | cut -d'"' -f2)
 *   LD_PRELOAD=... PYTHONHOME=... PYTHONPATH=... PYTHONMALLOC=malloc \
 *     ./fmi2_c_host "$PWD/build/taff_fmu" "$GUID" build/taff_fmu/binaries/linux64/Taff.so
 */
#include <stdio.h>
#include <stdlib.h>
#include <stdarg.h>
#include <dlfcn.h>
typedef void* C; typedef unsigned int VR;
typedef struct { void (*logger)(void*, const char*, int, const char*, const char*, ...); void* (*alloc)(size_t, size_t); void (*freem)(void*); void* step; void* env; } CB;
static void logger(void* e, const char* n, int s, const char* c, const char* m, ...) { va_list a; va_start(a, m); printf("[log %s %d] ", n, s); vprintf(m, a); printf("\n"); va_end(a); }
int main(int argc, char** argv) {
  if (argc < 4) { fprintf(stderr, "usage: %s UNZIPPED_FMU_DIR GUID PATH/TO/Taff.so\n", argv[0]); return 64; }
  void* h = dlopen(argv[3], RTLD_NOW);
  if (!h) { printf("dlopen failed: %s\n", dlerror()); return 1; }
  C (*inst)(const char*, int, const char*, const char*, const CB*, int, int) = dlsym(h, "fmi2Instantiate");
  int (*setup)(C, int, double, double, int, double) = dlsym(h, "fmi2SetupExperiment");
  int (*enter)(C) = dlsym(h, "fmi2EnterInitializationMode"); int (*exitm)(C) = dlsym(h, "fmi2ExitInitializationMode");
  int (*dostep)(C, double, double, int) = dlsym(h, "fmi2DoStep");
  int (*getr)(C, const VR*, size_t, double*) = dlsym(h, "fmi2GetReal"); int (*geti)(C, const VR*, size_t, int*) = dlsym(h, "fmi2GetInteger");
  void (*freei)(C) = dlsym(h, "fmi2FreeInstance"); int (*term)(C) = dlsym(h, "fmi2Terminate");
  CB cb = { logger, calloc, free, 0, 0 };
  char uri[4096]; snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
  C c = inst("taff", 1, argv[2], uri, &cb, 0, 1);
  if (!c) { printf("fmi2Instantiate returned NULL\n"); return 2; }
  printf("setup %d enter %d exit %d\n", setup(c, 0, 0.0, 0, 0, 0.0), enter(c), exitm(c));
  for (int k = 0; k < 3; k++) printf("step %d: %d\n", k, dostep(c, 10.0 * k, 10.0, 1));
  VR vr[2] = {50, 71}; double r; int flags; getr(c, vr, 1, &r); geti(c, vr + 1, 1, &flags);
  printf("roe_est_da %g nav_flags %d\n", r, flags);
  printf("terminate %d\n", term(c)); fflush(stdout); freei(c); printf("freed\n"); fflush(stdout); return 0;
}
