/*
 * solver.c -- the fast solver's SQP driver as one translation unit, as
 * odin_cosim.control.fast_solver compiles it: the declarations of the
 * CasADi-generated functions (odin_nmpc_casadi.h; their code is
 * odin_nmpc_casadi.c), the problem tables (odin_nmpc_tables.h, written by
 * odin_cosim.control._hpipm_driver.problem_tables), then the driver
 * odin_sqp.c itself, unchanged.  Built from sources/ into the FMU's one
 * library, its functions are not exported (CASADI_SYMBOL_EXPORT is empty and
 * the FMU is compiled with -fvisibility=hidden); the export's binary compiles
 * it alone, with NMPC_SOLVER_LIBRARY, into libodin_nmpc_solver.so, which
 * exports the odin_sqp_* functions only (solver_loader.c looks them up).
 * solver.h declares them for controller.c.
 */
#define _POSIX_C_SOURCE 200112L /* posix_memalign, clock_gettime under -std=c99 */
#ifdef NMPC_SOLVER_LIBRARY /* the FMU binary's libodin_nmpc_solver.so: ODIN_NMPC.so looks the driver up */
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("default")))
#else
#define CASADI_SYMBOL_EXPORT
#endif

#include "odin_nmpc_casadi.h"
#include "odin_nmpc_tables.h"
#include "odin_sqp.c"
