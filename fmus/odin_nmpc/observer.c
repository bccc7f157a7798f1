/*
 * observer.c -- the disturbance observer of offset-free control (see observer.h), in the operation order of
 * DisturbanceObserver.measured (numpy's 6 x 6 matrix-vector product may sum in another order: round-off).
 */
#include <math.h>
#include <string.h>

#include "observer.h"
#include "planning.h"

#define NX 12
#define NU 8

void nmpc_observer_measured(NmpcObserver *o, const double x[NX]) {
    int i, j;
    if (o->have_x && o->have_u && nmpc_all_finite(x, NX)) {
        double in[NX + NU + 6 + 3 + NMPC_OBSERVER_MAX_PARAMS + 1], predicted[NX], correction[6];
        memcpy(in, o->x, NX * sizeof(double));
        memcpy(in + NX, o->u, NU * sizeof(double));
        memcpy(in + NX + NU, o->d, 6 * sizeof(double));
        memcpy(in + NX + NU + 6, o->current, 3 * sizeof(double));
        memcpy(in + NX + NU + 9, o->params, (size_t)o->n_params * sizeof(double));
        in[NX + NU + 9 + o->n_params] = o->period;
        o->arg[0] = in;
        o->res[0] = predicted;
        if (o->step(o->arg, o->res, o->iw, o->w, 0) == 0) {
            for (i = 0; i < 6; i++) {
                double s = 0.0;
                for (j = 0; j < 6; j++) s += o->gain[6 * i + j] * (x[6 + j] - predicted[6 + j]);
                correction[i] = s;
            }
            if (nmpc_all_finite(correction, 6)) {
                for (i = 0; i < 6; i++) o->d[i] = o->d[i] + correction[i];
            }
        }
    }
    memcpy(o->x, x, NX * sizeof(double));
    o->have_x = 1;
}

void nmpc_observer_commanded(NmpcObserver *o, const double u[NU]) {
    memcpy(o->u, u, NU * sizeof(double));
    o->have_u = 1;
}

void nmpc_observer_reset(NmpcObserver *o) {
    memset(o->d, 0, sizeof(o->d));
    o->have_x = o->have_u = 0;
}
