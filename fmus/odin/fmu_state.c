/*
 * fmu_state.c -- the FMU state of the ODIN plant, for both FMI versions: get,
 * set, free, serialize, deserialize.  See cosimulation.h.
 *
 * Serialized layout (native byte order, x86_64 Linux): the version's 8-byte
 * magic ("ODINFMU2", "ODINFMU3"), u32 format version, u32 layout hash of the
 * variable names, u32 state-machine state, [FMI 3.0: u32 interface type],
 * u32 stopTimeDefined, then SERIAL_N_DOUBLES doubles (see pack_doubles).  The
 * magics differ, so a state serialized through one interface is refused by
 * the other.
 */
#include <string.h>

#include "cosimulation.h"

#define SERIAL_VERSION 1u
#define SERIAL_N_DOUBLES (1 + ODIN_N_STATES + ODIN_N_THRUSTERS + ODIN_N_CURRENT + ODIN_N_PARAMS + 3)

typedef struct {
    unsigned int magic;
    int state;
    OdinType type;
    ModelData data;
} OdinFMUState;

static size_t serial_header(const OdinFMI *fmi) { return fmi->serial_has_type ? 28u : 24u; }

static size_t serial_size(const OdinFMI *fmi) { return serial_header(fmi) + 8u * SERIAL_N_DOUBLES; }

static OdinFMUState *as_state(OdinInstance *comp, const char *function, void *s) {
    OdinFMUState *st = (OdinFMUState *)s;
    if (st == NULL) {
        odin_log_null(comp, function, comp->fmi->fmu_state_argument);
        return NULL;
    }
    if (st->magic != comp->fmi->fmu_state_magic) {
        odin_log_error(comp, "%s: %s is not a live state of this FMU (freed already, or foreign)", function,
                       comp->fmi->fmu_state_argument);
        return NULL;
    }
    return st;
}

static OdinFMUState *state_for_writing(OdinInstance *comp, const char *function, void **FMUState) {
    OdinFMUState *st;
    if (*FMUState != NULL) return as_state(comp, function, *FMUState);
    st = (OdinFMUState *)comp->allocate(1, sizeof(OdinFMUState));
    if (st == NULL) {
        odin_log_error(comp, "%s: out of memory", function);
        return NULL;
    }
    st->magic = comp->fmi->fmu_state_magic;
    *FMUState = st;
    return st;
}

/* Whether an instance of `type` can ever be in the state-machine state `s`. */
static int state_fits_type(const OdinFMI *fmi, int s, OdinType type) {
    if (s & fmi->states.cs_only) return type == OdinCoSimulation;
    if (s & (fmi->states.event_mode | fmi->states.continuous_time_mode)) return type == OdinModelExchange;
    return 1;
}

OdinStatus odin_get_fmu_state(OdinInstance *comp, const char *function, void **FMUState) {
    OdinFMUState *st;
    if (FMUState == NULL) {
        odin_log_null(comp, function, comp->fmi->fmu_state_argument);
        return OdinError;
    }
    st = state_for_writing(comp, function, FMUState);
    if (st == NULL) return OdinError;
    st->state = comp->state;
    st->type = comp->type;
    st->data = comp->data;
    return OdinOK;
}

OdinStatus odin_set_fmu_state(OdinInstance *comp, const char *function, void *FMUState) {
    OdinFMUState *st = as_state(comp, function, FMUState);
    if (st == NULL) return OdinError;
    if (!state_fits_type(comp->fmi, st->state, comp->type)) {
        odin_log_error(comp, "%s: the %s was taken in state %s, which a %s instance never has", function,
                       comp->fmi->fmu_state_argument, odin_state_name(comp->fmi, st->state),
                       odin_type_name(comp->type));
        return OdinError;
    }
    comp->data = st->data;
    comp->state = st->state;
    odin_log_calls(comp, "%s: t = %.17g, state %s", function, comp->data.time, odin_state_name(comp->fmi, comp->state));
    return OdinOK;
}

OdinStatus odin_free_fmu_state(OdinInstance *comp, const char *function, void **FMUState) {
    OdinFMUState *st;
    if (FMUState == NULL) {
        odin_log_null(comp, function, comp->fmi->fmu_state_argument);
        return OdinError;
    }
    if (*FMUState == NULL) return OdinOK;
    st = as_state(comp, function, *FMUState);
    if (st == NULL) return OdinError;
    st->magic = 0u;
    comp->release(st);
    *FMUState = NULL;
    return OdinOK;
}

OdinStatus odin_serialized_fmu_state_size(OdinInstance *comp, const char *function, void *FMUState, size_t *size) {
    if (size == NULL) {
        odin_log_null(comp, function, "size");
        return OdinError;
    }
    if (as_state(comp, function, FMUState) == NULL) return OdinError;
    *size = serial_size(comp->fmi);
    return OdinOK;
}

static void put_u32(unsigned char *out, unsigned int v) { memcpy(out, &v, 4); }

static unsigned int get_u32(const unsigned char *in) {
    unsigned int v;
    memcpy(&v, in, 4);
    return v;
}

/* The doubles of a ModelData in serialization order. */
static void pack_doubles(const ModelData *d, double *out) {
    size_t n = 0;
    out[n++] = d->time;
    memcpy(out + n, d->x, sizeof(d->x)); n += ODIN_N_STATES;
    memcpy(out + n, d->u, sizeof(d->u)); n += ODIN_N_THRUSTERS;
    memcpy(out + n, d->v_c, sizeof(d->v_c)); n += ODIN_N_CURRENT;
    memcpy(out + n, d->p, sizeof(d->p)); n += ODIN_N_PARAMS;
    out[n++] = d->rk4_step;
    out[n++] = d->start_time;
    out[n++] = d->stop_time;
}

static void unpack_doubles(ModelData *d, const double *in) {
    size_t n = 0;
    d->time = in[n++];
    memcpy(d->x, in + n, sizeof(d->x)); n += ODIN_N_STATES;
    memcpy(d->u, in + n, sizeof(d->u)); n += ODIN_N_THRUSTERS;
    memcpy(d->v_c, in + n, sizeof(d->v_c)); n += ODIN_N_CURRENT;
    memcpy(d->p, in + n, sizeof(d->p)); n += ODIN_N_PARAMS;
    d->rk4_step = in[n++];
    d->start_time = in[n++];
    d->stop_time = in[n++];
}

OdinStatus odin_serialize_fmu_state(OdinInstance *comp, const char *function, void *FMUState,
                                    unsigned char serializedState[], size_t size) {
    const OdinFMI *fmi = comp->fmi;
    double values[SERIAL_N_DOUBLES];
    size_t at = 16;
    OdinFMUState *st = as_state(comp, function, FMUState);
    if (st == NULL) return OdinError;
    if (serializedState == NULL) {
        odin_log_null(comp, function, "serializedState");
        return OdinError;
    }
    if (size < serial_size(fmi)) {
        odin_log_error(comp, "%s: size = %u bytes is too small, need %u", function, (unsigned)size,
                       (unsigned)serial_size(fmi));
        return OdinError;
    }
    memcpy(serializedState, fmi->serial_magic, 8);
    put_u32(serializedState + 8, SERIAL_VERSION);
    put_u32(serializedState + 12, odin_layout_hash());
    put_u32(serializedState + at, (unsigned int)st->state);
    at += 4;
    if (fmi->serial_has_type) {
        put_u32(serializedState + at, (unsigned int)st->type);
        at += 4;
    }
    put_u32(serializedState + at, (unsigned int)st->data.stop_time_defined);
    pack_doubles(&st->data, values);
    memcpy(serializedState + serial_header(fmi), values, sizeof(values));
    return OdinOK;
}

/* The state-machine state (and interface type) recorded in a serialized state; 0 when invalid (logged). */
static int saved_state(OdinInstance *comp, const char *function, const unsigned char serializedState[],
                       OdinType *type) {
    const OdinFMI *fmi = comp->fmi;
    const unsigned int s = get_u32(serializedState + 16);
    const unsigned int t = fmi->serial_has_type ? get_u32(serializedState + 20) : (unsigned int)comp->type;
    const int valid = s != 0u && (s & (s - 1u)) == 0u && (s & (unsigned int)fmi->states.fmu_state_saved) &&
                      (!fmi->serial_has_type ||
                       (t <= (unsigned int)OdinCoSimulation && state_fits_type(fmi, (int)s, (OdinType)t)));
    if (valid) {
        *type = (OdinType)t;
        return (int)s;
    }
    if (fmi->serial_has_type) {
        odin_log_error(comp, "%s: invalid saved FSM state %u (interface type %u)", function, s, t);
    } else {
        odin_log_error(comp, "%s: invalid saved FSM state %u", function, s);
    }
    return 0;
}

OdinStatus odin_deserialize_fmu_state(OdinInstance *comp, const char *function, const unsigned char serializedState[],
                                      size_t size, void **FMUState) {
    const OdinFMI *fmi = comp->fmi;
    double values[SERIAL_N_DOUBLES];
    ModelData d;
    OdinType type = comp->type;
    const char *problem = NULL;
    int state, vr;
    OdinFMUState *st;
    if (serializedState == NULL) {
        odin_log_null(comp, function, "serializedState");
        return OdinError;
    }
    if (FMUState == NULL) {
        odin_log_null(comp, function, fmi->fmu_state_argument);
        return OdinError;
    }
    if (size != serial_size(fmi)) {
        odin_log_error(comp, "%s: size = %u bytes, expected %u", function, (unsigned)size, (unsigned)serial_size(fmi));
        return OdinError;
    }
    if (memcmp(serializedState, fmi->serial_magic, 8) != 0 || get_u32(serializedState + 8) != SERIAL_VERSION) {
        odin_log_error(comp, "%s: the bytes are not a serialized %s (version %u)", function, fmi->serial_what,
                       SERIAL_VERSION);
        return OdinError;
    }
    if (get_u32(serializedState + 12) != odin_layout_hash()) {
        odin_log_error(comp, "%s: the state was serialized by an FMU with other variables", function);
        return OdinError;
    }
    state = saved_state(comp, function, serializedState, &type);
    if (state == 0) return OdinError;
    memcpy(values, serializedState + serial_header(fmi), sizeof(values));
    memset(&d, 0, sizeof(d));
    unpack_doubles(&d, values);
    d.stop_time_defined = get_u32(serializedState + serial_header(fmi) - 4) ? 1 : 0;
    vr = odin_check_all(&d, &problem);
    if (vr >= 0) {
        odin_log_error(comp, "%s: variable \"%s\" (vr=%d) %s", function, odin_variable_names[vr], vr, problem);
        return OdinError;
    }
    st = state_for_writing(comp, function, FMUState);
    if (st == NULL) return OdinError;
    st->state = state;
    st->type = type;
    st->data = d;
    return OdinOK;
}
