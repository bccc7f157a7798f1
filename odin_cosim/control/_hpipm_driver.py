"""C source of the fast solver's SQP driver (HPIPM through its C API).

The driver runs the whole Gauss-Newton SQP loop in C: it calls the generated
QP-data function, hands the stage-wise QP to HPIPM and updates the iterate.
:func:`_driver_source` fills in the problem's dimensions and index tables.
"""

from __future__ import annotations

import string

import numpy as np

from odin_cosim.control._ocp_structure import _Functions, _Structure, _unsupported
from odin_cosim.control.ocp import NLPProblem

_DRIVER = r"""
/* ------------------------------------------------------------------------
 * odin-cosim fast NMPC driver: Gauss-Newton SQP iterations, each solving the
 * stage-wise QP with HPIPM (optionally partially condensed).  CasADi external
 * calling convention:  odin_sqp(w0, p, opts) -> (w, lam_x, lam_g, info).
 * The QP data come from the generated odin_qp_data above.  Not reentrant:
 * one solve at a time per loaded copy of this library.
 * ---------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_sol.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_part_cond.h"
#include <time.h>

static double odin_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

#define ODIN_N $N
#define ODIN_NW $NW
#define ODIN_NP $NP
#define ODIN_NG $NG
#define ODIN_NZ $NZ
#define ODIN_NQP $NQP
#define ODIN_NXP $NXP
#define ODIN_OFF_Q $OFF_Q
#define ODIN_OFF_LBZ $OFF_LBZ
#define ODIN_OFF_UBZ $OFF_UBZ
#define ODIN_OFF_GX $OFF_GX
#define ODIN_N_OPTS 12
#define ODIN_N_INFO 10

$ARRAYS

static int odin_ready = 0, odin_n2 = 0;
static struct d_ocp_qp_dim odin_dim, odin_dim2;
static struct d_ocp_qp odin_qp, odin_qp2;
static struct d_ocp_qp_sol odin_sol, odin_sol2;
static struct d_ocp_qp_ipm_arg odin_arg;
static struct d_ocp_qp_ipm_ws odin_ws;
static struct d_part_cond_qp_arg odin_pc_arg;
static struct d_part_cond_qp_ws odin_pc_ws;
static int odin_block[ODIN_N + 1];
static double odin_opt_cache[ODIN_N_OPTS];
static double *odin_data = 0, *odin_dz = 0, *odin_tmp = 0;
static casadi_real *odin_wk = 0;
static casadi_int *odin_iwk = 0;
static const casadi_real **odin_argv = 0;
static casadi_real **odin_resv = 0;

static void *odin_alloc(hpipm_size_t size) {
  void *ptr = 0;
  if (posix_memalign(&ptr, 64, size ? size : 64) != 0) return 0;
  memset(ptr, 0, size ? size : 64);
  return ptr;
}

static int odin_setup(const double *opts) {
  int k, n2 = (int) opts[5];
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  static int nx[ODIN_N + 1], nu[ODIN_N + 1], nbx[ODIN_N + 1], nbu[ODIN_N + 1], ng[ODIN_N + 1], ns[ODIN_N + 1];
  for (k = 0; k <= ODIN_N; ++k) {
    nx[k] = odin_nx[k]; nu[k] = odin_nu[k]; nbx[k] = odin_nbx[k]; nbu[k] = odin_nbu[k];
    ng[k] = odin_ng[k]; ns[k] = 0;
  }
  odin_qp_data_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  odin_argv = (const casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_arg > 2 ? sz_arg : 2));
  odin_resv = (casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_res > 1 ? sz_res : 1));
  odin_iwk = (casadi_int *) odin_alloc(sizeof(casadi_int) * (sz_iw + 1));
  odin_wk = (casadi_real *) odin_alloc(sizeof(casadi_real) * (sz_w + 1));
  odin_data = (double *) odin_alloc(sizeof(double) * ODIN_NQP);
  odin_dz = (double *) odin_alloc(sizeof(double) * ODIN_NZ);
  odin_tmp = (double *) odin_alloc(sizeof(double) * (4 * ODIN_NZ + 64));
  if (!odin_argv || !odin_resv || !odin_iwk || !odin_wk || !odin_data || !odin_dz || !odin_tmp) return 1;

  d_ocp_qp_dim_create(ODIN_N, &odin_dim, odin_alloc(d_ocp_qp_dim_memsize(ODIN_N)));
  d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, ns, &odin_dim);
  d_ocp_qp_dim_set_nbxe(0, odin_nbx[0], &odin_dim);
  d_ocp_qp_create(&odin_dim, &odin_qp, odin_alloc(d_ocp_qp_memsize(&odin_dim)));
  d_ocp_qp_sol_create(&odin_dim, &odin_sol, odin_alloc(d_ocp_qp_sol_memsize(&odin_dim)));

  /* constant parts: Hessian, bound indices, masks */
  for (k = 0; k <= ODIN_N; ++k) {
    d_ocp_qp_set_Q(k, (double *) (odin_hess + odin_off_Q[k]), &odin_qp);
    if (odin_nu[k]) {
      d_ocp_qp_set_S(k, (double *) (odin_hess + odin_off_S[k]), &odin_qp);
      d_ocp_qp_set_R(k, (double *) (odin_hess + odin_off_R[k]), &odin_qp);
    }
    if (odin_nbx[k]) {
      d_ocp_qp_set_idxbx(k, (int *) (odin_idxbx + odin_off_bx[k]), &odin_qp);
    }
    if (odin_nbu[k]) {
      d_ocp_qp_set_idxbu(k, (int *) (odin_idxbu + odin_off_bu[k]), &odin_qp);
    }
  }
  d_ocp_qp_set_idxbxe(0, (int *) odin_idxbx, &odin_qp);

  {
    struct d_ocp_qp_dim *sdim = &odin_dim;
    int mode = (int) opts[6];
    int iter_max = (int) opts[2], ric = (int) opts[7], one = 1, zero = 0;
    double tol = opts[3], tol_comp = opts[4];
    if (n2 >= 1 && n2 < ODIN_N) {
      odin_n2 = n2;
      d_part_cond_qp_compute_block_size(ODIN_N, n2, odin_block);
      d_ocp_qp_dim_create(n2, &odin_dim2, odin_alloc(d_ocp_qp_dim_memsize(n2)));
      d_part_cond_qp_compute_dim(&odin_dim, odin_block, &odin_dim2);
      d_part_cond_qp_arg_create(n2, &odin_pc_arg, odin_alloc(d_part_cond_qp_arg_memsize(n2)));
      d_part_cond_qp_arg_set_default(&odin_pc_arg);
      d_part_cond_qp_arg_set_ric_alg(ric, &odin_pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_eq(1, &odin_pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_ineq(1, &odin_pc_arg);
      d_part_cond_qp_ws_create(&odin_dim, odin_block, &odin_dim2, &odin_pc_arg, &odin_pc_ws,
        odin_alloc(d_part_cond_qp_ws_memsize(&odin_dim, odin_block, &odin_dim2, &odin_pc_arg)));
      d_ocp_qp_create(&odin_dim2, &odin_qp2, odin_alloc(d_ocp_qp_memsize(&odin_dim2)));
      d_ocp_qp_sol_create(&odin_dim2, &odin_sol2, odin_alloc(d_ocp_qp_sol_memsize(&odin_dim2)));
      sdim = &odin_dim2;
    } else {
      odin_n2 = 0;
    }
    d_ocp_qp_ipm_arg_create(sdim, &odin_arg, odin_alloc(d_ocp_qp_ipm_arg_memsize(sdim)));
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) mode, &odin_arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol_comp, &odin_arg);
    if (opts[9] > 0) {
      double mu0 = opts[9];
      d_ocp_qp_ipm_arg_set_mu0(&mu0, &odin_arg);
    }
    d_ocp_qp_ipm_arg_set_ric_alg(&ric, &odin_arg);
    d_ocp_qp_ipm_arg_set_comp_dual_sol_eq(&one, &odin_arg);
    d_ocp_qp_ipm_arg_set_comp_res_exit(&one, &odin_arg);
    d_ocp_qp_ipm_arg_set_warm_start(&zero, &odin_arg);
    d_ocp_qp_ipm_ws_create(sdim, &odin_arg, &odin_ws, odin_alloc(d_ocp_qp_ipm_ws_memsize(sdim, &odin_arg)));
  }
  memcpy(odin_opt_cache, opts, sizeof(odin_opt_cache));
  odin_ready = 1;
  return 0;
}

/* load the QP data of the current iterate into odin_qp */
static void odin_set_qp(void) {
  int k;
  const double *d = odin_data;
  for (k = 0; k <= ODIN_N; ++k) {
    d_ocp_qp_set_q(k, (double *) (d + ODIN_OFF_Q + odin_xoff[k]), &odin_qp);
    if (odin_nu[k]) d_ocp_qp_set_r(k, (double *) (d + ODIN_OFF_Q + odin_uoff[k]), &odin_qp);
    if (k < ODIN_N) {
      d_ocp_qp_set_A(k, (double *) (d + odin_off_A[k]), &odin_qp);
      if (odin_nu[k]) d_ocp_qp_set_B(k, (double *) (d + odin_off_B[k]), &odin_qp);
      d_ocp_qp_set_b(k, (double *) (d + odin_off_b[k]), &odin_qp);
    }
    if (odin_ng[k]) {
      d_ocp_qp_set_C(k, (double *) (d + odin_off_C[k]), &odin_qp);
      if (odin_nu[k]) d_ocp_qp_set_D(k, (double *) (d + odin_off_D[k]), &odin_qp);
      d_ocp_qp_set_lg(k, (double *) (d + odin_off_lg[k]), &odin_qp);
      d_ocp_qp_set_ug(k, (double *) (d + odin_off_ug[k]), &odin_qp);
      d_ocp_qp_set_lg_mask(k, (double *) (odin_lg_mask + odin_off_gm[k]), &odin_qp);
      d_ocp_qp_set_ug_mask(k, (double *) (odin_ug_mask + odin_off_gm[k]), &odin_qp);
    }
    if (odin_nbx[k]) {
      int i;
      double *lo = odin_tmp, *hi = odin_tmp + ODIN_NZ;
      for (i = 0; i < odin_nbx[k]; ++i) {
        int z = odin_xoff[k] + odin_idxbx[odin_off_bx[k] + i];
        lo[i] = d[ODIN_OFF_LBZ + z];
        hi[i] = d[ODIN_OFF_UBZ + z];
      }
      d_ocp_qp_set_lbx(k, lo, &odin_qp);
      d_ocp_qp_set_ubx(k, hi, &odin_qp);
    }
    if (odin_nbu[k]) {
      int i;
      double *lo = odin_tmp, *hi = odin_tmp + ODIN_NZ;
      for (i = 0; i < odin_nbu[k]; ++i) {
        int z = odin_uoff[k] + odin_idxbu[odin_off_bu[k] + i];
        lo[i] = d[ODIN_OFF_LBZ + z];
        hi[i] = d[ODIN_OFF_UBZ + z];
      }
      d_ocp_qp_set_lbu(k, lo, &odin_qp);
      d_ocp_qp_set_ubu(k, hi, &odin_qp);
      d_ocp_qp_set_lbu_mask(k, (double *) (odin_lbu_mask + odin_off_bu[k]), &odin_qp);
      d_ocp_qp_set_ubu_mask(k, (double *) (odin_ubu_mask + odin_off_bu[k]), &odin_qp);
    }
  }
}

static int odin_solve_qp(int *iters) {
  int status = 0;
  if (odin_n2) {
    d_part_cond_qp_cond(&odin_qp, &odin_qp2, &odin_pc_arg, &odin_pc_ws);
    d_ocp_qp_ipm_solve(&odin_qp2, &odin_sol2, &odin_arg, &odin_ws);
    d_part_cond_qp_expand_sol(&odin_qp, &odin_sol2, &odin_sol, &odin_pc_arg, &odin_pc_ws);
  } else {
    d_ocp_qp_ipm_solve(&odin_qp, &odin_sol, &odin_arg, &odin_ws);
  }
  d_ocp_qp_ipm_get_status(&odin_ws, &status);
  d_ocp_qp_ipm_get_iter(&odin_ws, iters);
  return status;
}

/* multipliers of the NLP from the last QP (CasADi sign convention) */
static void odin_multipliers(double *lam_x, double *lam_g) {
  static double lbu[ODIN_NZ], ubu[ODIN_NZ], lbx[ODIN_NZ], ubx[ODIN_NZ], lg[ODIN_NZ], ug[ODIN_NZ], pi[ODIN_NZ];
  static double mu[ODIN_NZ];
  int k, i, r;
  if (lam_x) for (i = 0; i < ODIN_NW; ++i) lam_x[i] = 0;
  for (k = 0; k <= ODIN_N; ++k) {
    if (odin_nbu[k]) {
      d_ocp_qp_sol_get_lam_lbu(k, &odin_sol, lbu);
      d_ocp_qp_sol_get_lam_ubu(k, &odin_sol, ubu);
      for (i = 0; i < odin_nbu[k]; ++i) {
        int v = odin_bu_var[odin_off_bu[k] + i];
        if (lam_x) lam_x[v] = ubu[i] - lbu[i];
      }
    }
  }
  if (!lam_g) return;
  d_ocp_qp_sol_get_lam_lbx(0, &odin_sol, lbx);
  d_ocp_qp_sol_get_lam_ubx(0, &odin_sol, ubx);
  for (r = 0; r < ODIN_NG; ++r) lam_g[r] = 0;
  for (i = 0; i < odin_nbx[0]; ++i) lam_g[odin_init_row[i]] = ubx[i] - lbx[i];
  {
    int goff = 0;
    for (k = 0; k <= ODIN_N; ++k) {
      int j, ngk = odin_ng[k];
      if (ngk) {
        d_ocp_qp_sol_get_lam_lg(k, &odin_sol, lg);
        d_ocp_qp_sol_get_lam_ug(k, &odin_sol, ug);
        for (j = 0; j < ngk; ++j) {
          mu[j] = ug[j] - lg[j];
          lam_g[odin_path_row[odin_off_gm[k] + j]] = mu[j];
        }
      }
      if (k < ODIN_N) {
        d_ocp_qp_sol_get_pi(k, &odin_sol, pi);
        for (i = 0; i < ODIN_NXP; ++i) {
          double val = ODIN_PI_SIGN * pi[i];
          if (ngk && odin_subst[k]) {
            for (j = 0; j < ngk; ++j) val -= odin_data[ODIN_OFF_GX + goff + i * ngk + j] * mu[j];
          }
          lam_g[odin_dyn_row[k * ODIN_NXP + i]] = val;
        }
      }
      if (ngk && odin_subst[k]) goff += ngk * ODIN_NXP;
    }
  }
}

static const casadi_int odin_sp_w[] = {ODIN_NW, 1, 0, ODIN_NW, $RANGE_NW};
static const casadi_int odin_sp_p[] = {ODIN_NP, 1, 0, ODIN_NP, $RANGE_NP};
static const casadi_int odin_sp_g[] = {ODIN_NG, 1, 0, ODIN_NG, $RANGE_NG};
static const casadi_int odin_sp_opts[] = {ODIN_N_OPTS, 1, 0, ODIN_N_OPTS, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
static const casadi_int odin_sp_info[] = {ODIN_N_INFO, 1, 0, ODIN_N_INFO, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9};

CASADI_SYMBOL_EXPORT casadi_int odin_sqp_n_in(void) { return 3; }
CASADI_SYMBOL_EXPORT casadi_int odin_sqp_n_out(void) { return 4; }
CASADI_SYMBOL_EXPORT const casadi_int *odin_sqp_sparsity_in(casadi_int i) {
  return i == 0 ? odin_sp_w : i == 1 ? odin_sp_p : i == 2 ? odin_sp_opts : 0;
}
CASADI_SYMBOL_EXPORT const casadi_int *odin_sqp_sparsity_out(casadi_int i) {
  return i == 0 ? odin_sp_w : i == 1 ? odin_sp_w : i == 2 ? odin_sp_g : i == 3 ? odin_sp_info : 0;
}
CASADI_SYMBOL_EXPORT int odin_sqp_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w) {
  if (sz_arg) *sz_arg = 3;
  if (sz_res) *sz_res = 4;
  if (sz_iw) *sz_iw = 0;
  if (sz_w) *sz_w = 0;
  return 0;
}

/* opts: [max_iter, tol, qp_iter_max, qp_tol, qp_tol_comp, n2, mode, ric_alg, min_iter, mu0,
 *        convergence (0 whole step, 1 first move), unused]
 * info: [status (0 converged, 1 iteration limit, 2 QP failed, 3 non-finite), sqp iterations,
 *        QP iterations (total), last QP status, last step inf-norm, largest QP iterations,
 *        ms in odin_qp_data, ms in HPIPM (incl. setting the QP), ms in total] */
CASADI_SYMBOL_EXPORT int odin_sqp(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem) {
  const double *opts = arg[2];
  double *x = res[0], step = 0.0;
  int it, k, i, max_iter, status = 1, qp_status = 0, qp_iters = 0, qp_total = 0, qp_worst = 0, min_iter;
  double tol, t0, t_data = 0.0, t_qp = 0.0, t_total = odin_now();
  (void) iw; (void) w; (void) mem;
  if (!x || !arg[0] || !arg[1] || !opts) return 1;
  if (!odin_ready || memcmp(opts + 2, odin_opt_cache + 2, 8 * sizeof(double)) != 0) {
    if (odin_ready) return 2; /* structural options are fixed at the first call */
    if (odin_setup(opts)) return 3;
  }
  max_iter = (int) opts[0];
  tol = opts[1];
  min_iter = (int) opts[8];
  memcpy(x, arg[0], sizeof(double) * ODIN_NW);
  for (it = 0; it < max_iter; ++it) {
    odin_argv[0] = x;
    odin_argv[1] = arg[1];
    odin_resv[0] = odin_data;
    t0 = odin_now();
    if (odin_qp_data(odin_argv, odin_resv, odin_iwk, odin_wk, 0)) { status = 3; break; }
    t_data += odin_now() - t0;
    for (i = 0; i < ODIN_NQP; ++i) if (!isfinite(odin_data[i])) break;
    if (i < ODIN_NQP) { status = 3; break; }
    t0 = odin_now();
    odin_set_qp();
    qp_status = odin_solve_qp(&qp_iters);
    t_qp += odin_now() - t0;
    qp_total += qp_iters;
    if (qp_iters > qp_worst) qp_worst = qp_iters;
    if (qp_status != 0) { status = 2; break; }
    for (k = 0; k <= ODIN_N; ++k) {
      d_ocp_qp_sol_get_x(k, &odin_sol, odin_dz + odin_xoff[k]);
      if (odin_nu[k]) d_ocp_qp_sol_get_u(k, &odin_sol, odin_dz + odin_uoff[k]);
    }
    step = 0.0;
    for (i = 0; i < ODIN_NW; ++i) {
      double dw = odin_dz[odin_w_primary[i]];
      if (!isfinite(dw)) break;
      if (fabs(dw) > step) step = fabs(dw);
    }
    if (i < ODIN_NW) { status = 3; break; }
    if (opts[10] > 0) { /* convergence judged on the first control move only */
      step = 0.0;
      for (i = 0; i < ODIN_NU0; ++i) {
        double dw = fabs(odin_dz[odin_w_primary[odin_u0_var[i]]]);
        if (dw > step) step = dw;
      }
    }
    for (i = 0; i < ODIN_NW; ++i) x[i] += odin_dz[odin_w_primary[i]];
    if (it + 1 >= min_iter && step <= tol) { status = 0; ++it; break; }
  }
  if (status == 0 || status == 1) odin_multipliers(res[1], res[2]);
  else {
    if (res[1]) for (i = 0; i < ODIN_NW; ++i) res[1][i] = 0;
    if (res[2]) for (i = 0; i < ODIN_NG; ++i) res[2][i] = 0;
  }
  if (res[3]) {
    double *info = res[3];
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
  }
  return 0;
}
"""


def _c_array(name: str, values, ctype: str) -> str:
    vals = list(values)
    if not vals:
        vals = [0]
    if ctype == "double":
        body = ", ".join(repr(float(v)) for v in vals)
    else:
        body = ", ".join(str(int(v)) for v in vals)
    return f"static const {ctype} {name}[] = {{{body}}};"


def _driver_source(problem: NLPProblem, st: _Structure, fns: _Functions, pi_sign: float) -> str:
    """The C driver with the problem's tables filled in."""
    n = st.n
    nx_plant = len(st.next_vars[0])
    lay = fns.layout
    hess = fns.hessian
    # cross-stage Hessian entries would be lost: make sure there are none
    stage_of = np.empty(st.n_z, dtype=int)
    for k in range(n + 1):
        stage_of[st.x_off[k] : st.x_off[k] + st.nxs[k] + st.nus[k]] = k
    rows, cols = np.nonzero(hess)
    if np.any(stage_of[rows] != stage_of[cols]):
        raise _unsupported("the cost couples variables of different stages")
    hvals, off_q, off_s, off_r = [], [], [], []
    for k in range(n + 1):
        xs = np.arange(st.x_off[k], st.x_off[k] + st.nxs[k])
        us = np.arange(st.u_off[k], st.u_off[k] + st.nus[k])
        off_q.append(len(hvals))
        hvals += list(hess[np.ix_(xs, xs)].ravel(order="F"))
        off_s.append(len(hvals))
        hvals += list(hess[np.ix_(us, xs)].ravel(order="F"))
        off_r.append(len(hvals))
        hvals += list(hess[np.ix_(us, us)].ravel(order="F"))
    # box constraints: X_0 (equalities from the initial-state rows) and bounded controls
    idxbx, off_bx, nbx = [], [], []
    idxbu, off_bu, nbu, lbu_mask, ubu_mask, bu_var = [], [], [], [], [], []
    for k in range(n + 1):
        off_bx.append(len(idxbx))
        if k == 0:
            idxbx += list(range(st.nxs[0]))
        nbx.append(len(idxbx) - off_bx[-1])
        off_bu.append(len(idxbu))
        for i in range(st.nus[k]):
            v = int(st.z_src[st.u_off[k] + i])
            lo, hi = np.isfinite(problem.lbw[v]), np.isfinite(problem.ubw[v])
            if (lo or hi) and st.w_primary[v] == st.u_off[k] + i:
                idxbu.append(i)
                lbu_mask.append(1.0 if lo else 0.0)
                ubu_mask.append(1.0 if hi else 0.0)
                bu_var.append(v)
        nbu.append(len(idxbu) - off_bu[-1])
    # bounded variables that are not controls are not supported
    bounded = np.isfinite(problem.lbw) | np.isfinite(problem.ubw)
    if set(np.nonzero(bounded)[0].tolist()) != set(bu_var):
        raise _unsupported("only the controls of a stage may have variable bounds")
    lg_mask, ug_mask, off_gm, path_row = [], [], [], []
    for k in range(n + 1):
        off_gm.append(len(lg_mask))
        rows_k = st.path_rows[k]
        lg_mask += [1.0 if np.isfinite(v) else 0.0 for v in problem.lbg[rows_k]]
        ug_mask += [1.0 if np.isfinite(v) else 0.0 for v in problem.ubg[rows_k]]
        path_row += [int(r) for r in rows_k]
    order = np.argsort(st.init_vars)
    init_row = st.init_rows[order]
    dyn_row = np.concatenate(st.dyn_rows)
    u_start = problem.layout["w"]["U"].start
    first_move = np.arange(u_start, u_start + problem.n_input)

    def offs(name, values):
        return _c_array(name, [-1 if v is None else v for v in values], "int")

    arrays = "\n".join(
        [
            _c_array("odin_nx", st.nxs, "int"),
            _c_array("odin_nu", st.nus, "int"),
            _c_array("odin_ng", st.ngs, "int"),
            _c_array("odin_nbx", nbx, "int"),
            _c_array("odin_nbu", nbu, "int"),
            _c_array("odin_xoff", st.x_off, "int"),
            _c_array("odin_uoff", st.u_off, "int"),
            offs("odin_off_A", lay.A),
            offs("odin_off_B", lay.B),
            offs("odin_off_b", lay.b),
            offs("odin_off_C", lay.C),
            offs("odin_off_D", lay.D),
            offs("odin_off_lg", lay.lg),
            offs("odin_off_ug", lay.ug),
            _c_array("odin_hess", hvals, "double"),
            _c_array("odin_off_Q", off_q, "int"),
            _c_array("odin_off_S", off_s, "int"),
            _c_array("odin_off_R", off_r, "int"),
            _c_array("odin_idxbx", idxbx, "int"),
            _c_array("odin_off_bx", off_bx, "int"),
            _c_array("odin_idxbu", idxbu, "int"),
            _c_array("odin_off_bu", off_bu, "int"),
            _c_array("odin_lbu_mask", lbu_mask, "double"),
            _c_array("odin_ubu_mask", ubu_mask, "double"),
            _c_array("odin_bu_var", bu_var, "int"),
            _c_array("odin_lg_mask", lg_mask, "double"),
            _c_array("odin_ug_mask", ug_mask, "double"),
            _c_array("odin_off_gm", off_gm, "int"),
            _c_array("odin_path_row", path_row, "int"),
            _c_array("odin_subst", [1 if s else 0 for s in st.path_subst], "int"),
            _c_array("odin_init_row", init_row, "int"),
            _c_array("odin_dyn_row", dyn_row, "int"),
            _c_array("odin_w_primary", st.w_primary, "int"),
            _c_array("odin_u0_var", first_move, "int"),
            f"#define ODIN_NU0 {problem.n_input}",
            f"#define ODIN_PI_SIGN ({pi_sign:+.1f})",
        ]
    )
    n_g = len(problem.lbg)
    return string.Template(_DRIVER).substitute(
        N=n,
        NW=problem.n_w,
        NP=problem.n_p,
        NG=n_g,
        NZ=st.n_z,
        NQP=lay.size,
        NXP=nx_plant,
        OFF_Q=lay.q,
        OFF_LBZ=lay.lbz,
        OFF_UBZ=lay.ubz,
        OFF_GX=lay.gx,
        ARRAYS=arrays,
        RANGE_NW=", ".join(str(i) for i in range(problem.n_w)),
        RANGE_NP=", ".join(str(i) for i in range(problem.n_p)),
        RANGE_NG=", ".join(str(i) for i in range(n_g)),
    )


# --------------------------------------------------------------------------- solver

