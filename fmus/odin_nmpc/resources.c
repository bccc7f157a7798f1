/*
 * resources.c -- reading the controller FMU's resource files (see resources.h).
 */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "resources.h"

#define MAX_FILE_BYTES (64L * 1024L * 1024L)
#define MAX_COLUMNS 4

static char *with_slash(const char *text, size_t n) {
    const int slash = n > 0 && text[n - 1] == '/';
    char *out = (char *)malloc(n + 2);
    if (!out) return NULL;
    memcpy(out, text, n);
    if (!slash) out[n++] = '/';
    out[n] = '\0';
    return out;
}

static int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

char *nmpc_resource_dir_from_uri(const char *uri, char *error, size_t error_size) {
    const char *path;
    char *decoded, *out;
    size_t i, n = 0;
    if (uri == NULL || uri[0] == '\0') {
        snprintf(error, error_size, "fmuResourceLocation is %s: the controller reads its obstacles and waypoints "
                 "from resources/" NMPC_OBSTACLES_FILE " and resources/" NMPC_PATH_FILE, uri ? "empty" : "NULL");
        return NULL;
    }
    if (strncmp(uri, "file://", 7) == 0) {
        path = uri + 7;
        if (path[0] != '/') { /* file://host/path: only the local host */
            if (strncmp(path, "localhost/", 10) != 0) {
                snprintf(error, error_size, "fmuResourceLocation \"%s\" names another host; this FMU reads local "
                         "files only", uri);
                return NULL;
            }
            path += 9;
        }
    } else if (strncmp(uri, "file:/", 6) == 0) {
        path = uri + 5;
    } else {
        snprintf(error, error_size, "fmuResourceLocation \"%s\" is not a file: URI", uri);
        return NULL;
    }
    decoded = (char *)malloc(strlen(path) + 1);
    if (!decoded) {
        snprintf(error, error_size, "out of memory");
        return NULL;
    }
    for (i = 0; path[i]; i++) {
        if (path[i] == '%' && hex_value(path[i + 1]) >= 0 && hex_value(path[i + 2]) >= 0) {
            decoded[n++] = (char)(16 * hex_value(path[i + 1]) + hex_value(path[i + 2]));
            i += 2;
        } else {
            decoded[n++] = path[i];
        }
    }
    out = with_slash(decoded, n);
    free(decoded);
    if (!out) snprintf(error, error_size, "out of memory");
    return out;
}

char *nmpc_resource_dir_from_path(const char *path, char *error, size_t error_size) {
    char *out;
    if (path == NULL || path[0] == '\0') {
        snprintf(error, error_size, "resourcePath is %s: the controller reads its obstacles and waypoints from "
                 "resources/" NMPC_OBSTACLES_FILE " and resources/" NMPC_PATH_FILE, path ? "empty" : "NULL");
        return NULL;
    }
    out = with_slash(path, strlen(path));
    if (!out) snprintf(error, error_size, "out of memory");
    return out;
}

/* ---------------------------------------------------------------------------
 * CSV tables of numbers
 * ------------------------------------------------------------------------- */

typedef struct {
    double *values; /* rows x cols, row-major */
    int rows, cols;
    int *lines;     /* the line of each row (for later messages) */
} Table;

static char *read_file(const char *dir, const char *name, char *error, size_t error_size) {
    char path[4096];
    FILE *f;
    long size;
    char *text;
    if (snprintf(path, sizeof(path), "%s%s", dir, name) >= (int)sizeof(path)) {
        snprintf(error, error_size, "resources/%s: the resource path is too long", name);
        return NULL;
    }
    f = fopen(path, "rb");
    if (!f) {
        snprintf(error, error_size, "resources/%s: cannot open %s: %s", name, path, strerror(errno));
        return NULL;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (size = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        snprintf(error, error_size, "resources/%s: cannot read %s", name, path);
        fclose(f);
        return NULL;
    }
    if (size > MAX_FILE_BYTES) {
        snprintf(error, error_size, "resources/%s: %ld bytes, more than the %ld this FMU reads", name, size,
                 MAX_FILE_BYTES);
        fclose(f);
        return NULL;
    }
    text = (char *)malloc((size_t)size + 1);
    if (!text || fread(text, 1, (size_t)size, f) != (size_t)size) {
        snprintf(error, error_size, "resources/%s: cannot read %s", name, path);
        free(text);
        fclose(f);
        return NULL;
    }
    fclose(f);
    text[size] = '\0';
    if (memchr(text, '\0', (size_t)size) != NULL) {
        snprintf(error, error_size, "resources/%s: contains a NUL byte; not a text file", name);
        free(text);
        return NULL;
    }
    return text;
}

static char *trim(char *s) {
    char *end;
    while (*s && isspace((unsigned char)*s)) s++;
    end = s + strlen(s);
    while (end > s && isspace((unsigned char)end[-1])) *--end = '\0';
    return s;
}

/* splits `line` at commas into at most MAX_COLUMNS + 1 trimmed fields; returns their count */
static int split(char *line, char *fields[MAX_COLUMNS + 1]) {
    int n = 0;
    char *s = line;
    for (;;) {
        char *comma = strchr(s, ',');
        if (comma) *comma = '\0';
        if (n <= MAX_COLUMNS) fields[n] = trim(s);
        n++;
        if (!comma) break;
        s = comma + 1;
    }
    return n;
}

static int check_header(const char *name, int line, char *fields[], int n, const char *const *columns, int cols,
                        char *error, size_t error_size) {
    char expected[128] = "";
    int i, ok = n == cols;
    for (i = 0; i < cols; i++) {
        strcat(expected, i ? "," : "");
        strcat(expected, columns[i]);
        if (ok && strcmp(fields[i], columns[i]) != 0) ok = 0;
    }
    if (ok) return 0;
    if (n != cols) {
        snprintf(error, error_size, "resources/%s, line %d: the header has %d column%s, expected the %d of \"%s\"",
                 name, line, n, n == 1 ? "" : "s", cols, expected);
        return -1;
    }
    for (i = 0; i < cols; i++) {
        if (strcmp(fields[i], columns[i]) != 0) break;
    }
    snprintf(error, error_size, "resources/%s, line %d, column %d: header \"%s\" must be \"%s\" (the header is \"%s\")",
             name, line, i + 1, fields[i], columns[i], expected);
    return -1;
}

static int parse_row(const char *name, int line, char *fields[], int n, const char *const *columns, int cols,
                     double *row, char *error, size_t error_size) {
    int i;
    if (n != cols) {
        snprintf(error, error_size, "resources/%s, line %d: %d field%s, expected %d (%s)", name, line, n,
                 n == 1 ? "" : "s", cols, cols == 4 ? "x,y,z,radius" : "x,y,z");
        return -1;
    }
    for (i = 0; i < cols; i++) {
        char *end;
        errno = 0;
        row[i] = strtod(fields[i], &end);
        if (fields[i][0] == '\0') {
            snprintf(error, error_size, "resources/%s, line %d, column %d (%s): empty; a number is needed", name,
                     line, i + 1, columns[i]);
            return -1;
        }
        if (*end != '\0' || end == fields[i]) {
            snprintf(error, error_size, "resources/%s, line %d, column %d (%s): \"%s\" is not a number", name, line,
                     i + 1, columns[i], fields[i]);
            return -1;
        }
        if (!isfinite(row[i])) {
            snprintf(error, error_size, "resources/%s, line %d, column %d (%s): \"%s\" is not finite", name, line,
                     i + 1, columns[i], fields[i]);
            return -1;
        }
    }
    return 0;
}

static void free_table(Table *t) {
    free(t->values);
    free(t->lines);
    t->values = NULL;
    t->lines = NULL;
}

static int read_table(const char *dir, const char *name, const char *const *columns, int cols, Table *t,
                      char *error, size_t error_size) {
    char *text = read_file(dir, name, error, error_size), *line, *next;
    int line_no = 0, header_seen = 0, capacity = 16, status = 0;
    memset(t, 0, sizeof(*t));
    if (!text) return -1;
    t->cols = cols;
    t->values = (double *)malloc(sizeof(double) * (size_t)(capacity * cols));
    t->lines = (int *)malloc(sizeof(int) * (size_t)capacity);
    for (line = text; line && status == 0 && t->values && t->lines; line = next) {
        char *fields[MAX_COLUMNS + 1], *content;
        int n;
        next = strchr(line, '\n');
        if (next) *next++ = '\0';
        line_no++;
        content = trim(line);
        if (content[0] == '\0' || content[0] == '#') continue;
        n = split(content, fields);
        if (!header_seen) {
            status = check_header(name, line_no, fields, n, columns, cols, error, error_size);
            header_seen = 1;
            continue;
        }
        if (t->rows == capacity) {
            double *values = (double *)realloc(t->values, sizeof(double) * (size_t)(2 * capacity * cols));
            int *lines = values ? (int *)realloc(t->lines, sizeof(int) * (size_t)(2 * capacity)) : NULL;
            if (values) t->values = values;
            if (lines) t->lines = lines;
            if (!values || !lines) break;
            capacity *= 2;
        }
        status = parse_row(name, line_no, fields, n, columns, cols, t->values + t->rows * cols, error, error_size);
        if (status == 0) t->lines[t->rows++] = line_no;
    }
    free(text);
    if (status == 0 && (!t->values || !t->lines || (line && t->rows == capacity))) {
        snprintf(error, error_size, "resources/%s: out of memory", name);
        status = -1;
    }
    if (status == 0 && !header_seen) {
        char expected[64] = "";
        int i;
        for (i = 0; i < cols; i++) {
            strcat(expected, i ? "," : "");
            strcat(expected, columns[i]);
        }
        snprintf(error, error_size, "resources/%s: the file is empty; its first line must be the header \"%s\"", name,
                 expected);
        status = -1;
    }
    if (status != 0) free_table(t);
    return status;
}

int nmpc_read_obstacles(const char *dir, double **centers, double **radii, int *n, char *error, size_t error_size) {
    static const char *const columns[] = {"x", "y", "z", "radius"};
    Table t;
    int i;
    *centers = *radii = NULL;
    *n = 0;
    if (read_table(dir, NMPC_OBSTACLES_FILE, columns, 4, &t, error, error_size) != 0) return -1;
    *centers = (double *)malloc(sizeof(double) * (size_t)(3 * t.rows + 1));
    *radii = (double *)malloc(sizeof(double) * (size_t)(t.rows + 1));
    if (!*centers || !*radii) {
        snprintf(error, error_size, "resources/" NMPC_OBSTACLES_FILE ": out of memory");
        free(*centers);
        free(*radii);
        *centers = *radii = NULL;
        free_table(&t);
        return -1;
    }
    for (i = 0; i < t.rows; i++) {
        const double *row = t.values + 4 * i;
        if (!(row[3] > 0)) {
            snprintf(error, error_size, "resources/" NMPC_OBSTACLES_FILE ", line %d, column 4 (radius): %.17g must "
                     "be > 0", t.lines[i], row[3]);
            free(*centers);
            free(*radii);
            *centers = *radii = NULL;
            free_table(&t);
            return -1;
        }
        memcpy(*centers + 3 * i, row, 3 * sizeof(double));
        (*radii)[i] = row[3];
    }
    *n = t.rows;
    free_table(&t);
    return 0;
}

int nmpc_read_path(const char *dir, double **waypoints, int *m, char *error, size_t error_size) {
    static const char *const columns[] = {"x", "y", "z"};
    Table t;
    int i;
    *waypoints = NULL;
    *m = 0;
    if (read_table(dir, NMPC_PATH_FILE, columns, 3, &t, error, error_size) != 0) return -1;
    if (t.rows < 2) {
        snprintf(error, error_size, "resources/" NMPC_PATH_FILE ": %d waypoint%s, at least 2 are needed", t.rows,
                 t.rows == 1 ? "" : "s");
        free_table(&t);
        return -1;
    }
    for (i = 1; i < t.rows; i++) {
        const double *a = t.values + 3 * (i - 1), *b = t.values + 3 * i;
        if (a[0] == b[0] && a[1] == b[1] && a[2] == b[2]) {
            snprintf(error, error_size, "resources/" NMPC_PATH_FILE ", line %d: the waypoint equals the one before it "
                     "(line %d); consecutive waypoints must differ", t.lines[i], t.lines[i - 1]);
            free_table(&t);
            return -1;
        }
    }
    *waypoints = t.values;
    *m = t.rows;
    free(t.lines);
    return 0;
}
