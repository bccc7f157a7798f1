/*
 * solver.c -- the fast solver's SQP driver as one translation unit, as
 * odin_cosim.control.fast_solver compiles it: the declarations of the
 * CasADi-generated functions (odin_nmpc_casadi.h; their code is
 * odin_nmpc_casadi.c), the problem tables (odin_nmpc_tables.h, written by
 * odin_cosim.control._hpipm_driver.problem_tables), then the driver
 * odin_sqp.c itself, unchanged.  Its functions are not exported from the FMU's
 * library (CASADI_SYMBOL_EXPORT is empty here and the FMU is compiled with
 * -fvisibility=hidden); solver.h declares them for controller.c.
 */
#define _POSIX_C_SOURCE 200112L /* posix_memalign, clock_gettime under -std=c99 */
#define CASADI_SYMBOL_EXPORT

#include "odin_nmpc_casadi.h"
#include "odin_nmpc_tables.h"
#include "odin_sqp.c"
