/*
 * config.h -- the ODIN plant FMU: identifier, sizes and value references.
 *
 * The variable lists below are X-macros: each list is written once and
 * expands into the value-reference enum, the name table used in log
 * messages and the validity checks of the parameters.  The build
 * (odin_cosim/fmu/build.py) parses these lists and refuses to build when
 * they disagree with the Python model (STATE_NAMES, THRUSTER_NAMES,
 * CURRENT_NAMES, PARAMETER_NAMES and the positive / nonnegative flags of
 * VehicleParameters), so the C side, modelDescription.xml and the CasADi
 * parameter vector cannot drift apart.
 *
 * Value references, in this order (modelDescription.xml lists the
 * variables in the same order, so index = vr + 1):
 *   0            time
 *   1  .. 12     the 12 states (outputs)
 *   13 .. 24     their derivatives der(...)
 *   25 .. 32     thrust_1 .. thrust_8 (inputs, N)
 *   33 .. 35     current_x/y/z (inputs, m/s, inertial frame)
 *   36 .. 68     the 33 vehicle parameters, PARAMETER_NAMES order
 *   69           rk4_step (s), the Co-Simulation integration step
 */
#ifndef ODIN_CONFIG_H
#define ODIN_CONFIG_H

#define MODEL_IDENTIFIER ODIN
#define MODEL_IDENTIFIER_STRING "ODIN"

#define ODIN_N_STATES 12
#define ODIN_N_THRUSTERS 8
#define ODIN_N_CURRENT 3
#define ODIN_N_PARAMS 33
#define ODIN_N_EVENT_INDICATORS 0

/* The state x = [eta; nu]: inertial pose and body velocity relative to the water. */
#define ODIN_STATES(X) \
    X(x) X(y) X(z) X(phi) X(theta) X(psi) \
    X(u) X(v) X(w) X(p) X(q) X(r)

#define ODIN_THRUSTERS(X) \
    X(thrust_1) X(thrust_2) X(thrust_3) X(thrust_4) \
    X(thrust_5) X(thrust_6) X(thrust_7) X(thrust_8)

#define ODIN_CURRENTS(X) \
    X(current_x) X(current_y) X(current_z)

/* X(name, check): check is POSITIVE (> 0), NONNEGATIVE (>= 0) or ANY (finite). */
#define ODIN_PARAMETERS(X) \
    X(mass, POSITIVE) \
    X(inertia_x, POSITIVE) \
    X(inertia_y, POSITIVE) \
    X(inertia_z, POSITIVE) \
    X(cg_x, ANY) \
    X(cg_y, ANY) \
    X(cg_z, ANY) \
    X(cb_x, ANY) \
    X(cb_y, ANY) \
    X(cb_z, ANY) \
    X(gravity, NONNEGATIVE) \
    X(buoyancy, NONNEGATIVE) \
    X(added_mass_x, NONNEGATIVE) \
    X(added_mass_y, NONNEGATIVE) \
    X(added_mass_z, NONNEGATIVE) \
    X(added_inertia_x, NONNEGATIVE) \
    X(added_inertia_y, NONNEGATIVE) \
    X(added_inertia_z, NONNEGATIVE) \
    X(damping_linear_x, NONNEGATIVE) \
    X(damping_linear_y, NONNEGATIVE) \
    X(damping_linear_z, NONNEGATIVE) \
    X(damping_linear_roll, NONNEGATIVE) \
    X(damping_linear_pitch, NONNEGATIVE) \
    X(damping_linear_yaw, NONNEGATIVE) \
    X(damping_quadratic_x, NONNEGATIVE) \
    X(damping_quadratic_y, NONNEGATIVE) \
    X(damping_quadratic_z, NONNEGATIVE) \
    X(damping_quadratic_roll, NONNEGATIVE) \
    X(damping_quadratic_pitch, NONNEGATIVE) \
    X(damping_quadratic_yaw, NONNEGATIVE) \
    X(thruster_radius_vertical, POSITIVE) \
    X(thruster_radius_horizontal, POSITIVE) \
    X(thrust_max, POSITIVE)

typedef enum {
    vr_time = 0,
#define ODIN_X(name) vr_##name,
    ODIN_STATES(ODIN_X)
#undef ODIN_X
#define ODIN_X(name) vr_der_##name,
    ODIN_STATES(ODIN_X)
#undef ODIN_X
#define ODIN_X(name) vr_##name,
    ODIN_THRUSTERS(ODIN_X)
    ODIN_CURRENTS(ODIN_X)
#undef ODIN_X
#define ODIN_X(name, check) vr_##name,
    ODIN_PARAMETERS(ODIN_X)
#undef ODIN_X
    vr_rk4_step,
    ODIN_N_VARIABLES
} ValueReference;

/* First value reference of each block. */
#define ODIN_VR_STATES vr_x
#define ODIN_VR_DERIVATIVES vr_der_x
#define ODIN_VR_THRUSTERS vr_thrust_1
#define ODIN_VR_CURRENTS vr_current_x
#define ODIN_VR_PARAMS vr_mass

#endif /* ODIN_CONFIG_H */
