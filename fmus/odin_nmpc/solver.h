/*
 * solver.h -- the plain C interface of the fast solver's SQP driver (odin_sqp.c,
 * compiled unchanged in solver.c with the generated OCP functions and tables).
 * See odin_sqp.c's header for the vectors; the FMU passes what
 * odin_cosim.control.fast_solver.FastSolver passes.
 */
#ifndef ODIN_NMPC_SOLVER_H
#define ODIN_NMPC_SOLVER_H

int odin_sqp_dims(int *out);
void *odin_sqp_create(const double *setup);
void odin_sqp_free(void *solver);
int odin_sqp_solve(void *solver, const double *w0, const double *p, const double *run, double *w, double *lam_x,
                   double *lam_g, double *info);

#endif /* ODIN_NMPC_SOLVER_H */
