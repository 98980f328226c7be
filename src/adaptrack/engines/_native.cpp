// adaptrack's native engine: the whole Slotine-Li step loop in C++, calling Pinocchio's C++.
//
// Compiled on first use (or `adaptrack native --build`; adaptrack.engines.native) against the
// installed Pinocchio's headers and libraries, loaded by ctypes. Three groups of C functions:
//
// * the Pinocchio calls of one step (ABA, RNEA, the joint-torque and body regressors, the joint
//   Jacobian) on a Model and Data given by address (adaptrack_model_address / _data_address),
//   with plain double arrays; matrices written row-major (NumPy's C order). The file includes
//   only Pinocchio's Model / Data headers: the algorithms are declared (adaptrack/
//   pinocchio_calls.hpp) and linked from the explicit template instantiations of
//   libpinocchio_default (the ones the Python bindings use), so the results equal the Python
//   calls' to the last bit and the build costs seconds, not a minute (tests/test_native.py);
// * the step loops: the continuous RK4 loop (adaptrack_rk4_loop), the
//   sampled ZOH loop (adaptrack_sampled_loop), the 1-DOF closed form (adaptrack_scalar_loop).
//   They read and write the workspace of adaptrack.engines.compiled (one double array; header slots and
//   field offsets of adaptrack.engines.compiled_layout, checked at load through adaptrack_layout); the
//   controller's part of a stage or sample is adaptrack/controller.hpp, the same source as the
//   exported controller library's step (adaptrack.deploy), on a typed view of the workspace
//   (Slots); the arithmetic is the NumPy reference's (adaptrack.engines.reference) in plain loops,
//   compiled with -ffp-contract=off and no fast-math, so that a run is the same to the last bit
//   on every build and equals the reference engine's to rounding (tests/engines/test_native.py);
// * the general loop (adaptrack_general_loop; adaptrack/laws.hpp and
//   adaptrack/general_loop.hpp): the gradient, physically consistent and composite laws, the
//   robust modifications, saturation awareness and the realistic plant, continuous and sampled,
//   on the workspace and the law workspace of adaptrack.engines.compiled_laws (layout checked at load
//   through adaptrack_law_layout); equal to the reference engine's runs to rounding
//   (tests/engines/test_native_laws.py);
// * adaptrack_sample (with adaptrack_sampler_new / _free): one control sample of the plain loops'
//   controllers for a loop outside (the MuJoCo plant's stepped loop, adaptrack.engines.native_step);
// * adaptrack_stepped_loop: the MuJoCo plant's stepped loop with that sample and mj_step called
//   from C++ (no Python per step);
// * adaptrack_floor_loop: the Pinocchio calls of a step alone, for benchmarks/bench.py's floor.
// * adaptrack_frame_positions: one frame's world position at each row of q (forward kinematics),
//   for the Cartesian figure (adaptrack.outputs.plots), the same calls as Python's, without Python per row.

#include <Python.h>

#include <boost/python/object/find_instance.hpp>
#include <boost/python/type_id.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <vector>

// Only the Model / Data / joint headers and declarations of the algorithms: their compiled
// instantiations come from libpinocchio_default (adaptrack/pinocchio_calls.hpp).
#include "adaptrack/controller.hpp"
#include "adaptrack/laws.hpp"  // the general loop's laws (its loop: adaptrack/general_loop.hpp, below)

namespace {

using adaptrack::Slots;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Vector = Eigen::VectorXd;
using i64 = std::int64_t;
namespace pin = adaptrack::pin;
using adaptrack::PLAN_BASIS;
using adaptrack::PLAN_BODY;
using adaptrack::PLAN_COLUMNS;
using adaptrack::PLAN_KNOWN;

// Per-thread argument vectors of the single calls below (the loops own theirs).
pin::Arguments &arguments(const Model &model) {
  thread_local pin::Arguments args;
  args.size(model);
  return args;
}

// The C++ object of type T held by a Boost.Python instance (nullptr if it holds none).
template <typename T>
void *address(PyObject *object) {
  return boost::python::objects::find_instance_impl(object, boost::python::type_id<T>());
}

// -- the Pinocchio calls ------------------------------------------------------------------------

void call_aba(const Model &m, Data &d, const double *q, const double *v, const double *tau, double *ddq) {
  pin::aba(m, d, q, v, tau, ddq);
}

void call_rnea(const Model &m, Data &d, const double *q, const double *v, const double *a, double *tau) {
  pin::rnea(m, d, q, v, a, tau);
}

void call_regressor(const Model &m, Data &d, const double *q, const double *v, const double *a, double *out) {
  pin::regressor(m, d, arguments(m), q, v, a, out);
}

void call_body_regressor(const Model &m, Data &d, i64 joint, double *out) { pin::body_regressor(m, d, joint, out); }

void call_joint_jacobian(const Model &m, Data &d, const double *q, i64 joint, double *out) {
  pin::joint_jacobian(m, d, arguments(m), q, joint, out);
}

// -- the workspace layout (adaptrack.engines.compiled_layout; checked at load) ---------------------------

enum Header : int {
  H_NV, H_P, H_F, H_NIN, H_PLAN, H_GAMMA_FULL, H_COUL_EPS, H_ARMATURE, H_PLANT_EPS, H_DT,
  H_PERIOD, H_SATURATION, H_BOUND,
};
enum Field : int {
  O_X = 13, O_XS, O_K, O_E, O_DE, O_DQ, O_S, O_DQR, O_DDQR, O_V1, O_V2, O_TAU, O_TAU0, O_EFF,
  O_LAM, O_KD, O_GAM, O_KNOWN, O_SEL, O_BPL, O_FCPL, O_TH, O_G, O_JS, O_BKN, O_AS,
  O_MQ, O_MDQ, O_TAPP, O_PEND, O_RATE, O_LIM, HEADER,
};

// A header slot as the integer it holds (Python's int() of the float).
inline i64 at(const double *ws, int slot) { return static_cast<i64>(ws[slot]); }

// The controller's numbers in the workspace, as the typed view the shared kernels take.
Slots slots_of(double *ws) {
  Slots w;
  w.nv = at(ws, H_NV), w.p = at(ws, H_P), w.f = at(ws, H_F), w.nin = at(ws, H_NIN), w.plan = at(ws, H_PLAN);
  w.gamma_full = at(ws, H_GAMMA_FULL) != 0;
  w.coul_eps = ws[H_COUL_EPS];
  w.armature = at(ws, H_ARMATURE) != 0;
  w.law = adaptrack::LAW_GRADIENT;
  w.lam = ws + at(ws, O_LAM), w.kd = ws + at(ws, O_KD), w.gam = ws + at(ws, O_GAM);
  w.known = ws + at(ws, O_KNOWN), w.sel = ws + at(ws, O_SEL), w.bkn = ws + at(ws, O_BKN);
  w.e = ws + at(ws, O_E), w.de = ws + at(ws, O_DE), w.dq = ws + at(ws, O_DQ), w.s = ws + at(ws, O_S);
  w.dqr = ws + at(ws, O_DQR), w.ddqr = ws + at(ws, O_DDQR), w.v1 = ws + at(ws, O_V1), w.v2 = ws + at(ws, O_V2);
  w.th = ws + at(ws, O_TH), w.g = ws + at(ws, O_G), w.js = ws + at(ws, O_JS), w.as = ws + at(ws, O_AS);
  return w;
}

// ABA's torque input: tau - B dq - f_c tanh(dq / eps_p) (the plant's friction).
void plant_effort(double *ws, const double *dq, const double *tau) {
  const i64 n = at(ws, H_NV);
  const i64 eff = at(ws, O_EFF), bpl = at(ws, O_BPL), fcpl = at(ws, O_FCPL);
  const double eps = ws[H_PLANT_EPS];
  for (i64 i = 0; i < n; ++i) {
    double friction = ws[bpl + i] * dq[i];
    if (eps > 0.0) friction += ws[fcpl + i] * std::tanh(dq[i] / eps);
    ws[eff + i] = tau[i] - friction;
  }
}

// The desired motion: rows of [q_d, dq_d, ddq_d] (grid point k at row 2k, midpoints between).
struct Table {
  const double *data;
  i64 cols;
  const double *row(i64 r) const { return data + r * cols; }
};

// The logs: states (rows x cols), torques and commands (rows x nv), row-major.
struct Logs {
  double *states;
  i64 rows, cols;
  double *torques, *commands;
};

// Stage state x + c dt k_{stage-1} (storing the previous stage's ABA result), then errors.
void rk4_pre(double *ws, const Table &table, const double *ddq, i64 k, int stage) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p;
  const i64 x = at(ws, O_X), xs = at(ws, O_XS);
  i64 row;
  if (stage == 0) {
    for (i64 i = 0; i < m; ++i) ws[xs + i] = ws[x + i];
    row = 2 * k;
  } else {
    const i64 prev = at(ws, O_K) + (stage - 1) * m;
    for (i64 i = 0; i < n; ++i) ws[prev + n + i] = ddq[i];
    const double h = stage == 3 ? ws[H_DT] : 0.5 * ws[H_DT];
    for (i64 i = 0; i < m; ++i) ws[xs + i] = ws[x + i] + ws[prev + i] * h;
    row = stage < 3 ? 2 * k + 1 : 2 * k + 2;
  }
  const double *r = table.row(row);
  adaptrack::reference(slots_of(ws), ws + xs, ws + xs + n, r, r + n, r + 2 * n);
}

void post(double *ws, int stage) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p;
  const i64 xs = at(ws, O_XS), kc = at(ws, O_K) + stage * m, tau = at(ws, O_TAU);
  for (i64 i = 0; i < n; ++i) ws[kc + i] = ws[xs + n + i];
  if (stage == 0) {
    const i64 t0 = at(ws, O_TAU0);
    for (i64 i = 0; i < n; ++i) ws[t0 + i] = ws[tau + i];
  }
  plant_effort(ws, ws + xs + n, ws + tau);
}

// Close step k-1 and open step k (stage 0); false if x_k or tau_{k-1} is not finite.
bool rk4_step(double *ws, const Table &table, const double *ddq, const Logs &logs, i64 k) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p;
  const i64 x = at(ws, O_X), k1 = at(ws, O_K);
  bool finite = true;
  if (k > 0) {
    const i64 k2 = k1 + m, k3 = k1 + 2 * m, k4 = k1 + 3 * m;
    for (i64 i = 0; i < n; ++i) ws[k4 + n + i] = ddq[i];
    const double sixth = ws[H_DT] / 6.0;
    for (i64 i = 0; i < m; ++i) {
      double acc = ws[k1 + i] + ws[k2 + i] * 2.0;
      acc += ws[k3 + i] * 2.0;
      acc += ws[k4 + i];
      acc *= sixth;
      const double value = ws[x + i] + acc;
      ws[x + i] = value;
      logs.states[k * logs.cols + i] = value;
      finite = finite && std::isfinite(value);
    }
    const i64 t0 = at(ws, O_TAU0);
    for (i64 i = 0; i < n; ++i) {
      logs.torques[(k - 1) * n + i] = ws[t0 + i];
      finite = finite && std::isfinite(ws[t0 + i]);
    }
  }
  if (finite && k < logs.rows - 1) rk4_pre(ws, table, ddq, k, 0);
  return finite;
}

// Plant-only RK4 stage under the held torque: stage state, dq slope and ABA's input.
void plant_pre(double *ws, const double *ddq, int stage) {
  const i64 n = at(ws, H_NV);
  const i64 m = 2 * n + at(ws, H_P);
  const i64 x = at(ws, O_X), xs = at(ws, O_XS), k0 = at(ws, O_K);
  if (stage == 0) {
    for (i64 i = 0; i < 2 * n; ++i) ws[xs + i] = ws[x + i];
  } else {
    const i64 prev = k0 + (stage - 1) * m;
    for (i64 i = 0; i < n; ++i) ws[prev + n + i] = ddq[i];
    const double h = stage == 3 ? ws[H_DT] : 0.5 * ws[H_DT];
    for (i64 i = 0; i < 2 * n; ++i) ws[xs + i] = ws[x + i] + ws[prev + i] * h;
  }
  const i64 kc = k0 + stage * m;
  for (i64 i = 0; i < n; ++i) ws[kc + i] = ws[xs + n + i];
  const i64 tapp = at(ws, O_TAPP);
  plant_effort(ws, ws + xs + n, ws + tapp);
}

// The noise per control sample ((samples x nv) row-major each, or nullptr when absent).
struct Noise {
  const double *q, *dq, *tau;
};

// Close step k-1 (plant RK4; the pending estimates at a sample boundary; logs; bound check),
// then open step k: measure and form the errors at a control instant, else plant stage 0.
bool sampled_step(double *ws, const Table &table, const double *ddq, const Logs &logs, const Noise &noise, i64 k,
                  bool control) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p;
  const i64 x = at(ws, O_X), k1 = at(ws, O_K);
  const double bound = ws[H_BOUND];
  bool ok = true;
  if (k > 0) {
    const i64 k2 = k1 + m, k3 = k1 + 2 * m, k4 = k1 + 3 * m;
    for (i64 i = 0; i < n; ++i) ws[k4 + n + i] = ddq[i];
    const double sixth = ws[H_DT] / 6.0;
    for (i64 i = 0; i < 2 * n; ++i) {
      double acc = ws[k1 + i] + ws[k2 + i] * 2.0;
      acc += ws[k3 + i] * 2.0;
      acc += ws[k4 + i];
      acc *= sixth;
      ws[x + i] = ws[x + i] + acc;
    }
    if (control) {  // k is a sample instant: the estimates computed at the last one take effect
      const i64 pend = at(ws, O_PEND);
      for (i64 a = 0; a < p; ++a) ws[x + 2 * n + a] = ws[pend + a];
    }
    for (i64 i = 0; i < m; ++i) {
      logs.states[k * logs.cols + i] = ws[x + i];
      ok = ok && std::fabs(ws[x + i]) <= bound;
    }
    const i64 tapp = at(ws, O_TAPP), tcmd = at(ws, O_TAU);
    for (i64 i = 0; i < n; ++i) {
      logs.torques[(k - 1) * n + i] = ws[tapp + i];
      logs.commands[(k - 1) * n + i] = ws[tcmd + i];
      ok = ok && std::fabs(ws[tcmd + i]) <= bound;
    }
  }
  if (!ok || k >= logs.rows - 1) return ok;
  if (control) {
    const i64 i = k / static_cast<i64>(std::nearbyint(ws[H_PERIOD] / ws[H_DT]));
    const i64 mq = at(ws, O_MQ), mdq = at(ws, O_MDQ);
    for (i64 j = 0; j < n; ++j) {
      ws[mq + j] = ws[x + j] + (noise.q != nullptr ? noise.q[i * n + j] : 0.0);
      ws[mdq + j] = ws[x + n + j] + (noise.dq != nullptr ? noise.dq[i * n + j] : 0.0);
    }
  } else {
    plant_pre(ws, ddq, 0);
  }
  return ok;
}

// After the controller terms: the pending Euler update, the applied torque, plant stage 0.
void sampled_close(double *ws, const Noise &noise, i64 i) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 x = at(ws, O_X), pend = at(ws, O_PEND), rate = at(ws, O_RATE);
  const double period = ws[H_PERIOD];
  adaptrack::euler_update(p, ws + x + 2 * n, ws + rate, period, ws + pend);
  const i64 tcmd = at(ws, O_TAU), tapp = at(ws, O_TAPP), lim = at(ws, O_LIM);
  const i64 saturate = at(ws, H_SATURATION);
  for (i64 j = 0; j < n; ++j) {
    double value = ws[tcmd + j];
    if (noise.tau != nullptr) value = value * noise.tau[i * n + j];
    if (saturate) {
      if (value > ws[lim + j])
        value = ws[lim + j];
      else if (value < -ws[lim + j])
        value = -ws[lim + j];
    }
    ws[tapp + j] = value;
  }
  plant_pre(ws, ws + tapp, 0);  // (ddq is not read at stage 0)
}

// -- the Pinocchio plans of a controller stage ---------------------------------------------------

// The controller's plan (adaptrack/controller.hpp) and the plant's models of one run.
struct Run {
  adaptrack::Plan plan;       // on the controller's model (the body plan: the model carrying the known inertias)
  const void *const *plants;  // (phases x 2) model, data per payload phase
  const i64 *switches;        // the first step of each phase (switches[0] = 0)
  i64 phases;

  Run(const void *const *robot, const void *const *plants_, const i64 *switches_, i64 phases_, i64 plan_,
      i64 joint_)
      : plan(static_cast<const Model *>(robot[0]), static_cast<Data *>(const_cast<void *>(robot[1])), plan_, joint_),
        plants(plants_), switches(switches_), phases(phases_) {}

  i64 phase_at(i64 k, i64 phase) const {
    while (phase + 1 < phases && k >= switches[phase + 1]) ++phase;
    return phase;
  }

  const Model &plant_model(i64 phase) const { return *static_cast<const Model *>(plants[2 * phase]); }
  Data &plant_data(i64 phase) const { return *static_cast<Data *>(const_cast<void *>(plants[2 * phase + 1])); }
};

// The general loop (modified laws, realistic plant): adaptrack/general_loop.hpp, on the helpers above.
#include "adaptrack/general_loop.hpp"

}  // namespace

extern "C" {

// The C++ Model behind a pinocchio.Model (nullptr if it is not one). Call with the GIL held.
void *adaptrack_model_address(PyObject *object) { return address<Model>(object); }

// The C++ Data behind a pinocchio.Data (nullptr if it is not one). Call with the GIL held.
void *adaptrack_data_address(PyObject *object) { return address<Data>(object); }

// nq, nv, njoints as this build sees the Model: a layout check against the Python values.
void adaptrack_model_sizes(const void *model, i64 *out) {
  const Model &m = *static_cast<const Model *>(model);
  out[0] = m.nq;
  out[1] = m.nv;
  out[2] = m.njoints;
}

// The workspace layout this build reads, checked against adaptrack.engines.compiled_layout at load:
// the 13 header slots H_NV .. H_BOUND, the 32 field slots O_X .. O_LIM, HEADER, and the plan
// codes PLAN_BODY .. PLAN_KNOWN (50 values, in that order). Returns how many it wrote.
i64 adaptrack_layout(i64 *out) {
  const int slots[] = {
      H_NV, H_P, H_F, H_NIN, H_PLAN, H_GAMMA_FULL, H_COUL_EPS, H_ARMATURE, H_PLANT_EPS, H_DT, H_PERIOD,
      H_SATURATION, H_BOUND, O_X, O_XS, O_K, O_E, O_DE, O_DQ, O_S, O_DQR, O_DDQR, O_V1, O_V2, O_TAU, O_TAU0,
      O_EFF, O_LAM, O_KD, O_GAM, O_KNOWN, O_SEL, O_BPL, O_FCPL, O_TH, O_G, O_JS, O_BKN, O_AS, O_MQ, O_MDQ,
      O_TAPP, O_PEND, O_RATE, O_LIM, HEADER, PLAN_BODY, PLAN_COLUMNS, PLAN_BASIS, PLAN_KNOWN,
  };
  const i64 count = sizeof(slots) / sizeof(slots[0]);
  for (i64 i = 0; i < count; ++i) out[i] = slots[i];
  return count;
}

// The law workspace layout this build reads, checked against adaptrack.engines.compiled_layout at load:
// the 15 header slots L_LAW .. L_CSEL, the 36 field slots Q_YP .. Q_GRAV, LAW_HEADER, and the law
// codes LAW_GRADIENT .. LAW_COMPOSITE (55 values, in that order). Returns how many it wrote.
i64 adaptrack_law_layout(i64 *out) {
  const int slots[] = {
      L_LAW, L_GAMMA_FULL, L_SIGMA, L_DEADZONE, L_BOUNDS, L_SAT_AWARE, L_NB, L_NVISC, L_VGAMMA, L_VLOG, L_NI, L_LF,
      L_FORGET, L_KBOUND, L_CSEL, Q_YP, Q_TK, Q_SL, Q_G, Q_T1, Q_T2, Q_GAMMA, Q_CENTER, Q_LOWER, Q_UPPER, Q_SATLIM,
      Q_TCMD0, Q_TAPP0, Q_BIDX, Q_BGAM, Q_VIDX, Q_EB, Q_PINV, Q_M, Q_YF, Q_BAUG, Q_YPM, Q_YBM, Q_YPA, Q_YBA, Q_W,
      Q_EPS, Q_R, Q_PSYM, Q_PW, Q_CSEL, Q_TLAW, Q_PEND, Q_RATE, Q_SUP, Q_GRAV, LAW_HEADER,
      adaptrack::GLAW_GRADIENT, adaptrack::GLAW_PHYSICAL, adaptrack::GLAW_COMPOSITE,
  };
  const i64 count = sizeof(slots) / sizeof(slots[0]);
  for (i64 i = 0; i < count; ++i) out[i] = slots[i];
  return count;
}

// The general loop (adaptrack/general_loop.hpp), steps start .. stop - 1 as adaptrack_rk4_loop
// (continuous, `control_steps` 0; noise rows per step) or adaptrack_sampled_loop (sampled,
// `control_steps` > 0; noise rows per control sample), on the workspace `ws` and the law
// workspace `lw` of adaptrack.engines.compiled_laws.GeneralLoop. `momentum`: the composite law's
// [model, data] (its own Data), else null. Logs: states (rows x cols), the applied torques and
// the commanded ones (rows x nv). Returns -1, or k - 1 for the first step k whose closing was not
// finite or left the bound.
i64 adaptrack_general_loop(double *ws, double *lw, const double *table, i64 table_cols, double *states, i64 rows,
                           i64 cols, double *torques, double *commands, const double *noise_q,
                           const double *noise_dq, const double *noise_tau, const void *const *robot,
                           const void *const *plants, const i64 *switches, i64 phases, i64 joint,
                           const void *const *momentum, i64 control_steps, double *ddq, i64 start, i64 stop) {
  Run run(robot, plants, switches, phases, at(ws, H_PLAN), joint);
  Momentum kinematics(momentum);
  const Table tab{table, table_cols};
  const Logs logs{states, rows, cols, torques, commands};
  const Noise noise{noise_q, noise_dq, noise_tau};
  if (control_steps > 0)
    return general_sampled(ws, lw, tab, logs, noise, run, kinematics, control_steps, ddq, start, stop);
  return general_rk4(ws, lw, tab, logs, noise, run, kinematics, ddq, start, stop);
}

// ddq = ABA(q, v, tau).
void adaptrack_aba(const void *model, void *data, const double *q, const double *v, const double *tau,
                   double *ddq) {
  call_aba(*static_cast<const Model *>(model), *static_cast<Data *>(data), q, v, tau, ddq);
}

// tau = RNEA(q, v, a); leaves the kinematics of (q, v, a) in data for the body regressor.
void adaptrack_rnea(const void *model, void *data, const double *q, const double *v, const double *a,
                    double *tau) {
  call_rnea(*static_cast<const Model *>(model), *static_cast<Data *>(data), q, v, a, tau);
}

// The joint-torque regressor Y(q, v, a), nv x 10 (njoints - 1), row-major.
void adaptrack_regressor(const void *model, void *data, const double *q, const double *v, const double *a,
                         double *out) {
  call_regressor(*static_cast<const Model *>(model), *static_cast<Data *>(data), q, v, a, out);
}

// The 6 x 10 body regressor of joint `joint` from the last RNEA's kinematics, row-major.
void adaptrack_body_regressor(const void *model, void *data, i64 joint, double *out) {
  call_body_regressor(*static_cast<const Model *>(model), *static_cast<Data *>(data), joint, out);
}

// The 6 x nv Jacobian of joint `joint` in its local frame at q, row-major.
void adaptrack_joint_jacobian(const void *model, void *data, const double *q, i64 joint, double *out) {
  call_joint_jacobian(*static_cast<const Model *>(model), *static_cast<Data *>(data), q, joint, out);
}

// Continuous RK4 (the ideal loop), steps start .. stop - 1 (stop <= rows; step rows - 1 only
// closes the last step). Per stage: the plan's calls on `robot` ([model, data]), the terms, ABA
// on the plant of the phase (`plants`, phases x [model, data], entered at the steps
// `switches`). `ddq` (nv): the last ABA result, kept across calls. Returns -1, or k - 1 for the
// first step k whose closing was not finite.
i64 adaptrack_rk4_loop(double *ws, const double *table, i64 table_cols, double *states, i64 rows, i64 cols,
                       double *torques, const void *const *robot, const void *const *plants, const i64 *switches,
                       i64 phases, i64 joint, double *ddq, i64 start, i64 stop) {
  Run run(robot, plants, switches, phases, at(ws, H_PLAN), joint);
  const Slots w = slots_of(ws);
  const Table tab{table, table_cols};
  const Logs logs{states, rows, cols, torques, nullptr};
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p;
  double *xs = ws + at(ws, O_XS);
  const double *q = xs, *dq = xs + n;
  const double *v1 = ws + at(ws, O_V1), *v2 = ws + at(ws, O_V2), *a = ws + at(ws, O_DDQR);
  const double *effort = ws + at(ws, O_EFF);
  double *tau = ws + at(ws, O_TAU);
  i64 phase = run.phase_at(start, 0);
  for (i64 k = start; k < stop; ++k) {
    phase = run.phase_at(k, phase);
    if (!rk4_step(ws, tab, ddq, logs, k)) return k - 1;
    if (k == rows - 1) break;
    const Model &pm = run.plant_model(phase);
    Data &pd = run.plant_data(phase);
    for (int stage = 0; stage < 4; ++stage) {
      if (stage > 0) rk4_pre(ws, tab, ddq, k, stage);
      run.plan.calls(q, v1, v2, a);
      const i64 kc = at(ws, O_K) + stage * m;
      run.plan.terms(w, xs + 2 * n, tau, ws + kc + 2 * n);
      post(ws, stage);
      call_aba(pm, pd, q, dq, effort, ddq);
    }
  }
  return -1;
}

// Sampled control (ZOH, Euler adaptation), plant on RK4: steps start .. stop - 1 as
// adaptrack_rk4_loop; control every `control_steps` steps on the measured state; `noise_q`,
// `noise_dq`, `noise_tau` (samples x nv) or null. Returns -1, or k - 1 for the first step k whose
// closing left the bound.
i64 adaptrack_sampled_loop(double *ws, const double *table, i64 table_cols, double *states, i64 rows, i64 cols,
                           double *torques, double *commands, const double *noise_q, const double *noise_dq,
                           const double *noise_tau, const void *const *robot, const void *const *plants,
                           const i64 *switches, i64 phases, i64 joint, i64 control_steps, double *ddq, i64 start,
                           i64 stop) {
  Run run(robot, plants, switches, phases, at(ws, H_PLAN), joint);
  const Slots w = slots_of(ws);
  const Table tab{table, table_cols};
  const Logs logs{states, rows, cols, torques, commands};
  const Noise noise{noise_q, noise_dq, noise_tau};
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  double *xs = ws + at(ws, O_XS);
  const double *q = xs, *dq = xs + n;
  const double *mq = ws + at(ws, O_MQ), *mdq = ws + at(ws, O_MDQ);
  const double *effort = ws + at(ws, O_EFF);
  double *x = ws + at(ws, O_X);
  double *tau = ws + at(ws, O_TAU), *rate = ws + at(ws, O_RATE);
  i64 phase = run.phase_at(start, 0);
  for (i64 k = start; k < stop; ++k) {
    phase = run.phase_at(k, phase);
    const bool sample = k % control_steps == 0;
    if (!sampled_step(ws, tab, ddq, logs, noise, k, sample)) return k - 1;
    if (k == rows - 1) break;
    if (sample) {  // the controller's sample (adaptrack/controller.hpp), then the applied torque
      const double *r = tab.row(2 * k);
      adaptrack::slotine_li_sample(w, run.plan, mq, mdq, r, r + n, r + 2 * n, x + 2 * n, tau, rate);
      sampled_close(ws, noise, k / control_steps);
    }
    const Model &pm = run.plant_model(phase);
    Data &pd = run.plant_data(phase);
    call_aba(pm, pd, q, dq, effort, ddq);
    plant_pre(ws, ddq, 1);
    call_aba(pm, pd, q, dq, effort, ddq);
    plant_pre(ws, ddq, 2);
    call_aba(pm, pd, q, dq, effort, ddq);
    plant_pre(ws, ddq, 3);
    call_aba(pm, pd, q, dq, effort, ddq);
  }
  (void)p;
  return -1;
}

// The 1-DOF closed form (adaptrack.engines.scalar): steps start .. stop - 1; returns the first non-finite step, or -1. `rows` (5 x p)
// and `known` (5): the regressor row and the known torque as ddq_r A + cos q U + sin q W + dq B
// + C0; `plants` (phases x 5): 1/M, b, g_c, g_s, g_0; `gains`: [lambda, k_D, -gamma_1..p, dt];
// `desired` (6 x n): q_d, dq_d, ddq_d at the grid points, then at the midpoints; `x` (2 + p)
// the state at `start`, advanced in place; `states` (n x (2 + p)), `taus` (n).
i64 adaptrack_scalar_loop(double *x, const double *rows, i64 p, const double *known, const double *plants,
                          const i64 *switches, i64 phases, const double *gains, const double *desired, i64 n,
                          double *states, double *taus, i64 start, i64 stop) {
  const double dt = gains[p + 2];
  const double half = 0.5 * dt, sixth = dt / 6.0;
  const double lam = gains[0], kd = gains[1];
  const i64 w = 2 + p;
  std::vector<double> ks(4 * w), xs(w);
  i64 phase = 0;
  while (phase + 1 < phases && start >= switches[phase + 1]) ++phase;
  for (i64 k = start; k < stop; ++k) {
    while (phase + 1 < phases && k >= switches[phase + 1]) ++phase;
    const double *pl = plants + 5 * phase;
    const double inv_m = pl[0], damping = pl[1], gc = pl[2], gs = pl[3], g0 = pl[4];
    for (int stage = 0; stage < 4; ++stage) {
      i64 col, grid;
      if (stage == 0) {
        for (i64 i = 0; i < w; ++i) xs[i] = x[i];
        col = k, grid = 0;
      } else {
        const double h = stage == 3 ? dt : half;
        for (i64 i = 0; i < w; ++i) xs[i] = x[i] + h * ks[(stage - 1) * w + i];
        if (stage < 3)
          col = k, grid = 3;
        else
          col = k + 1, grid = 0;
      }
      const double q = xs[0], dq = xs[1];
      const double e = q - desired[grid * n + col], de = dq - desired[(grid + 1) * n + col];
      const double s = de + lam * e;
      const double ddq_r = desired[(grid + 2) * n + col] - lam * de;
      const double c = std::cos(q), sn = std::sin(q);
      double tau = ddq_r * known[0] + c * known[1] + sn * known[2] + dq * known[3] + known[4];
      double adaptive = 0.0;
      for (i64 i = 0; i < p; ++i) {
        const double y =
            ddq_r * rows[0 * p + i] + c * rows[1 * p + i] + sn * rows[2 * p + i] + dq * rows[3 * p + i] + rows[4 * p + i];
        adaptive += y * xs[2 + i];
        ks[stage * w + 2 + i] = gains[2 + i] * (y * s);
      }
      tau += adaptive;
      tau -= kd * s;
      ks[stage * w + 0] = dq;
      ks[stage * w + 1] = (tau - damping * dq - (gc * c + gs * sn + g0)) * inv_m;
      if (stage == 0) taus[k] = tau;
    }
    bool finite = std::isfinite(taus[k]);
    for (i64 i = 0; i < w; ++i) {
      x[i] = x[i] + sixth * (ks[0 * w + i] + 2.0 * ks[1 * w + i] + 2.0 * ks[2 * w + i] + ks[3 * w + i]);
      states[(k + 1) * w + i] = x[i];
      finite = finite && std::isfinite(x[i]);
    }
    if (!finite) return k;
  }
  return -1;
}

// The floor of a step (benchmarks/bench.py): for each of `count` rows of (q, v, a), the
// controller's plan `controller_stages` times on `robot` ([model, data]; `plan` PLAN_*,
// `joint` for the body plan) and ABA `stages` times on `plant` ([model, data]).
void adaptrack_floor_loop(const void *const *robot, const void *const *plant, i64 plan, i64 joint, const double *q,
                          const double *v, const double *a, i64 count, i64 controller_stages, i64 stages) {
  const i64 switches[1] = {0};
  Run run(robot, plant, switches, 1, plan, joint);
  const Model &pm = run.plant_model(0);
  Data &pd = run.plant_data(0);
  std::vector<double> out(pm.nv);
  const i64 nq = pm.nq, nv = pm.nv;
  for (i64 k = 0; k < count; ++k) {
    const double *qk = q + k * nq, *vk = v + k * nv, *ak = a + k * nv;
    for (i64 c = 0; c < controller_stages; ++c) run.plan.calls(qk, vk, ak, ak);
    for (i64 s = 0; s < stages; ++s) call_aba(pm, pd, qk, vk, ak, out.data());
  }
}

// -- one control sample for a loop outside: the stepped plants' (adaptrack.engines.native_step) --

// The controller's Pinocchio plan of adaptrack_sample on `robot` ([model, data]; the body plan:
// the model of the known inertias), its scratch sized here once. Free with adaptrack_sampler_free.
void *adaptrack_sampler_new(const void *const *robot, i64 plan, i64 joint) {
  return new adaptrack::Plan(static_cast<const Model *>(robot[0]), static_cast<Data *>(const_cast<void *>(robot[1])),
                             plan, joint);
}

void adaptrack_sampler_free(void *sampler) { delete static_cast<adaptrack::Plan *>(sampler); }

// One control sample of the plain loops' controllers (adaptrack/controller.hpp), the step API's
// semantics (adaptrack.control.step.StepController, Euler): tau from the measured q, dq, the
// desired row [q_d, dq_d, ddq_d] (3 nv) and the estimates `phi` (p), then phi advanced in place
// by explicit Euler over `period`. Returns 0; or 1 (q or dq not finite), 2 (tau not finite),
// 3 (the new estimates not finite), and then `phi` is left as it was (tau is written for 2, 3).
i64 adaptrack_sample(double *ws, void *sampler, const double *q, const double *dq, const double *desired,
                     double period, double *phi, double *tau) {
  adaptrack::Plan &plan = *static_cast<adaptrack::Plan *>(sampler);
  const Slots w = slots_of(ws);
  const i64 n = w.nv, p = w.p;
  for (i64 i = 0; i < n; ++i)
    if (!std::isfinite(q[i]) || !std::isfinite(dq[i])) return 1;
  double *rate = ws + at(ws, O_RATE), *pend = ws + at(ws, O_PEND);
  adaptrack::slotine_li_sample(w, plan, q, dq, desired, desired + n, desired + 2 * n, phi, tau, rate);
  for (i64 i = 0; i < n; ++i)
    if (!std::isfinite(tau[i])) return 2;
  if (p == 0) return 0;
  adaptrack::euler_update(p, phi, rate, period, pend);
  for (i64 a = 0; a < p; ++a)
    if (!std::isfinite(pend[a])) return 3;
  for (i64 a = 0; a < p; ++a) phi[a] = pend[a];
  return 0;
}

// The stepped loop of a plant that steps itself through a C function (the MuJoCo plant's mj_step):
// adaptrack.engines.stepped.stepped_loop's arithmetic, steps start .. stop - 1 of one payload
// phase, with no Python per step. `io` (10 addresses): mj_step (void (*)(const void *, void *)),
// its model, its data, the data's qpos, qvel and ctrl arrays, the int64 indices of the arm's
// joints in qpos, in qvel and of its motors in ctrl (nv each), the applied-torque limits (nv,
// inf: none). Per step k: at a control instant (k % control_steps == 0, sample i) the measured
// state (the logged row k plus the noise rows i, or null), adaptrack_sample on desired row
// (k - first) / control_steps of `table` (3 nv per row), the command times the torque noise
// into ctrl, the applied torque clipped at the limits, the command's bound check; the logs of
// step k; then `substeps` plant steps, the estimates made visible in `held` at the next sample
// boundary, row k + 1 of `states` (cols = 2 nv + p) and its bound check. `tau_cmd`, `tau_app`,
// `held` carry across calls; `timing` (4): calls, first, total and worst time of the samples [s].
// Returns -1 (done, or the last step rows - 1 logged), k (the command or the state after step k
// left the bound), or -2 - code for a sample's error code (adaptrack_sample), its step in *failed.
i64 adaptrack_stepped_loop(double *ws, void *sampler, const void *const *io, const double *table, i64 first,
                           double *states, i64 rows, i64 cols, double *torques, double *commands,
                           const double *noise_q, const double *noise_dq, const double *noise_tau,
                           i64 control_steps, i64 substeps, double period, double bound, double *phi, double *held,
                           double *tau_cmd, double *tau_app, double *timing, i64 start, i64 stop, i64 *failed) {
  using MjStep = void (*)(const void *, void *);
  const MjStep mj_step = reinterpret_cast<MjStep>(const_cast<void *>(io[0]));
  const void *mj_model = io[1];
  void *mj_data = const_cast<void *>(io[2]);
  const double *qpos = static_cast<const double *>(io[3]), *qvel = static_cast<const double *>(io[4]);
  double *ctrl = static_cast<double *>(const_cast<void *>(io[5]));
  const i64 *qidx = static_cast<const i64 *>(io[6]), *didx = static_cast<const i64 *>(io[7]);
  const i64 *aidx = static_cast<const i64 *>(io[8]);
  const double *limits = static_cast<const double *>(io[9]);
  const i64 n = at(ws, H_NV), p = cols - 2 * n;
  std::vector<double> mq(n), mdq(n);
  for (i64 k = start; k < stop; ++k) {
    double *x = states + k * cols;
    if (k % control_steps == 0) {
      const i64 i = k / control_steps;
      for (i64 j = 0; j < n; ++j) {
        mq[j] = noise_q != nullptr ? x[j] + noise_q[i * n + j] : x[j];
        mdq[j] = noise_dq != nullptr ? x[n + j] + noise_dq[i * n + j] : x[n + j];
      }
      const auto began = std::chrono::steady_clock::now();
      const i64 code = adaptrack_sample(ws, sampler, mq.data(), mdq.data(), table + ((k - first) / control_steps) * 3 * n,
                                        period, phi, tau_cmd);
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
      if (code != 0) {
        *failed = k;
        return -2 - code;
      }
      timing[0] += 1.0;
      if (timing[0] == 1.0) {
        timing[1] = elapsed;
      } else {
        timing[2] += elapsed;
        if (elapsed > timing[3]) timing[3] = elapsed;
      }
      bool within = true;
      for (i64 j = 0; j < n; ++j) {
        double value = noise_tau != nullptr ? tau_cmd[j] * noise_tau[i * n + j] : tau_cmd[j];
        ctrl[aidx[j]] = value;
        if (value < -limits[j]) value = -limits[j];  // (np.minimum(np.maximum(value, -limit), limit))
        if (value > limits[j]) value = limits[j];
        tau_app[j] = value;
        within = within && std::fabs(tau_cmd[j]) <= bound;
      }
      if (!within) {
        for (i64 j = 0; j < n; ++j) torques[k * n + j] = tau_app[j], commands[k * n + j] = tau_cmd[j];
        return k;
      }
    }
    for (i64 j = 0; j < n; ++j) torques[k * n + j] = tau_app[j], commands[k * n + j] = tau_cmd[j];
    if (k == rows - 1) return -1;
    for (i64 s = 0; s < substeps; ++s) mj_step(mj_model, mj_data);
    if ((k + 1) % control_steps == 0)
      for (i64 a = 0; a < p; ++a) held[a] = phi[a];
    double *next = x + cols;
    bool within = true;
    for (i64 j = 0; j < n; ++j) next[j] = qpos[qidx[j]], next[n + j] = qvel[didx[j]];
    for (i64 a = 0; a < p; ++a) next[2 * n + a] = held[a];
    for (i64 c = 0; c < cols; ++c) within = within && std::fabs(next[c]) <= bound;
    if (!within) return k;
  }
  return -1;
}

// The world position of frame `frame` at each of `count` rows of `q` (count, nq): row k of
// `out` (count, 3) is updateFramePlacement(model, data, frame).translation() after
// forwardKinematics(model, data, q_k), as pinocchio's Python calls compute it.
void adaptrack_frame_positions(const void *model, void *data, const double *q, i64 count, i64 frame, double *out) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  for (i64 k = 0; k < count; ++k) pin::frame_position(m, d, q + k * m.nq, frame, out + 3 * k);
}

}  // extern "C"
