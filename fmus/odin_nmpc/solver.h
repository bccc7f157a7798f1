/*
 * solver.h -- the plain C interface of the fast solver's SQP driver (odin_sqp.c,
 * compiled unchanged in solver.c with the generated OCP functions and tables).
 * See odin_sqp.c's header for the vectors; the FMU passes what
 * odin_cosim.control.fast_solver.FastSolver passes.
 *
 * Two builds (solver_loader.h):
 *   - the FMU's binary (NMPC_SPLIT_SOLVER defined): the driver is the library
 *     libodin_nmpc_solver.so beside ODIN_NMPC.so, and these names are function
 *     pointers that nmpc_solver_load fills, after it has loaded the BLASFEO for
 *     this CPU;
 *   - a build from sources/ (buildDescription.xml, an importer's compiler):
 *     solver.c is compiled into the one library and these are its functions.
 */
#ifndef ODIN_NMPC_SOLVER_H
#define ODIN_NMPC_SOLVER_H

#ifdef NMPC_SPLIT_SOLVER
extern int (*odin_sqp_dims)(int *out);
extern void *(*odin_sqp_create)(const double *setup);
extern void (*odin_sqp_free)(void *solver);
extern int (*odin_sqp_solve)(void *solver, const double *w0, const double *p, const double *run, double *w,
                             double *lam_x, double *lam_g, double *info);
extern int (*odin_sqp_prepare)(void *solver, const double *w, const double *p, const double *run, double *info);
extern int (*odin_sqp_feedback)(void *solver, const double *dx0, double *w, double *lam_x, double *lam_g,
                                double *info);
extern int (*odin_sqp_set_bounds)(void *solver, const double *lbw, const double *ubw);
#else
int odin_sqp_dims(int *out);
void *odin_sqp_create(const double *setup);
void odin_sqp_free(void *solver);
int odin_sqp_solve(void *solver, const double *w0, const double *p, const double *run, double *w, double *lam_x,
                   double *lam_g, double *info);
int odin_sqp_prepare(void *solver, const double *w, const double *p, const double *run, double *info);
int odin_sqp_feedback(void *solver, const double *dx0, double *w, double *lam_x, double *lam_g, double *info);
int odin_sqp_set_bounds(void *solver, const double *lbw, const double *ubw);
#endif

#endif /* ODIN_NMPC_SOLVER_H */
