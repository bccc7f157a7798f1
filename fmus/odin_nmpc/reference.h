/*
 * reference.h -- PLACEHOLDER until the reference of fmus/odin_nmpc lands (written elsewhere).
 * The API is the final one; the placeholder's path is the polyline through the waypoints
 * (no spline, no detour), only so that the FMU builds and runs.
 */
#ifndef ODIN_REFERENCE_H
#define ODIN_REFERENCE_H

#include <stddef.h>

typedef struct odin_reference odin_reference;
odin_reference *odin_reference_create(const double *waypoints /* m x 3 */, int n_waypoints, double speed,
    const double *centers /* n x 3 */, const double *radii, int n_obstacles, double keep_out,
    double hull_radius, int samples_per_segment, char *error, size_t error_size);  /* NULL + message on bad input */
void odin_reference_free(odin_reference *ref);
void odin_reference_pose(const odin_reference *ref, double t, double pose[6]);  /* = ReferencePath.pose_at(t) */
double odin_reference_end_time(const odin_reference *ref);
double odin_reference_length(const odin_reference *ref);
double odin_reference_detoured_length(const odin_reference *ref);

#endif
