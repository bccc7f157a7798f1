/* ------------------------------------------------------------------------
 * odin-cosim fast NMPC driver: Gauss-Newton SQP with a merit line search,
 * each iteration solving the stage-wise QP with HPIPM (optionally partially
 * condensed).
 *
 * This file is compiled as one translation unit together with
 *   - the CasADi-generated functions odin_qp_data(w, p) -> (qp, merit) (the QP
 *     data of the current iterate, see _ocp_structure._Layout, and the merit
 *     terms [f, violation] there) and odin_merit(w, p) -> (f, violation) (cost
 *     and l1 constraint violation alone, for the line search's trial points),
 *   - the problem tables (macros ODIN_* and static const arrays odin_*)
 *     written by odin_cosim.control._hpipm_driver.problem_tables,
 * which come first in the file.  The tables are constant; every piece of
 * mutable state lives in one odin_solver struct per instance, created by
 * odin_sqp_create and released by odin_sqp_free, so any number of solvers
 * share one loaded library and never each other's workspaces.  An instance
 * is not reentrant (one solve at a time).
 *
 * Plain C ABI (called through ctypes):
 *   int    odin_sqp_dims(int *out)             out: NW, NP, NG, N_SETUP, N_RUN, N_INFO
 *   void  *odin_sqp_create(const double *setup)  NULL when out of memory
 *   void   odin_sqp_free(void *solver)
 *   int    odin_sqp_set_bounds(void *solver, const double *lbw, const double *ubw)
 *          the bounds of the controls for the following solves (NW each, the
 *          problem's own at the other variables); NULL, NULL: the compiled ones
 *          again.  Returns 0, 1 for a NULL solver or only one NULL vector, 2 when
 *          the workspaces could not be re-created.
 *   int    odin_sqp_solve(void *solver, const double *w0, const double *p,
 *                         const double *run, double *w, double *lam_x,
 *                         double *lam_g, double *info)
 *          returns 0, or 1 for a NULL argument, 2 when a workspace could not
 *          be re-created (out of memory).
 *   int    odin_sqp_prepare(void *solver, const double *w, const double *p,
 *                          const double *run, double *info)
 *          real-time iteration, preparation phase: the QP data at the
 *          linearization point w (its X_0 the predicted initial state, which
 *          p holds too), set into HPIPM, and the condensed matrices when
 *          partially condensing; run[8] selects the path rows as in a solve.
 *          info[0]: 0 prepared, 3 non-finite data; info[6] ms of QP data,
 *          info[8] ms in all.  Returns 0, 1 for a NULL argument, 2 when a
 *          workspace could not be re-created.
 *   int    odin_sqp_feedback(void *solver, const double *dx0, double *w,
 *                           double *lam_x, double *lam_g, double *info)
 *          feedback phase: the prepared QP with the initial-state rows moved
 *          by dx0 (the measured initial state minus the predicted one, in the
 *          order of the initial-state rows), one full Gauss-Newton step from
 *          the linearization point (no line search).  info as a solve's
 *          (status 0 one step taken, 2 QP failed, 3 non-finite).  Returns 0,
 *          1 for a NULL argument, 3 when nothing is prepared, 2 as above.
 * ---------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_sol.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_part_cond.h"

#define ODIN_N_SETUP 7 /* qp_iter_max, qp_tol, qp_tol_comp, n2, mode, ric_alg, mu0 */
#define ODIN_N_RUN 9   /* max_iter, tol, min_iter, convergence, line_search, max_backtracks, armijo, rho_factor,
                        path_rows (rows of every stage's path constraints HPIPM gets: the first ones; < 0 all) */
#define ODIN_N_INFO 12
#define ODIN_MAX_BLOCKS 24

typedef struct odin_solver {
  /* HPIPM objects; their memory is in blocks[] */
  struct d_ocp_qp_dim dim, dim2;
  struct d_ocp_qp qp, qp2;
  struct d_ocp_qp_sol sol, sol2;
  struct d_ocp_qp_ipm_arg arg;
  struct d_ocp_qp_ipm_ws ws;
  struct d_part_cond_qp_arg pc_arg;
  struct d_part_cond_qp_ws pc_ws;
  void *blocks[ODIN_MAX_BLOCKS];
  int n_blocks, n2;
  int rows; /* path rows per stage given to HPIPM (at most odin_ng[k]); < 0: all */
  int block[ODIN_N + 1];
  int nx[ODIN_N + 1], nu[ODIN_N + 1], nbx[ODIN_N + 1], nbu[ODIN_N + 1], ng[ODIN_N + 1], ns[ODIN_N + 1];
  double setup[ODIN_N_SETUP];
  /* CasADi work vectors, shared by odin_qp_data and odin_merit */
  const casadi_real **argv;
  casadi_real **resv;
  casadi_int *iwk;
  casadi_real *wk;
  /* iteration data */
  double *data;  /* ODIN_NQP: QP data of the current iterate */
  double *dz;    /* ODIN_NZ: QP step, lifted */
  double *trial; /* ODIN_NW: line-search trial point */
  double *tmp;   /* 8 * ODIN_NZ + 64 scratch */
  double *lam;   /* ODIN_NG: multipliers of the current QP (penalty weight) */
  double merit[2]; /* cost and constraint violation at the current iterate (from odin_qp_data) */
  /* runtime bounds of the controls (odin_sqp_set_bounds): NW each; used where have_bounds */
  double *lbw, *ubw;
  int have_bounds;
  int nbue[ODIN_N + 1]; /* controls fixed by the runtime bounds (lbw == ubw): HPIPM's equality boxes */
  int *idxbue;          /* their indices among each stage's bounded controls (odin_off_bu[k] onwards) */
  const double *iterate; /* the current iterate while odin_set_qp runs (for the runtime bounds) */
  /* real-time iteration (odin_sqp_prepare / odin_sqp_feedback) */
  double *lin;   /* ODIN_NW: the linearization point of the prepared QP */
  int prepared;  /* the QP in s->qp (and its condensed matrices) belongs to s->lin; a solve clears it */
} odin_solver;

static double odin_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void *odin_alloc(hpipm_size_t size) {
  void *ptr = 0;
  if (posix_memalign(&ptr, 64, size ? size : 64) != 0) return 0;
  memset(ptr, 0, size ? size : 64);
  return ptr;
}

/* an HPIPM memory block owned by the instance (NULL when exhausted) */
static void *odin_block(odin_solver *s, hpipm_size_t size) {
  void *ptr;
  if (s->n_blocks >= ODIN_MAX_BLOCKS) return 0;
  ptr = odin_alloc(size);
  if (ptr) s->blocks[s->n_blocks++] = ptr;
  return ptr;
}

static void odin_free_hpipm(odin_solver *s) {
  int i;
  for (i = 0; i < s->n_blocks; ++i) free(s->blocks[i]);
  s->n_blocks = 0;
}

#define ODIN_NEED(ptr) do { if (!(ptr)) return 1; } while (0)

/* (re)creates every HPIPM object of the instance from s->setup */
static int odin_create_hpipm(odin_solver *s) {
  int k, n2 = (int) s->setup[3];
  void *mem;
  odin_free_hpipm(s);
  s->prepared = 0;
  for (k = 0; k <= ODIN_N; ++k) {
    s->nx[k] = odin_nx[k]; s->nu[k] = odin_nu[k]; s->nbx[k] = odin_nbx[k]; s->nbu[k] = odin_nbu[k];
    s->ng[k] = (s->rows >= 0 && s->rows < odin_ng[k]) ? s->rows : odin_ng[k]; s->ns[k] = 0;
  }
  ODIN_NEED(mem = odin_block(s, d_ocp_qp_dim_memsize(ODIN_N)));
  d_ocp_qp_dim_create(ODIN_N, &s->dim, mem);
  d_ocp_qp_dim_set_all(s->nx, s->nu, s->nbx, s->nbu, s->ng, s->ns, &s->dim);
  d_ocp_qp_dim_set_nbxe(0, odin_nbx[0], &s->dim);
  for (k = 0; k <= ODIN_N; ++k) if (s->nbue[k]) d_ocp_qp_dim_set_nbue(k, s->nbue[k], &s->dim);
  ODIN_NEED(mem = odin_block(s, d_ocp_qp_memsize(&s->dim)));
  d_ocp_qp_create(&s->dim, &s->qp, mem);
  ODIN_NEED(mem = odin_block(s, d_ocp_qp_sol_memsize(&s->dim)));
  d_ocp_qp_sol_create(&s->dim, &s->sol, mem);
  for (k = 0; k <= ODIN_N; ++k) {
    if (odin_nbx[k]) d_ocp_qp_set_idxbx(k, (int *) (odin_idxbx + odin_off_bx[k]), &s->qp);
    if (odin_nbu[k]) d_ocp_qp_set_idxbu(k, (int *) (odin_idxbu + odin_off_bu[k]), &s->qp);
  }
  d_ocp_qp_set_idxbxe(0, (int *) odin_idxbx, &s->qp);
  for (k = 0; k <= ODIN_N; ++k) if (s->nbue[k]) d_ocp_qp_set_idxbue(k, s->idxbue + odin_off_bu[k], &s->qp);
  {
    struct d_ocp_qp_dim *sdim = &s->dim;
    int mode = (int) s->setup[4];
    int iter_max = (int) s->setup[0], ric = (int) s->setup[5], one = 1, zero = 0;
    double tol = s->setup[1], tol_comp = s->setup[2], mu0 = s->setup[6];
    if (n2 >= 1 && n2 < ODIN_N) {
      s->n2 = n2;
      d_part_cond_qp_compute_block_size(ODIN_N, n2, s->block);
      ODIN_NEED(mem = odin_block(s, d_ocp_qp_dim_memsize(n2)));
      d_ocp_qp_dim_create(n2, &s->dim2, mem);
      d_part_cond_qp_compute_dim(&s->dim, s->block, &s->dim2);
      ODIN_NEED(mem = odin_block(s, d_part_cond_qp_arg_memsize(n2)));
      d_part_cond_qp_arg_create(n2, &s->pc_arg, mem);
      d_part_cond_qp_arg_set_default(&s->pc_arg);
      d_part_cond_qp_arg_set_ric_alg(ric, &s->pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_eq(1, &s->pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_ineq(1, &s->pc_arg);
      ODIN_NEED(mem = odin_block(s, d_part_cond_qp_ws_memsize(&s->dim, s->block, &s->dim2, &s->pc_arg)));
      d_part_cond_qp_ws_create(&s->dim, s->block, &s->dim2, &s->pc_arg, &s->pc_ws, mem);
      ODIN_NEED(mem = odin_block(s, d_ocp_qp_memsize(&s->dim2)));
      d_ocp_qp_create(&s->dim2, &s->qp2, mem);
      ODIN_NEED(mem = odin_block(s, d_ocp_qp_sol_memsize(&s->dim2)));
      d_ocp_qp_sol_create(&s->dim2, &s->sol2, mem);
      sdim = &s->dim2;
    } else {
      s->n2 = 0;
    }
    ODIN_NEED(mem = odin_block(s, d_ocp_qp_ipm_arg_memsize(sdim)));
    d_ocp_qp_ipm_arg_create(sdim, &s->arg, mem);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) mode, &s->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &s->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol_comp, &s->arg);
    if (mu0 > 0) d_ocp_qp_ipm_arg_set_mu0(&mu0, &s->arg);
    d_ocp_qp_ipm_arg_set_ric_alg(&ric, &s->arg);
    d_ocp_qp_ipm_arg_set_comp_dual_sol_eq(&one, &s->arg);
    d_ocp_qp_ipm_arg_set_comp_res_exit(&one, &s->arg);
    d_ocp_qp_ipm_arg_set_warm_start(&zero, &s->arg);
    ODIN_NEED(mem = odin_block(s, d_ocp_qp_ipm_ws_memsize(sdim, &s->arg)));
    d_ocp_qp_ipm_ws_create(sdim, &s->arg, &s->ws, mem);
  }
  return 0;
}

CASADI_SYMBOL_EXPORT int odin_sqp_dims(int *out) {
  if (!out) return 1;
  out[0] = ODIN_NW; out[1] = ODIN_NP; out[2] = ODIN_NG;
  out[3] = ODIN_N_SETUP; out[4] = ODIN_N_RUN; out[5] = ODIN_N_INFO;
  return 0;
}

CASADI_SYMBOL_EXPORT void odin_sqp_free(void *handle) {
  odin_solver *s = (odin_solver *) handle;
  if (!s) return;
  odin_free_hpipm(s);
  free((void *) s->argv); free(s->resv); free(s->iwk); free(s->wk);
  free(s->data); free(s->dz); free(s->trial); free(s->tmp); free(s->lam);
  free(s->lbw); free(s->ubw); free(s->idxbue); free(s->lin);
  free(s);
}

CASADI_SYMBOL_EXPORT void *odin_sqp_create(const double *setup) {
  casadi_int a1, r1, i1, w1, a2, r2, i2, w2, sz_arg, sz_res, sz_iw, sz_w;
  odin_solver *s;
  if (!setup) return 0;
  s = (odin_solver *) odin_alloc(sizeof(odin_solver));
  if (!s) return 0;
  memcpy(s->setup, setup, sizeof(s->setup));
  s->rows = -1;
  odin_qp_data_work(&a1, &r1, &i1, &w1);
  odin_merit_work(&a2, &r2, &i2, &w2);
  sz_arg = a1 > a2 ? a1 : a2; sz_res = r1 > r2 ? r1 : r2;
  sz_iw = i1 > i2 ? i1 : i2; sz_w = w1 > w2 ? w1 : w2;
  s->argv = (const casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_arg > 2 ? sz_arg : 2));
  s->resv = (casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_res > 2 ? sz_res : 2));
  s->iwk = (casadi_int *) odin_alloc(sizeof(casadi_int) * (sz_iw + 1));
  s->wk = (casadi_real *) odin_alloc(sizeof(casadi_real) * (sz_w + 1));
  s->data = (double *) odin_alloc(sizeof(double) * ODIN_NQP);
  s->dz = (double *) odin_alloc(sizeof(double) * ODIN_NZ);
  s->trial = (double *) odin_alloc(sizeof(double) * ODIN_NW);
  s->tmp = (double *) odin_alloc(sizeof(double) * (8 * ODIN_NZ + 64));
  s->lam = (double *) odin_alloc(sizeof(double) * (ODIN_NG + 1));
  s->lbw = (double *) odin_alloc(sizeof(double) * ODIN_NW);
  s->ubw = (double *) odin_alloc(sizeof(double) * ODIN_NW);
  s->idxbue = (int *) odin_alloc(sizeof(int) * (odin_off_bu[ODIN_N] + odin_nbu[ODIN_N] + 1));
  s->lin = (double *) odin_alloc(sizeof(double) * ODIN_NW);
  s->have_bounds = 0;
  if (!s->lin || !s->idxbue || !s->argv || !s->resv || !s->iwk || !s->wk || !s->data || !s->dz || !s->trial || !s->tmp || !s->lam
      || !s->lbw || !s->ubw || odin_create_hpipm(s)) {
    odin_sqp_free(s);
    return 0;
  }
  return s;
}

/* a fixed control (lower bound == upper bound) is an equality box for HPIPM: an interior-point
 * method has no interior in a box of width 0 (it returned NaN there).  The equality pattern is part
 * of HPIPM's dimensions: its objects are re-created when the pattern changes (at a fault, once). */
CASADI_SYMBOL_EXPORT int odin_sqp_set_bounds(void *handle, const double *lbw, const double *ubw) {
  odin_solver *s = (odin_solver *) handle;
  int k, i, changed = 0;
  if (!s || (!lbw) != (!ubw)) return 1;
  if (lbw) {
    memcpy(s->lbw, lbw, sizeof(double) * ODIN_NW);
    memcpy(s->ubw, ubw, sizeof(double) * ODIN_NW);
  }
  s->have_bounds = lbw != 0;
  for (k = 0; k <= ODIN_N; ++k) {
    int n = 0;
    for (i = 0; lbw && i < odin_nbu[k]; ++i) {
      int v = odin_bu_var[odin_off_bu[k] + i];
      if (lbw[v] == ubw[v]) {
        if (n >= s->nbue[k] || s->idxbue[odin_off_bu[k] + n] != i) changed = 1;
        s->idxbue[odin_off_bu[k] + n++] = i;
      }
    }
    if (n != s->nbue[k]) changed = 1;
    s->nbue[k] = n;
  }
  if (changed && odin_create_hpipm(s)) return 2;
  return 0;
}

/* cost and constraint violation at w */
static int odin_eval_merit(odin_solver *s, const double *w, const double *p, double *f, double *viol) {
  s->argv[0] = w;
  s->argv[1] = p;
  s->resv[0] = f;
  s->resv[1] = viol;
  return odin_merit(s->argv, s->resv, s->iwk, s->wk, 0);
}

/* load the QP data of the current iterate (and the constant Hessian) into s->qp */
static void odin_set_qp(odin_solver *s) {
  int k;
  const double *d = s->data;
  for (k = 0; k <= ODIN_N; ++k) {
    d_ocp_qp_set_Q(k, (double *) (odin_hess + odin_off_Q[k]), &s->qp);
    d_ocp_qp_set_q(k, (double *) (d + ODIN_OFF_Q + odin_xoff[k]), &s->qp);
    if (odin_nu[k]) {
      d_ocp_qp_set_S(k, (double *) (odin_hess + odin_off_S[k]), &s->qp);
      d_ocp_qp_set_R(k, (double *) (odin_hess + odin_off_R[k]), &s->qp);
      d_ocp_qp_set_r(k, (double *) (d + ODIN_OFF_Q + odin_uoff[k]), &s->qp);
    }
    if (k < ODIN_N) {
      d_ocp_qp_set_A(k, (double *) (d + odin_off_A[k]), &s->qp);
      if (odin_nu[k]) d_ocp_qp_set_B(k, (double *) (d + odin_off_B[k]), &s->qp);
      d_ocp_qp_set_b(k, (double *) (d + odin_off_b[k]), &s->qp);
    }
    if (s->ng[k] && s->ng[k] < odin_ng[k]) {
      /* the first s->ng[k] rows of the column-major C (ng x nx) and D (ng x nu) */
      int i, j, m = s->ng[k], ng = odin_ng[k];
      double *sub = s->tmp;
      for (j = 0; j < odin_nx[k]; ++j) for (i = 0; i < m; ++i) sub[j * m + i] = d[odin_off_C[k] + j * ng + i];
      d_ocp_qp_set_C(k, sub, &s->qp);
      if (odin_nu[k]) {
        for (j = 0; j < odin_nu[k]; ++j) for (i = 0; i < m; ++i) sub[j * m + i] = d[odin_off_D[k] + j * ng + i];
        d_ocp_qp_set_D(k, sub, &s->qp);
      }
    } else if (s->ng[k]) {
      d_ocp_qp_set_C(k, (double *) (d + odin_off_C[k]), &s->qp);
      if (odin_nu[k]) d_ocp_qp_set_D(k, (double *) (d + odin_off_D[k]), &s->qp);
    }
    if (s->ng[k]) {
      d_ocp_qp_set_lg(k, (double *) (d + odin_off_lg[k]), &s->qp);
      d_ocp_qp_set_ug(k, (double *) (d + odin_off_ug[k]), &s->qp);
      d_ocp_qp_set_lg_mask(k, (double *) (odin_lg_mask + odin_off_gm[k]), &s->qp);
      d_ocp_qp_set_ug_mask(k, (double *) (odin_ug_mask + odin_off_gm[k]), &s->qp);
    }
    if (odin_nbx[k]) {
      int i;
      double *lo = s->tmp, *hi = s->tmp + ODIN_NZ;
      for (i = 0; i < odin_nbx[k]; ++i) {
        int z = odin_xoff[k] + odin_idxbx[odin_off_bx[k] + i];
        lo[i] = d[ODIN_OFF_LBZ + z];
        hi[i] = d[ODIN_OFF_UBZ + z];
      }
      d_ocp_qp_set_lbx(k, lo, &s->qp);
      d_ocp_qp_set_ubx(k, hi, &s->qp);
    }
    if (odin_nbu[k]) {
      int i;
      double *lo = s->tmp, *hi = s->tmp + ODIN_NZ;
      if (s->have_bounds) {
        /* the step's bounds from the runtime ones: the same subtraction as the generated code's,
         * an infinite (masked) side as 0 there too */
        for (i = 0; i < odin_nbu[k]; ++i) {
          int v = odin_bu_var[odin_off_bu[k] + i];
          lo[i] = (isfinite(s->lbw[v]) ? s->lbw[v] : 0.0) - s->iterate[v];
          hi[i] = (isfinite(s->ubw[v]) ? s->ubw[v] : 0.0) - s->iterate[v];
        }
      } else {
        for (i = 0; i < odin_nbu[k]; ++i) {
          int z = odin_uoff[k] + odin_idxbu[odin_off_bu[k] + i];
          lo[i] = d[ODIN_OFF_LBZ + z];
          hi[i] = d[ODIN_OFF_UBZ + z];
        }
      }
      d_ocp_qp_set_lbu(k, lo, &s->qp);
      d_ocp_qp_set_ubu(k, hi, &s->qp);
      d_ocp_qp_set_lbu_mask(k, (double *) (odin_lbu_mask + odin_off_bu[k]), &s->qp);
      d_ocp_qp_set_ubu_mask(k, (double *) (odin_ubu_mask + odin_off_bu[k]), &s->qp);
    }
  }
}

static int odin_solve_qp(odin_solver *s, int *iters) {
  int status = 0;
  if (s->n2) {
    d_part_cond_qp_cond(&s->qp, &s->qp2, &s->pc_arg, &s->pc_ws);
    d_ocp_qp_ipm_solve(&s->qp2, &s->sol2, &s->arg, &s->ws);
    d_part_cond_qp_expand_sol(&s->qp, &s->sol2, &s->sol, &s->pc_arg, &s->pc_ws);
  } else {
    d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->arg, &s->ws);
  }
  d_ocp_qp_ipm_get_status(&s->ws, &status);
  d_ocp_qp_ipm_get_iter(&s->ws, iters);
  return status;
}

/* multipliers of the NLP from the last QP (CasADi sign convention) */
static void odin_multipliers(odin_solver *s, double *lam_x, double *lam_g) {
  double *lbu = s->tmp, *ubu = s->tmp + ODIN_NZ, *lbx = s->tmp + 2 * ODIN_NZ, *ubx = s->tmp + 3 * ODIN_NZ;
  double *lg = s->tmp + 4 * ODIN_NZ, *ug = s->tmp + 5 * ODIN_NZ, *pi = s->tmp + 6 * ODIN_NZ;
  double *mu = s->tmp + 7 * ODIN_NZ;
  int k, i, r;
  if (lam_x) {
    for (i = 0; i < ODIN_NW; ++i) lam_x[i] = 0;
    for (k = 0; k <= ODIN_N; ++k) {
      if (odin_nbu[k]) {
        d_ocp_qp_sol_get_lam_lbu(k, &s->sol, lbu);
        d_ocp_qp_sol_get_lam_ubu(k, &s->sol, ubu);
        for (i = 0; i < odin_nbu[k]; ++i) lam_x[odin_bu_var[odin_off_bu[k] + i]] = ubu[i] - lbu[i];
      }
    }
  }
  if (!lam_g) return;
  d_ocp_qp_sol_get_lam_lbx(0, &s->sol, lbx);
  d_ocp_qp_sol_get_lam_ubx(0, &s->sol, ubx);
  for (r = 0; r < ODIN_NG; ++r) lam_g[r] = 0;
  for (i = 0; i < odin_nbx[0]; ++i) lam_g[odin_init_row[i]] = ubx[i] - lbx[i];
  {
    int goff = 0;
    for (k = 0; k <= ODIN_N; ++k) {
      int j, ngk = odin_ng[k], m = s->ng[k];
      if (ngk) {
        if (m) {
          d_ocp_qp_sol_get_lam_lg(k, &s->sol, lg);
          d_ocp_qp_sol_get_lam_ug(k, &s->sol, ug);
        }
        for (j = 0; j < ngk; ++j) {
          mu[j] = j < m ? ug[j] - lg[j] : 0.0; /* a row HPIPM did not get has no multiplier */
          lam_g[odin_path_row[odin_off_gm[k] + j]] = mu[j];
        }
      }
      if (k < ODIN_N) {
        d_ocp_qp_sol_get_pi(k, &s->sol, pi);
        for (i = 0; i < ODIN_NXP; ++i) {
          double val = ODIN_PI_SIGN * pi[i];
          if (ngk && odin_subst[k]) {
            for (j = 0; j < ngk; ++j) val -= s->data[ODIN_OFF_GX + goff + i * ngk + j] * mu[j];
          }
          lam_g[odin_dyn_row[k * ODIN_NXP + i]] = val;
        }
      }
      if (ngk && odin_subst[k]) goff += ngk * ODIN_NXP;
    }
  }
}

static int odin_all_finite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

/* run: see ODIN_N_RUN.
 * info: [status (0 converged, 1 iteration limit, 2 QP failed, 3 non-finite), SQP iterations,
 *        QP iterations (total), last QP status, last step inf-norm, largest QP iterations,
 *        ms in odin_qp_data, ms in HPIPM (incl. setting the QP), ms in total,
 *        line-search backtracks (total), smallest step length taken, workspace re-created (0/1)] */
CASADI_SYMBOL_EXPORT int odin_sqp_solve(void *handle, const double *w0, const double *p, const double *run,
                                        double *x, double *lam_x, double *lam_g, double *info) {
  odin_solver *s = (odin_solver *) handle;
  int it, k, i, max_iter, min_iter, first_move, line_search, max_back, status = 1;
  int qp_status = 0, qp_iters = 0, qp_total = 0, qp_worst = 0, backtracks = 0, reset = 0;
  double tol, armijo, rho_factor, rho = 0.0, step = 0.0, alpha_min = 1.0;
  double f0 = 0.0, v0 = 0.0, have_merit = 0.0;
  double t0, t_data = 0.0, t_qp = 0.0, t_total = odin_now();
  if (!s || !w0 || !p || !run || !x || !info) return 1;
  max_iter = (int) run[0];
  tol = run[1];
  min_iter = (int) run[2];
  first_move = run[3] > 0;
  line_search = run[4] > 0;
  max_back = (int) run[5];
  armijo = run[6];
  rho_factor = run[7];
  {
    int rows = (int) run[8];
    if (rows < 0) rows = -1;
    if (rows != s->rows) { /* other dimensions: HPIPM's objects for them */
      s->rows = rows;
      if (odin_create_hpipm(s)) return 2;
    }
  }
  s->prepared = 0;
  memcpy(x, w0, sizeof(double) * ODIN_NW);
  for (it = 0; it < max_iter; ++it) {
    double alpha = 1.0, dfd = 0.0, lam_max = 0.0;
    s->argv[0] = x;
    s->argv[1] = p;
    s->resv[0] = s->data;
    s->resv[1] = s->merit;
    t0 = odin_now();
    if (odin_qp_data(s->argv, s->resv, s->iwk, s->wk, 0)) { status = 3; break; }
    t_data += odin_now() - t0;
    if (!odin_all_finite(s->data, ODIN_NQP)) { status = 3; break; }
    t0 = odin_now();
    s->iterate = x;
    odin_set_qp(s);
    qp_status = odin_solve_qp(s, &qp_iters);
    t_qp += odin_now() - t0;
    qp_total += qp_iters;
    if (qp_iters > qp_worst) qp_worst = qp_iters;
    if (qp_status != 0) { status = 2; break; }
    for (k = 0; k <= ODIN_N; ++k) {
      d_ocp_qp_sol_get_x(k, &s->sol, s->dz + odin_xoff[k]);
      if (odin_nu[k]) d_ocp_qp_sol_get_u(k, &s->sol, s->dz + odin_uoff[k]);
    }
    if (!odin_all_finite(s->dz, ODIN_NZ)) { status = 3; break; }
    step = 0.0;
    for (i = 0; i < ODIN_NW; ++i) {
      double dw = fabs(s->dz[odin_w_primary[i]]);
      if (dw > step) step = dw;
    }
    if (first_move) { /* convergence judged on the first control move only */
      step = 0.0;
      for (i = 0; i < ODIN_NU0; ++i) {
        double dw = fabs(s->dz[odin_w_primary[odin_u0_var[i]]]);
        if (dw > step) step = dw;
      }
    }
    if (line_search) {
      /* l1 merit f + rho * violation, rho above the QP's multipliers (Armijo backtracking) */
      double f1, v1;
      odin_multipliers(s, 0, s->lam);
      for (i = 0; i < ODIN_NG; ++i) if (fabs(s->lam[i]) > lam_max) lam_max = fabs(s->lam[i]);
      if (rho_factor * lam_max > rho) rho = rho_factor * lam_max;
      if (!have_merit) { /* later iterates are accepted trial points: their merit is known */
        f0 = s->merit[0];
        v0 = s->merit[1];
        if (!(isfinite(f0) && isfinite(v0))) { status = 3; break; }
        have_merit = 1.0;
      }
      for (i = 0; i < ODIN_NZ; ++i) dfd += s->data[ODIN_OFF_Q + i] * s->dz[i];
      dfd -= rho * v0; /* directional derivative of the merit along the QP step */
      for (;;) {
        for (i = 0; i < ODIN_NW; ++i) s->trial[i] = x[i] + alpha * s->dz[odin_w_primary[i]];
        if (odin_eval_merit(s, s->trial, p, &f1, &v1)) { f1 = NAN; v1 = NAN; }
        if (isfinite(f1) && isfinite(v1)
            && (dfd >= 0.0 || f1 + rho * v1 <= f0 + rho * v0 + armijo * alpha * dfd)) break;
        if (backtracks >= max_back * max_iter || alpha <= 1.0 / (1 << max_back)) break;
        alpha *= 0.5;
        ++backtracks;
      }
      if (!(isfinite(f1) && isfinite(v1))) { status = 3; break; }
      f0 = f1; v0 = v1;
      memcpy(x, s->trial, sizeof(double) * ODIN_NW);
    } else {
      for (i = 0; i < ODIN_NW; ++i) x[i] += s->dz[odin_w_primary[i]];
    }
    if (alpha < alpha_min) alpha_min = alpha;
    if (it + 1 >= min_iter && step <= tol && alpha == 1.0) { status = 0; ++it; break; }
  }
  if (status == 0 || status == 1) {
    odin_multipliers(s, lam_x, lam_g);
  } else {
    if (lam_x) for (i = 0; i < ODIN_NW; ++i) lam_x[i] = 0;
    if (lam_g) for (i = 0; i < ODIN_NG; ++i) lam_g[i] = 0;
    /* a failed QP may leave non-finite values in HPIPM's workspaces that a later
     * solve would read: start the next solve from freshly created ones */
    if (odin_create_hpipm(s)) return 2;
    reset = 1;
  }
  for (i = 0; i < ODIN_N_INFO; ++i) info[i] = 0;
  info[0] = status;
  info[1] = (status <= 1) ? (it < max_iter ? it : max_iter) : it + 1;
  info[2] = qp_total;
  info[3] = qp_status;
  info[4] = step;
  info[5] = qp_worst;
  info[6] = t_data;
  info[7] = t_qp;
  info[8] = odin_now() - t_total;
  info[9] = backtracks;
  info[10] = alpha_min;
  info[11] = reset;
  return 0;
}

/* the path rows of run[8]: HPIPM's objects for them when they changed */
static int odin_select_rows(odin_solver *s, const double *run) {
  int rows = (int) run[8];
  if (rows < 0) rows = -1;
  if (rows != s->rows) {
    s->rows = rows;
    if (odin_create_hpipm(s)) return 2;
  }
  return 0;
}

CASADI_SYMBOL_EXPORT int odin_sqp_prepare(void *handle, const double *w, const double *p, const double *run,
                                          double *info) {
  odin_solver *s = (odin_solver *) handle;
  double t0, t_data, t_total = odin_now();
  int i;
  if (!s || !w || !p || !run || !info) return 1;
  s->prepared = 0;
  if (odin_select_rows(s, run)) return 2;
  for (i = 0; i < ODIN_N_INFO; ++i) info[i] = 0;
  memcpy(s->lin, w, sizeof(double) * ODIN_NW);
  s->argv[0] = s->lin;
  s->argv[1] = p;
  s->resv[0] = s->data;
  s->resv[1] = s->merit;
  t0 = odin_now();
  if (odin_qp_data(s->argv, s->resv, s->iwk, s->wk, 0) || !odin_all_finite(s->data, ODIN_NQP)) {
    info[0] = 3;
    info[8] = odin_now() - t_total;
    return 0;
  }
  t_data = odin_now() - t0;
  s->iterate = s->lin;
  odin_set_qp(s);
  if (s->n2) d_part_cond_qp_cond_lhs(&s->qp, &s->qp2, &s->pc_arg, &s->pc_ws);
  s->prepared = 1;
  info[6] = t_data;
  info[8] = odin_now() - t_total;
  return 0;
}

CASADI_SYMBOL_EXPORT int odin_sqp_feedback(void *handle, const double *dx0, double *x, double *lam_x,
                                           double *lam_g, double *info) {
  odin_solver *s = (odin_solver *) handle;
  double t0, t_total = odin_now();
  double *lo, *hi;
  int i, k, status = 0, qp_status = 0, qp_iters = 0;
  double step = 0.0;
  if (!s || !dx0 || !x || !info) return 1;
  if (!s->prepared) return 3;
  s->prepared = 0; /* the prepared QP is used once */
  for (i = 0; i < ODIN_N_INFO; ++i) info[i] = 0;
  /* the initial-state rows: the bounds of the step on X_0, moved by the measured state's change */
  lo = s->tmp;
  hi = s->tmp + ODIN_NZ;
  for (i = 0; i < odin_nbx[0]; ++i) {
    int z = odin_xoff[0] + odin_idxbx[odin_off_bx[0] + i];
    lo[i] = s->data[ODIN_OFF_LBZ + z] + dx0[i];
    hi[i] = s->data[ODIN_OFF_UBZ + z] + dx0[i];
  }
  d_ocp_qp_set_lbx(0, lo, &s->qp);
  d_ocp_qp_set_ubx(0, hi, &s->qp);
  t0 = odin_now();
  if (s->n2) {
    d_part_cond_qp_cond_rhs(&s->qp, &s->qp2, &s->pc_arg, &s->pc_ws);
    d_ocp_qp_ipm_solve(&s->qp2, &s->sol2, &s->arg, &s->ws);
    d_part_cond_qp_expand_sol(&s->qp, &s->sol2, &s->sol, &s->pc_arg, &s->pc_ws);
  } else {
    d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->arg, &s->ws);
  }
  d_ocp_qp_ipm_get_status(&s->ws, &qp_status);
  d_ocp_qp_ipm_get_iter(&s->ws, &qp_iters);
  info[7] = odin_now() - t0;
  if (qp_status != 0) {
    status = 2;
  } else {
    for (k = 0; k <= ODIN_N; ++k) {
      d_ocp_qp_sol_get_x(k, &s->sol, s->dz + odin_xoff[k]);
      if (odin_nu[k]) d_ocp_qp_sol_get_u(k, &s->sol, s->dz + odin_uoff[k]);
    }
    if (!odin_all_finite(s->dz, ODIN_NZ)) status = 3;
  }
  if (status == 0) {
    for (i = 0; i < ODIN_NW; ++i) x[i] = s->lin[i] + s->dz[odin_w_primary[i]];
    for (i = 0; i < ODIN_NU0; ++i) {
      double dw = fabs(s->dz[odin_w_primary[odin_u0_var[i]]]);
      if (dw > step) step = dw;
    }
    odin_multipliers(s, lam_x, lam_g);
  } else {
    memcpy(x, s->lin, sizeof(double) * ODIN_NW);
    if (lam_x) for (i = 0; i < ODIN_NW; ++i) lam_x[i] = 0;
    if (lam_g) for (i = 0; i < ODIN_NG; ++i) lam_g[i] = 0;
    if (odin_create_hpipm(s)) return 2;
    info[11] = 1;
  }
  info[0] = status;
  info[1] = 1;
  info[2] = qp_iters;
  info[3] = qp_status;
  info[4] = step;
  info[5] = qp_iters;
  info[8] = odin_now() - t_total;
  info[10] = 1.0;
  return 0;
}
