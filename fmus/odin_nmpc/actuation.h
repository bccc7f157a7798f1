/*
 * actuation.h -- what lies between the NMPC's move and the thrusters: the
 * APF's repulsive force (odin_cosim.control.apf.RepulsiveField) and the
 * thruster allocation (odin_cosim.model.allocation.Allocator), in the
 * operation order of the Python code.  No FMI types, no state.
 */
#ifndef ODIN_NMPC_ACTUATION_H
#define ODIN_NMPC_ACTUATION_H

/* np.clip(v, lo, hi): NaN stays NaN (every comparison with it is false). */
static inline double nmpc_clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* R1(eta), the body-to-inertial rotation of paper eq. 3 (Z-Y-X Euler angles), row-major. */
void nmpc_rotation(double phi, double theta, double psi, double r[9]);

/* The APF's parameters (RepulsiveField's attributes). */
typedef struct {
    double k_rep;         /* gain (J) */
    double d;             /* influence in rho units: influence^2 / 2 (m^2) */
    double sensor_range;  /* m, centre to centre */
    double hull_radius;   /* m: the keep-clear radius */
    double min_clearance; /* floor of the hull clearance (m) */
} NmpcApf;

/* NmpcApf of an influence distance given as a hull clearance (m). */
NmpcApf nmpc_apf(double k_rep, double influence, double sensor_range, double hull_radius, double min_clearance);

/* RepulsiveField.body_force: the repulsive force at eta[0:3] rotated into the body frame by R1(eta)^T (N). */
void nmpc_apf_body_force(const NmpcApf *apf, const double eta[6], const double *centers, const double *radii,
                         int n_obstacles, double force[3]);

/* NMPCController.set_disturbance: the input cost's reference of offset-free control, the thrust that holds the
   vehicle against the disturbance tau_d: u_hover - E^+ tau_d (e_pinv: 8 x 6, row-major). */
void nmpc_offset_free_reference(const double e_pinv[48], const double u_hover[8], const double tau_d[6],
                                double u_ref[8]);

/* tau = E u (E: 6 x 8, row-major). */
void nmpc_allocation_tau(const double e[48], const double u[8], double tau[6]);

/* Allocator.bounded: E^+ tau when within +-limit, else the redistributed pseudo-inverse
   (bounded_allocation with 8 passes at most); e_pinv: 8 x 6, row-major. */
void nmpc_allocation_bounded(const double e[48], const double e_pinv[48], const double tau[6], double limit,
                             double u[8]);

/* NMPCController._allocate with known thruster faults: the thrusters fixed by their bounds (lo == hi) at them,
   bounded_allocation of the rest of tau over the working ones within +-limit, then each within [lo, hi]. */
void nmpc_allocation_known_faults(const double e[48], const double lo[8], const double hi[8], const double tau[6],
                                  double limit, double u[8]);

/* What lies between the NMPC's move and the thrusters, as NMPCController._apply reads it.  The pointers are the
   caller's tables (the controller FMU's instance, or the Python controller's arrays). */
typedef struct {
    const double *e;       /* the allocation matrix E (6 x 8, row-major) */
    const double *e_pinv;  /* its pseudo-inverse (8 x 6, row-major) */
    const double *lo;      /* each thruster's lower bound (N): -limit, or a known fault's */
    const double *hi;      /* each thruster's upper bound (N) */
    double limit;          /* the thrust limit (N) */
    int known_faults;      /* 1: a bound is a known fault's (allocate over the thrusters that work) */
    int apf_on;            /* 0: no APF (the saturated move is the thrust) */
    NmpcApf apf;           /* the APF's parameters */
    const double *centers; /* the APF's obstacles: n x 3 centres */
    const double *radii;   /* and n radii */
    int n_obstacles;
} NmpcActuation;

/* NMPCController._apply: the move u_nmpc saturated to [lo, hi] (u_applied); then, with the APF, the thrust that
   realises E u_applied plus the APF's body force at x, allocated within the bounds (thrust); without the APF the
   thrust is u_applied.  1 when u_nmpc and the thrust are finite (the saturation would hide an inf), else 0. */
int nmpc_actuate(const NmpcActuation *a, const double x[12], const double u_nmpc[8], double thrust[8],
                 double u_applied[8]);

#endif /* ODIN_NMPC_ACTUATION_H */
