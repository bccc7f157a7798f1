/*
 * solver_loader.h -- which BLASFEO the controller FMU's solver runs on, and
 * loading it.
 *
 * HPIPM does its linear algebra in BLASFEO.  The FMU's binary ships CasADi's
 * generic BLASFEO (libblasfeo.so.0, which libhpipm.so needs) and, where the
 * export had it, the Haswell build (AVX2 and FMA kernels, about twice as fast
 * on these QPs) as libblasfeo-haswell.so.  Its solver (solver.c and the
 * generated code) is the library libodin_nmpc_solver.so, linked against
 * libhpipm.so; ODIN_NMPC.so does not link it.  At the first instantiation in
 * a process, nmpc_solver_load decides as odin_cosim.control.blasfeo does,
 * from $ODIN_COSIM_BLASFEO:
 *
 *   unset, empty or "auto"  libblasfeo-haswell.so where it is beside ODIN_NMPC.so
 *                           and the CPU has AVX2 and FMA; otherwise the generic one
 *   "generic"               the generic one
 *   a path                  that library, where the file is there and the CPU has AVX2 and FMA
 *
 * loads the chosen library into the global scope first (so that HPIPM's
 * BLASFEO calls resolve to its kernels, whatever the loader of the FMU), then
 * libodin_nmpc_solver.so, and looks up the driver's functions (solver.h).
 * Built from sources/ (no NMPC_SPLIT_SOLVER) the solver is linked in: nothing
 * is loaded and the kernel is whatever BLASFEO the importer linked.
 */
#ifndef ODIN_NMPC_SOLVER_LOADER_H
#define ODIN_NMPC_SOLVER_LOADER_H

#include <stddef.h>

#define NMPC_SOLVER_LIBRARY_FILE "libodin_nmpc_solver.so"
#define NMPC_HASWELL_BLASFEO_FILE "libblasfeo-haswell.so"
#define NMPC_BLASFEO_ENV "ODIN_COSIM_BLASFEO"

/* Load the solver once per process (later calls return what the first did).  `kernel` gets the
   BLASFEO and why ("haswell: the CPU has avx2 and fma", "generic: ODIN_COSIM_BLASFEO=generic", ...);
   0, or -1 with a message naming the library and the loader's error. */
int nmpc_solver_load(char *kernel, size_t kernel_size, char *error, size_t error_size);

#endif /* ODIN_NMPC_SOLVER_LOADER_H */
