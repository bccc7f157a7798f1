/*
 * resources.h -- the controller FMU's resource files, read at instantiation:
 *
 *   resources/obstacles.csv   header "x,y,z,radius"; one spherical obstacle per row (m); none is fine
 *   resources/path.csv        header "x,y,z"; the waypoints of the reference path (m), at least 2,
 *                             no two consecutive ones equal
 *
 * Plain CSV: comma-separated numbers (C locale: '.' is the decimal point),
 * spaces around a field ignored, empty lines and lines starting with '#'
 * skipped.  A problem is reported with the file, the line and the column
 * (number and name), e.g. resources/obstacles.csv, line 3, column 4
 * (radius): "-0.5" must be > 0.  No FMI types.
 */
#ifndef ODIN_NMPC_RESOURCES_H
#define ODIN_NMPC_RESOURCES_H

#include <stddef.h>

#define NMPC_OBSTACLES_FILE "obstacles.csv"
#define NMPC_PATH_FILE "path.csv"

/* The resource folder of an FMI 2.0 fmuResourceLocation (a file: URI, percent-decoded), malloc'ed with a
   trailing '/'; NULL with a message. */
char *nmpc_resource_dir_from_uri(const char *uri, char *error, size_t error_size);

/* A copy of an FMI 3.0 resourcePath with a trailing '/', malloc'ed; NULL with a message. */
char *nmpc_resource_dir_from_path(const char *path, char *error, size_t error_size);

/* obstacles.csv: n obstacles into malloc'ed centers (n x 3) and radii (n); 0, or -1 with a message. */
int nmpc_read_obstacles(const char *dir, double **centers, double **radii, int *n, char *error, size_t error_size);

/* path.csv: m waypoints into a malloc'ed array (m x 3); 0, or -1 with a message. */
int nmpc_read_path(const char *dir, double **waypoints, int *m, char *error, size_t error_size);

#endif /* ODIN_NMPC_RESOURCES_H */
