/* ------------------------------------------------------------------------
 * odin-cosim: the plant's stepping loop between two controller updates, in C.
 *
 * Plant.advance (odin_cosim/fmu/plant.py) takes n communication steps of h and
 * reads the state after each: 2 n calls into the FMU.  Made from Python, each
 * call costs a ctypes crossing of about 2.5 us, more than the FMU's own step;
 * this loop makes the same calls, in the same order, with the same arguments,
 * through the FMU's own function pointers, so the numbers are the same.
 *
 * It stops at the first call that does not return OK (a warning included) and
 * says which: the caller checks that status as it checks its own calls (a
 * warning is logged and the caller goes on; an error ends the period).
 *
 *   int odin_plant_advance(int fmi_version, void *do_step, void *get_real,
 *                          void *instance, double *time, double h, int n,
 *                          const unsigned int *vr, int n_vr, double *states,
 *                          int *status, int *failed_call)
 *
 *   fmi_version 2: do_step is fmi2DoStep, get_real fmi2GetReal;
 *               3: fmi3DoStep and fmi3GetFloat64.
 *   *time       the communication point, advanced by h after each step made
 *               (a failed step leaves it where that step began).
 *   states      n rows of n_vr values, row i written after step i.
 *   Returns the steps completed (both calls OK); *status is the status of the
 *   call that stopped the loop (0 when all n were made), *failed_call 1 for
 *   the step, 2 for the read of the states after it.
 * ---------------------------------------------------------------------- */
#include <stdbool.h>
#include <stddef.h>

typedef int (*fmi2_do_step)(void *, double, double, int);
typedef int (*fmi2_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi3_do_step)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*fmi3_get_float64)(void *, const unsigned int *, size_t, double *, size_t);

int odin_plant_advance(int fmi_version, void *do_step, void *get_real, void *instance, double *time, double h,
                       int n, const unsigned int *vr, int n_vr, double *states, int *status, int *failed_call) {
  bool event_needed = false, terminate = false, early_return = false;
  double last_successful = 0.0;
  *status = 0;
  *failed_call = 0;
  for (int i = 0; i < n; i++) {
    int s = fmi_version == 3
                ? ((fmi3_do_step) do_step)(instance, *time, h, true, &event_needed, &terminate, &early_return,
                                           &last_successful)
                : ((fmi2_do_step) do_step)(instance, *time, h, 1);
    if (s != 0) {
      *status = s;
      *failed_call = 1;
      return i;
    }
    *time += h;
    double *row = states + (size_t) i * (size_t) n_vr;
    s = fmi_version == 3 ? ((fmi3_get_float64) get_real)(instance, vr, (size_t) n_vr, row, (size_t) n_vr)
                         : ((fmi2_get_real) get_real)(instance, vr, (size_t) n_vr, row);
    if (s != 0) {
      *status = s;
      *failed_call = 2;
      return i;
    }
  }
  return n;
}
