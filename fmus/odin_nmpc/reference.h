/*
 * reference.h -- the reference path the NMPC tracks, with its obstacle detours and its time law.
 *
 * A C port of odin_cosim.control.reference.ReferencePath (the constructor,
 * s_at, reference_point, reference_yaw, pose_at, end_time, reference_length)
 * and of odin_cosim.control.detour.Detour, with scipy's and numpy's semantics
 * reproduced step by step, so that the poses equal the Python ones to
 * rounding (tests/test_reference_c.py compares them):
 *
 *   - the path: a parametric cubic spline through the waypoints on Lee's
 *     centripetal knots (t_{i+1} - t_i = |P_{i+1} - P_i|^(1/2)), natural end
 *     conditions, periodic ones when the first and last of 3 or more
 *     waypoints are equal (scipy CubicSpline with bc_type "natural" /
 *     "periodic", the tridiagonal systems solved as LAPACK dgtsv does, the
 *     periodic curve evaluated modulo its period);
 *   - arc length by 5-point Gauss-Legendre on samples_per_segment uniform
 *     sub-intervals of every spline piece; t(s) and the time law s(time) are
 *     cubic Hermite interpolants (scipy CubicHermiteSpline / PPoly:
 *     intervals closed on the left, the last one closed on both sides, the
 *     end polynomials extrapolated);
 *   - the detour: smooth lateral bumps around every obstacle the path passes
 *     within keep = radius + hull_radius + keep_out of, obstacles grouped
 *     into clusters (union-find), one side per cluster, clusters merged and
 *     bumps repaired in passes exactly as Detour does;
 *   - the yaw: atan2 of the detoured tangent, a vertical tangent keeping
 *     the previous yaw, unwrapped as numpy.unwrap, interpolated as
 *     numpy.interp.
 *
 * Agreement: positions within 7e-12 m and yaws within 2e-11 rad of Python's
 * over 1350 random references (numpy's matrix products go through BLAS, so
 * the last bits differ).
 * One decision turns on those last bits in Python itself: where the detoured
 * tangent's horizontal part reverses (e.g. a steep leg detoured within its
 * vertical plane) the yaw steps by pi between two nodes, and numpy.unwrap
 * adds 2 pi or not by the last bit of the two atan2 values; past such a grid
 * interval the yaw may differ from Python's by exactly 2 pi, and inside it
 * (one grid interval, length / ((n_waypoints - 1) samples_per_segment)) by
 * up to pi, the half turn interpolated the other way round (29 of 1350
 * random references have a half turn; 3 of them, all with keep_out 0.8, were
 * unwrapped differently).
 *
 * Which keep_out and hull_radius (ReferencePath.for_controller, the one rule
 * a controller's reference follows; the caller applies it):
 *   - mode "nmpc" (our controller): hull_radius = the vehicle's keep-clear
 *     radius, ControllerSettings.keep_clear_radius_for(model) = the bounding
 *     sphere of hull and thruster pods (VehicleShape.of(model).bounding_radius,
 *     0.408 m with the paper's geometry); keep_out = d_safe + DETOUR_MARGIN
 *     (DETOUR_MARGIN = 0.1 m); and when neither the APF (settings.apf) nor the
 *     obstacle constraints (settings.obstacle_constraints) are on, no
 *     obstacles at all (n_obstacles = 0: no detour);
 *   - mode "paper": hull_radius = HULL_RADIUS (0.2 m, the hull sphere), keep_out =
 *     d_safe + DETOUR_MARGIN, the scenario's obstacles.
 *   keep_out = 0 turns the detour off (the reference is the path itself).
 *   samples_per_segment is 400 (the Python default) everywhere.
 *
 * Plain C99, libc and libm only, no global state: every instance is
 * independent and its functions may run concurrently on different
 * instances (and on the same one: the query functions only read).  Compile
 * without floating-point contraction (-std=c99 implies -ffp-contract=off with
 * gcc; never -ffast-math) so that the arithmetic is the one of the Python
 * code.
 */
#ifndef ODIN_REFERENCE_H
#define ODIN_REFERENCE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct odin_reference odin_reference;

/*
 * Build the reference (ReferencePath(waypoints, speed, centers=, radii=,
 * keep_out=, hull_radius=, samples_per_segment=)).
 *
 * waypoints: n_waypoints x 3 (row-major, m), n_waypoints >= 2, finite, no two
 *   consecutive ones equal;
 * speed: m/s along the detoured reference, finite and > 0;
 * centers: n_obstacles x 3 (m), radii: n_obstacles (m, finite and > 0); both
 *   may be NULL when n_obstacles is 0;
 * keep_out: hull clearance (m) the detour keeps, finite and >= 0;
 * hull_radius: vehicle radius (m), finite and >= 0;
 * samples_per_segment: sub-intervals per spline piece, >= 4 (400 in Python).
 *
 * Returns NULL on bad input or when memory runs out, with a message naming
 * the input and the problem (e.g. "waypoints[3]=[1, 0, 0] equals
 * waypoints[2]") written into error (error_size bytes, always terminated;
 * error may be NULL).  The checks and their order are the Python
 * constructor's.
 */
odin_reference *odin_reference_create(const double *waypoints, int n_waypoints, double speed,
                                      const double *centers, const double *radii, int n_obstacles,
                                      double keep_out, double hull_radius, int samples_per_segment,
                                      char *error, size_t error_size);

/* Release a reference (NULL is accepted).  The functions below need a reference from odin_reference_create. */
void odin_reference_free(odin_reference *ref);

/*
 * The reference pose [x, y, z, 0, 0, yaw] at time t (s) = ReferencePath.pose_at(t):
 * the start before 0, the goal after odin_reference_end_time (NaN for a NaN t).
 */
void odin_reference_pose(const odin_reference *ref, double t, double pose[6]);

/* Time (s) at which the reference reaches the goal: detoured length / speed. */
double odin_reference_end_time(const odin_reference *ref);

/* Arc length (m) of the path through the waypoints (ReferencePath.length). */
double odin_reference_length(const odin_reference *ref);

/* Arc length (m) of the detoured reference (ReferencePath.reference_length), >= the path's. */
double odin_reference_detoured_length(const odin_reference *ref);

#ifdef __cplusplus
}
#endif

#endif /* ODIN_REFERENCE_H */
