/* adaptrack's exported controller: a small C interface (written by `adaptrack export`).
 *
 * One handle holds one controller of the package's data file (controller.dat): its model(s),
 * gains, law, estimates and trajectory, and every buffer its step uses. adaptrack_create reads
 * the file and allocates; after it, adaptrack_step / adaptrack_step_desired allocate nothing,
 * take no lock and make no system call (tests/test_deploy_realtime.py), so a 1 kHz real-time
 * thread may call them. No C++ exception crosses this interface: failures are return values.
 *
 * The status word of a step: 0 (ADAPTRACK_OK) or a combination of the flags below. Any bit at
 * or above ADAPTRACK_ERROR means the step was refused: tau_out holds the safe torque (zero, or
 * the last good command when the data file says `safe_torque last`), and the controller's
 * states (estimates) are left as they were. docs/deploy.md.
 */
#ifndef ADAPTRACK_CONTROLLER_H
#define ADAPTRACK_CONTROLLER_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Information flags (the torque is the controller's, possibly shaped). */
#define ADAPTRACK_OK 0
#define ADAPTRACK_FIRST_CALL 0x1       /* first step since create / reset (a driver may command 0) */
#define ADAPTRACK_EFFORT_CLAMPED 0x2   /* a joint's torque was clamped at its URDF effort limit */
#define ADAPTRACK_RATE_LIMITED 0x4     /* a joint's torque change was limited (torque_rate_limit) */
#define ADAPTRACK_FIRST_ZERO 0x8       /* first call commanded zero (first_command_zero) */
/* Errors (the step was refused; tau_out = the safe torque). */
#define ADAPTRACK_ERROR 0x100
#define ADAPTRACK_E_NONFINITE_INPUT 0x100 /* t, q or dq (or the desired state) NaN or infinite */
#define ADAPTRACK_E_OUT_OF_RANGE 0x200    /* q outside the URDF limits + margin, |dq| > factor x limit */
#define ADAPTRACK_E_NONFINITE_TORQUE 0x400 /* the computed torque or estimates are not finite */
#define ADAPTRACK_E_NO_TRAJECTORY 0x800   /* adaptrack_step on an `external` trajectory */
#define ADAPTRACK_E_BAD_ARGUMENT 0x1000   /* a null handle or pointer */

typedef struct adaptrack_controller adaptrack_controller;

/* Read `data_file` and build the controller named `controller` (NULL or "": the package's
 * controller under test). Returns NULL on failure, with a one-line reason in `error`
 * (`error_size` bytes, may be 0). */
adaptrack_controller *adaptrack_create(const char *data_file, const char *controller, char *error,
                                       size_t error_size);

/* Back to the initial estimates; the next step is a first call again. */
void adaptrack_reset(adaptrack_controller *handle);

/* One control sample at time t [s] (the desired motion is the data file's trajectory at t):
 * q [rad], dq [rad/s] (nv each) measured; tau_out (nv) the torque [N m] to hold until the next
 * sample. The estimates advance by one period (explicit Euler), as adaptrack's StepController. */
int adaptrack_step(adaptrack_controller *handle, double t, const double *q, const double *dq, double *tau_out);

/* The same with the desired state given by the driver (q_d, dq_d, ddq_d; nv each). t selects the
 * payload phase of a controller on the true model and is otherwise unused. */
int adaptrack_step_desired(adaptrack_controller *handle, double t, const double *q, const double *dq,
                           const double *q_d, const double *dq_d, const double *ddq_d, double *tau_out);

/* Copy the current estimates into out (capacity values at most); returns how many there are. */
int adaptrack_estimates(const adaptrack_controller *handle, double *out, int capacity);

/* Joints; adapted parameters; the control period [s] the estimates advance by per step. */
int adaptrack_nv(const adaptrack_controller *handle);
int adaptrack_n_estimates(const adaptrack_controller *handle);
double adaptrack_period(const adaptrack_controller *handle);

/* Set the safety options at run time (as the data file's keys): clamp_effort (0/1),
 * torque_rate_limit [N m/s] (0: off), first_command_zero (0/1), safe_last (0: zero, 1: last good). */
void adaptrack_set_safety(adaptrack_controller *handle, int clamp_effort, double torque_rate_limit,
                          int first_command_zero, int safe_last);

/* Free everything create allocated (NULL is allowed). */
void adaptrack_destroy(adaptrack_controller *handle);

#ifdef __cplusplus
}
#endif

#endif /* ADAPTRACK_CONTROLLER_H */
