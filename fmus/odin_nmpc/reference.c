/* reference.c -- PLACEHOLDER (see reference.h): a polyline at constant speed. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "reference.h"

struct odin_reference {
    int m;
    double speed, length;
    double *pts, *s;
};

odin_reference *odin_reference_create(const double *waypoints, int n_waypoints, double speed,
    const double *centers, const double *radii, int n_obstacles, double keep_out,
    double hull_radius, int samples_per_segment, char *error, size_t error_size) {
    odin_reference *r;
    int i;
    (void)centers; (void)radii; (void)n_obstacles; (void)keep_out; (void)hull_radius; (void)samples_per_segment;
    if (n_waypoints < 2 || !(speed > 0)) {
        snprintf(error, error_size, "need 2 waypoints and speed > 0");
        return NULL;
    }
    r = (odin_reference *)calloc(1, sizeof(*r));
    r->m = n_waypoints;
    r->speed = speed;
    r->pts = (double *)malloc(sizeof(double) * 3 * n_waypoints);
    r->s = (double *)malloc(sizeof(double) * n_waypoints);
    memcpy(r->pts, waypoints, sizeof(double) * 3 * n_waypoints);
    r->s[0] = 0;
    for (i = 1; i < n_waypoints; i++) {
        double dx = r->pts[3*i] - r->pts[3*i-3], dy = r->pts[3*i+1] - r->pts[3*i-2], dz = r->pts[3*i+2] - r->pts[3*i-1];
        r->s[i] = r->s[i-1] + sqrt(dx*dx + dy*dy + dz*dz);
    }
    r->length = r->s[n_waypoints - 1];
    return r;
}

void odin_reference_free(odin_reference *ref) {
    if (!ref) return;
    free(ref->pts); free(ref->s); free(ref);
}

void odin_reference_pose(const odin_reference *r, double t, double pose[6]) {
    double s = t * r->speed, f;
    int i = 0;
    if (s < 0) s = 0;
    if (s > r->length) s = r->length;
    while (i < r->m - 2 && s > r->s[i + 1]) i++;
    f = (s - r->s[i]) / (r->s[i + 1] - r->s[i]);
    pose[0] = r->pts[3*i] + f * (r->pts[3*i+3] - r->pts[3*i]);
    pose[1] = r->pts[3*i+1] + f * (r->pts[3*i+4] - r->pts[3*i+1]);
    pose[2] = r->pts[3*i+2] + f * (r->pts[3*i+5] - r->pts[3*i+2]);
    pose[3] = pose[4] = 0;
    pose[5] = atan2(r->pts[3*i+4] - r->pts[3*i+1], r->pts[3*i+3] - r->pts[3*i]);
}

double odin_reference_end_time(const odin_reference *r) { return r->length / r->speed; }
double odin_reference_length(const odin_reference *r) { return r->length; }
double odin_reference_detoured_length(const odin_reference *r) { return r->length; }
