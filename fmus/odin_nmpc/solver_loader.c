/*
 * solver_loader.c -- see solver_loader.h.
 */
#define _GNU_SOURCE /* dladdr */

#include "solver_loader.h"

#include <stdio.h>
#include <string.h>

#ifdef NMPC_SPLIT_SOLVER

#include <dlfcn.h>
#include <pthread.h>
#include <stdlib.h>
#include <unistd.h>

#include "solver.h"

int (*odin_sqp_dims)(int *out) = NULL;
void *(*odin_sqp_create)(const double *setup) = NULL;
void (*odin_sqp_free)(void *solver) = NULL;
int (*odin_sqp_solve)(void *solver, const double *w0, const double *p, const double *run, double *w, double *lam_x,
                      double *lam_g, double *info) = NULL;
int (*odin_sqp_prepare)(void *solver, const double *w, const double *p, const double *run, double *info) = NULL;
int (*odin_sqp_feedback)(void *solver, const double *dx0, double *w, double *lam_x, double *lam_g,
                         double *info) = NULL;
int (*odin_sqp_set_bounds)(void *solver, const double *lbw, const double *ubw) = NULL;

static pthread_once_t loaded_once = PTHREAD_ONCE_INIT;
static int load_status = -1;
static char load_kernel[4096 + 256];
static char load_error[4096 + 4096 + 256]; /* room for the paths and dlerror() */

static int cpu_has_avx2_fma(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return 0;
#endif
}

/* The folder of this library (ODIN_NMPC.so), with a trailing '/'; 0, or -1. */
static int own_folder(char *folder, size_t size) {
    Dl_info info;
    if (!dladdr((void *)&nmpc_solver_load, &info) || info.dli_fname == NULL) return -1;
    const char *slash = strrchr(info.dli_fname, '/');
    size_t n = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (n + 1 > size) return -1;
    memcpy(folder, info.dli_fname, n);
    folder[n] = '\0';
    return 0;
}

/* The BLASFEO to load first into `path` (empty: the generic one, which libhpipm.so brings), and why. */
static void choose_blasfeo(const char *folder, char *path, size_t size) {
    const char *named = getenv(NMPC_BLASFEO_ENV);
    const int flags = cpu_has_avx2_fma();
    path[0] = '\0';
    if (named != NULL && strcmp(named, "generic") == 0) {
        snprintf(load_kernel, sizeof load_kernel, "generic: %s=generic", NMPC_BLASFEO_ENV);
    } else if (named != NULL && named[0] != '\0' && strcmp(named, "auto") != 0) {
        if (access(named, R_OK) != 0) {
            snprintf(load_kernel, sizeof load_kernel, "generic: %s=%s is not a file", NMPC_BLASFEO_ENV, named);
        } else if (!flags) {
            snprintf(load_kernel, sizeof load_kernel, "generic: the CPU lacks avx2 or fma (%s=%s)", NMPC_BLASFEO_ENV,
                     named);
        } else {
            snprintf(path, size, "%s", named);
            snprintf(load_kernel, sizeof load_kernel, "named: %s=%s", NMPC_BLASFEO_ENV, named);
        }
    } else if (!flags) {
        snprintf(load_kernel, sizeof load_kernel, "generic: the CPU lacks avx2 or fma");
    } else {
        snprintf(path, size, "%s%s", folder, NMPC_HASWELL_BLASFEO_FILE);
        if (access(path, R_OK) != 0) {
            path[0] = '\0';
            snprintf(load_kernel, sizeof load_kernel, "generic: no %s beside ODIN_NMPC.so", NMPC_HASWELL_BLASFEO_FILE);
        } else {
            snprintf(load_kernel, sizeof load_kernel, "haswell: the CPU has avx2 and fma");
        }
    }
}

static int look_up(void *library, const char *name, void **target) {
    *target = dlsym(library, name);
    if (*target == NULL) {
        snprintf(load_error, sizeof load_error, "%s has no function %s: %s", NMPC_SOLVER_LIBRARY_FILE, name,
                 dlerror());
        return -1;
    }
    return 0;
}

static void load(void) {
    char folder[4096], blasfeo[4096 + 64], solver[4096 + 64];
    if (own_folder(folder, sizeof folder) != 0) {
        snprintf(load_error, sizeof load_error, "cannot tell the folder of ODIN_NMPC.so (dladdr), so not where %s is",
                 NMPC_SOLVER_LIBRARY_FILE);
        return;
    }
    choose_blasfeo(folder, blasfeo, sizeof blasfeo);
    if (blasfeo[0] != '\0' && dlopen(blasfeo, RTLD_NOW | RTLD_GLOBAL) == NULL) {
        /* a library that does not load: the generic one, as odin_cosim.control.fast_solver does */
        snprintf(load_kernel, sizeof load_kernel, "generic: %s does not load (%s)", blasfeo, dlerror());
    }
    snprintf(solver, sizeof solver, "%s%s", folder, NMPC_SOLVER_LIBRARY_FILE);
    void *library = dlopen(solver, RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        snprintf(load_error, sizeof load_error, "the solver %s does not load: %s", solver, dlerror());
        return;
    }
    /* the POSIX way to store a function from dlsym: through a void ** to the pointer */
    if (look_up(library, "odin_sqp_dims", (void **)&odin_sqp_dims) ||
        look_up(library, "odin_sqp_create", (void **)&odin_sqp_create) ||
        look_up(library, "odin_sqp_free", (void **)&odin_sqp_free) ||
        look_up(library, "odin_sqp_solve", (void **)&odin_sqp_solve) ||
        look_up(library, "odin_sqp_prepare", (void **)&odin_sqp_prepare) ||
        look_up(library, "odin_sqp_feedback", (void **)&odin_sqp_feedback) ||
        look_up(library, "odin_sqp_set_bounds", (void **)&odin_sqp_set_bounds)) {
        return;
    }
    load_status = 0; /* the library stays loaded for the process: instances share its code, not its memory */
}

int nmpc_solver_load(char *kernel, size_t kernel_size, char *error, size_t error_size) {
    pthread_once(&loaded_once, load);
    snprintf(kernel, kernel_size, "%s", load_kernel);
    if (load_status != 0) snprintf(error, error_size, "%s", load_error);
    return load_status;
}

#else /* built from sources: the solver is linked into this library */

int nmpc_solver_load(char *kernel, size_t kernel_size, char *error, size_t error_size) {
    (void)error;
    (void)error_size;
    snprintf(kernel, kernel_size, "linked: the BLASFEO this library was linked against (built from sources)");
    return 0;
}

#endif
