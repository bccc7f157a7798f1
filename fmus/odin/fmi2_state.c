/*
 * fmi2_state.c -- FMI 2.0 FMU state of the ODIN plant: get, set, free, serialize.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2_glue.h"

/* ---------------------------------------------------------------------------
 * FMU state: get, set, free, serialize
 * ------------------------------------------------------------------------- */

#define ODIN_STATE_MAGIC 0x4f44494eu /* "ODIN" */
#define ODIN_SERIAL_MAGIC "ODINFMU2"
#define ODIN_SERIAL_VERSION 1u
#define ODIN_SERIAL_N_DOUBLES (1 + ODIN_N_STATES + ODIN_N_THRUSTERS + ODIN_N_CURRENT + ODIN_N_PARAMS + 3)
#define ODIN_SERIAL_HEADER 24
#define ODIN_SERIAL_SIZE (ODIN_SERIAL_HEADER + 8 * ODIN_SERIAL_N_DOUBLES)

typedef struct {
    unsigned int magic;
    ModelState state;
    ModelData data;
} OdinFMUState;

static OdinFMUState *as_state(ModelInstance *comp, const char *function, fmi2FMUstate s) {
    OdinFMUState *st = (OdinFMUState *)s;
    if (st == NULL) {
        odin_log_error(comp, "%s: argument \"FMUstate\" is NULL", function);
        return NULL;
    }
    if (st->magic != ODIN_STATE_MAGIC) {
        odin_log_error(comp, "%s: FMUstate is not a live state of this FMU (freed already, or foreign)", function);
        return NULL;
    }
    return st;
}

static OdinFMUState *state_for_writing(ModelInstance *comp, const char *function, fmi2FMUstate *FMUstate) {
    OdinFMUState *st;
    if (*FMUstate != NULL) return as_state(comp, function, *FMUstate);
    st = (OdinFMUState *)comp->callbacks.allocateMemory(1, sizeof(OdinFMUState));
    if (st == NULL) {
        odin_log_error(comp, "%s: out of memory", function);
        return NULL;
    }
    st->magic = ODIN_STATE_MAGIC;
    *FMUstate = st;
    return st;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    OdinFMUState *st;
    BEGIN(fmi2GetFMUstate);
    NOT_NULL(fmi2GetFMUstate, FMUstate);
    st = state_for_writing(comp, "fmi2GetFMUstate", FMUstate);
    if (st == NULL) return fmi2Error;
    st->state = comp->state;
    st->data = comp->data;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    OdinFMUState *st;
    BEGIN(fmi2SetFMUstate);
    st = as_state(comp, "fmi2SetFMUstate", FMUstate);
    if (st == NULL) return fmi2Error;
    if (st->state == StepComplete || st->state == StepFailed || st->state == StepCanceled ||
        st->state == EventMode || st->state == ContinuousTimeMode) {
        const int cs_state = st->state == StepComplete || st->state == StepFailed || st->state == StepCanceled;
        if (cs_state != (comp->type == fmi2CoSimulation)) {
            odin_log_error(comp, "fmi2SetFMUstate: the FMUstate was taken in state %s, which a %s instance never has",
                      odin_state_name(st->state), comp->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
            return fmi2Error;
        }
    }
    comp->data = st->data;
    comp->state = st->state;
    odin_log_calls(comp, "fmi2SetFMUstate: t = %.17g, state %s", comp->data.time, odin_state_name(comp->state));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    OdinFMUState *st;
    BEGIN(fmi2FreeFMUstate);
    NOT_NULL(fmi2FreeFMUstate, FMUstate);
    if (*FMUstate == NULL) return fmi2OK;
    st = as_state(comp, "fmi2FreeFMUstate", *FMUstate);
    if (st == NULL) return fmi2Error;
    st->magic = 0u;
    comp->callbacks.freeMemory(st);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN(fmi2SerializedFMUstateSize);
    NOT_NULL(fmi2SerializedFMUstateSize, size);
    if (as_state(comp, "fmi2SerializedFMUstateSize", FMUstate) == NULL) return fmi2Error;
    *size = ODIN_SERIAL_SIZE;
    return fmi2OK;
}

static void put_u32(fmi2Byte *out, unsigned int v) { memcpy(out, &v, 4); }
static unsigned int get_u32(const fmi2Byte *in) {
    unsigned int v;
    memcpy(&v, in, 4);
    return v;
}

/* The doubles of a ModelData in serialization order. */
static size_t pack_doubles(const ModelData *d, double *out) {
    size_t n = 0;
    out[n++] = d->time;
    memcpy(out + n, d->x, sizeof(d->x)); n += ODIN_N_STATES;
    memcpy(out + n, d->u, sizeof(d->u)); n += ODIN_N_THRUSTERS;
    memcpy(out + n, d->v_c, sizeof(d->v_c)); n += ODIN_N_CURRENT;
    memcpy(out + n, d->p, sizeof(d->p)); n += ODIN_N_PARAMS;
    out[n++] = d->rk4_step;
    out[n++] = d->start_time;
    out[n++] = d->stop_time;
    return n;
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

/* Layout (native byte order, linux64): "ODINFMU2", u32 version, u32 layout hash of the variable
   names, u32 FSM state, u32 stopTimeDefined, then ODIN_SERIAL_N_DOUBLES doubles. */
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    double values[ODIN_SERIAL_N_DOUBLES];
    OdinFMUState *st;
    BEGIN(fmi2SerializeFMUstate);
    st = as_state(comp, "fmi2SerializeFMUstate", FMUstate);
    if (st == NULL) return fmi2Error;
    NOT_NULL(fmi2SerializeFMUstate, serializedState);
    if (size < ODIN_SERIAL_SIZE) {
        odin_log_error(comp, "fmi2SerializeFMUstate: size = %u bytes is too small, need %u", (unsigned)size,
                  (unsigned)ODIN_SERIAL_SIZE);
        return fmi2Error;
    }
    memcpy(serializedState, ODIN_SERIAL_MAGIC, 8);
    put_u32(serializedState + 8, ODIN_SERIAL_VERSION);
    put_u32(serializedState + 12, odin_layout_hash());
    put_u32(serializedState + 16, (unsigned int)st->state);
    put_u32(serializedState + 20, (unsigned int)st->data.stop_time_defined);
    pack_doubles(&st->data, values);
    memcpy(serializedState + ODIN_SERIAL_HEADER, values, sizeof(values));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    double values[ODIN_SERIAL_N_DOUBLES];
    ModelData d;
    unsigned int saved_state;
    const char *problem = NULL;
    int vr;
    OdinFMUState *st;
    BEGIN(fmi2DeSerializeFMUstate);
    NOT_NULL(fmi2DeSerializeFMUstate, serializedState);
    NOT_NULL(fmi2DeSerializeFMUstate, FMUstate);
    if (size != ODIN_SERIAL_SIZE) {
        odin_log_error(comp, "fmi2DeSerializeFMUstate: size = %u bytes, expected %u", (unsigned)size,
                  (unsigned)ODIN_SERIAL_SIZE);
        return fmi2Error;
    }
    if (memcmp(serializedState, ODIN_SERIAL_MAGIC, 8) != 0 || get_u32(serializedState + 8) != ODIN_SERIAL_VERSION) {
        odin_log_error(comp, "fmi2DeSerializeFMUstate: the bytes are not a serialized ODIN FMU state (version %u)",
                  ODIN_SERIAL_VERSION);
        return fmi2Error;
    }
    if (get_u32(serializedState + 12) != odin_layout_hash()) {
        odin_log_error(comp, "fmi2DeSerializeFMUstate: the state was serialized by an FMU with other variables");
        return fmi2Error;
    }
    saved_state = get_u32(serializedState + 16);
    if (saved_state == 0u || (saved_state & (saved_state - 1u)) != 0u || !(saved_state & MASK_fmi2GetFMUstate)) {
        odin_log_error(comp, "fmi2DeSerializeFMUstate: invalid saved FSM state %u", saved_state);
        return fmi2Error;
    }
    memcpy(values, serializedState + ODIN_SERIAL_HEADER, sizeof(values));
    memset(&d, 0, sizeof(d));
    unpack_doubles(&d, values);
    d.stop_time_defined = get_u32(serializedState + 20) ? 1 : 0;
    vr = odin_check_all(&d, &problem);
    if (vr >= 0) {
        odin_log_error(comp, "fmi2DeSerializeFMUstate: variable \"%s\" (vr=%d) %s", odin_variable_names[vr], vr, problem);
        return fmi2Error;
    }
    st = state_for_writing(comp, "fmi2DeSerializeFMUstate", FMUstate);
    if (st == NULL) return fmi2Error;
    st->state = (ModelState)saved_state;
    st->data = d;
    return fmi2OK;
}
