// adaptrack's native engine: the whole Slotine-Li step loop in C++, calling Pinocchio's C++.
//
// Compiled on request (`adaptrack native --build`, adaptrack.engines.native) against the installed
// Pinocchio's headers and libraries, loaded by ctypes (no Numba, no LLVM at run time). Three
// groups of C functions:
//
// * the Pinocchio calls of one step (ABA, RNEA, the joint-torque and body regressors, the joint
//   Jacobian) on a Model and Data given by address (adaptrack_model_address / _data_address),
//   with plain double arrays; matrices written row-major (NumPy's C order). The algorithms are
//   Pinocchio's own, called with Eigen::VectorXd arguments, so the explicit template
//   instantiations of libpinocchio_default (the ones the Python bindings use) do the work: the
//   results equal the Python calls' to the last bit (tests/test_native.py);
// * the loops of the numba engine, written out once more in C++: the continuous RK4 loop
//   (adaptrack_rk4_loop), the sampled ZOH loop (adaptrack_sampled_loop), the 1-DOF closed form
//   (adaptrack_scalar_loop). They read and write the workspace of adaptrack.engines.compiled (one
//   double array; header slots and field offsets of adaptrack.engines.compiled_layout, checked at load
//   through adaptrack_layout) and do the arithmetic of adaptrack.engines._kernels operation for
//   operation, in the same order, compiled with -ffp-contract=off and no fast-math, so that
//   the runs equal the numba engine's to the last bit (tests/test_native.py);
// * adaptrack_floor_loop: the Pinocchio calls of a step alone, for benchmarks/bench.py's floor.
// * adaptrack_frame_positions: one frame's world position at each row of q (forward kinematics),
//   for the Cartesian figure (adaptrack.outputs.plots), the same calls as Python's, without Python per row.

#include <Python.h>

#include <boost/python.hpp>
#include <cmath>
#include <cstdint>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

namespace {

namespace bp = boost::python;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Vector = Eigen::VectorXd;
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using i64 = std::int64_t;

// Per-thread argument vectors: copied in so that the calls hit the library's instantiations.
struct Arguments {
  Vector q, v, a;
  pinocchio::Data::Matrix6x jacobian;
};

Arguments &arguments(const Model &model) {
  thread_local Arguments args;
  if (args.q.size() != model.nq) args.q.resize(model.nq);
  if (args.v.size() != model.nv) {
    args.v.resize(model.nv);
    args.a.resize(model.nv);
    args.jacobian.resize(6, model.nv);
  }
  return args;
}

// The arguments (q, v, a) copied into the per-thread vectors.
Arguments &load(const Model &m, const double *q, const double *v, const double *a) {
  Arguments &args = arguments(m);
  args.q = Eigen::Map<const Vector>(q, m.nq);
  args.v = Eigen::Map<const Vector>(v, m.nv);
  args.a = Eigen::Map<const Vector>(a, m.nv);
  return args;
}

template <typename T>
void *address(PyObject *object) {
  bp::object held{bp::handle<>(bp::borrowed(object))};
  bp::extract<T &> extracted(held);
  if (!extracted.check()) return nullptr;
  return &extracted();
}

// -- the Pinocchio calls ------------------------------------------------------------------------

void call_aba(const Model &m, Data &d, const double *q, const double *v, const double *tau, double *ddq) {
  Arguments &args = load(m, q, v, tau);
  Eigen::Map<Vector>(ddq, m.nv) = pinocchio::aba(m, d, args.q, args.v, args.a);
}

void call_rnea(const Model &m, Data &d, const double *q, const double *v, const double *a, double *tau) {
  Arguments &args = load(m, q, v, a);
  Eigen::Map<Vector>(tau, m.nv) = pinocchio::rnea(m, d, args.q, args.v, args.a);
}

void call_regressor(const Model &m, Data &d, const double *q, const double *v, const double *a, double *out) {
  Arguments &args = load(m, q, v, a);
  const auto &y = pinocchio::computeJointTorqueRegressor(m, d, args.q, args.v, args.a);
  Eigen::Map<RowMajor>(out, y.rows(), y.cols()) = y;
}

void call_body_regressor(const Model &m, Data &d, i64 joint, double *out) {
  const auto &a = pinocchio::jointBodyRegressor(m, d, static_cast<pinocchio::JointIndex>(joint));
  Eigen::Map<Eigen::Matrix<double, 6, 10, Eigen::RowMajor>> target(out);
  target = a;
}

void call_joint_jacobian(const Model &m, Data &d, const double *q, i64 joint, double *out) {
  Arguments &args = arguments(m);
  args.q = Eigen::Map<const Vector>(q, m.nq);
  args.jacobian.setZero();
  pinocchio::computeJointJacobian(m, d, args.q, static_cast<pinocchio::JointIndex>(joint), args.jacobian);
  Eigen::Map<RowMajor>(out, 6, m.nv) = args.jacobian;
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
enum Plan : int { PLAN_BODY, PLAN_COLUMNS, PLAN_BASIS, PLAN_KNOWN };
const double INV_SQRT2 = 1.0 / std::sqrt(2.0);

// A header slot as the integer it holds (Python's int() of the float).
inline i64 at(const double *ws, int slot) { return static_cast<i64>(ws[slot]); }

// -- the kernels of adaptrack.engines._kernels, operation for operation ---------------------------------

// Errors, s, dq_r, ddq_r and the polarized velocities v1, v2 (lesson, section 3).
void reference(double *ws, const double *q, const double *dq, const double *q_d, const double *dq_d,
               const double *ddq_d) {
  const i64 n = at(ws, H_NV);
  const i64 e = at(ws, O_E), de = at(ws, O_DE), dqm = at(ws, O_DQ);
  for (i64 i = 0; i < n; ++i) {
    ws[e + i] = q[i] - q_d[i];
    ws[de + i] = dq[i] - dq_d[i];
    ws[dqm + i] = dq[i];
  }
  const i64 lam = at(ws, O_LAM);
  const i64 s = at(ws, O_S), dqr = at(ws, O_DQR), ddqr = at(ws, O_DDQR), v1 = at(ws, O_V1), v2 = at(ws, O_V2);
  for (i64 i = 0; i < n; ++i) {
    double lam_e = 0.0;
    double lam_de = 0.0;
    for (i64 j = 0; j < n; ++j) {
      lam_e += ws[lam + i * n + j] * ws[e + j];
      lam_de += ws[lam + i * n + j] * ws[de + j];
    }
    ws[s + i] = ws[de + i] + lam_e;
    ws[dqr + i] = dq_d[i] - lam_e;
    ws[ddqr + i] = ddq_d[i] - lam_de;
    const double quarter = ws[dqr + i] * 0.25;
    ws[v1 + i] = (dq[i] + quarter) * INV_SQRT2;
    ws[v2 + i] = dq[i] - quarter;
  }
}

// tau -= K_D s; rate = -Gamma P^T g with g = Y^T s in ws[O_G] (full-space layout).
void rate_and_feedback(double *ws, double *tau, double *rate) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 s = at(ws, O_S), kd = at(ws, O_KD), g = at(ws, O_G), sel = at(ws, O_SEL), gam = at(ws, O_GAM);
  for (i64 i = 0; i < n; ++i) {
    double acc = 0.0;
    for (i64 j = 0; j < n; ++j) acc += ws[kd + i * n + j] * ws[s + j];
    tau[i] -= acc;
  }
  const i64 plan = at(ws, H_PLAN);
  double *projected = ws + at(ws, O_TH);  // theta_hat scratch is free again
  if (plan == PLAN_COLUMNS) {
    for (i64 a = 0; a < p; ++a) projected[a] = ws[g + at(ws, static_cast<int>(sel + a))];
  } else if (plan == PLAN_BASIS) {
    const i64 f = at(ws, H_F);
    for (i64 a = 0; a < p; ++a) {
      double acc = 0.0;
      for (i64 c = 0; c < f; ++c) acc += ws[sel + c * p + a] * ws[g + c];
      projected[a] = acc;
    }
  } else {  // body plan: g already holds the p adapted entries
    for (i64 a = 0; a < p; ++a) projected[a] = ws[g + a];
  }
  if (at(ws, H_GAMMA_FULL) == 0) {
    for (i64 a = 0; a < p; ++a) rate[a] = ws[gam + a] * projected[a];  // (-gamma) * projected
  } else {
    for (i64 a = 0; a < p; ++a) {
      double acc = 0.0;
      for (i64 b = 0; b < p; ++b) acc += ws[gam + a * p + b] * projected[b];
      rate[a] = -acc;
    }
  }
}

// tau = Y theta_hat - K_D s and the gradient rate, from the two polarized regressors
// (y1, y2: nv x cols, row-major).
void terms_regressor(double *ws, const double *y1, const double *y2, i64 cols, const double *phi, double *tau,
                     double *rate) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P), f = at(ws, H_F), nin = at(ws, H_NIN);
  const i64 th = at(ws, O_TH), g = at(ws, O_G), known = at(ws, O_KNOWN), sel = at(ws, O_SEL);
  const i64 s = at(ws, O_S), dqm = at(ws, O_DQ), ddqr = at(ws, O_DDQR);
  if (at(ws, H_PLAN) == PLAN_COLUMNS) {  // theta_hat = theta_k + P phi
    for (i64 c = 0; c < f; ++c) ws[th + c] = ws[known + c];
    for (i64 a = 0; a < p; ++a) ws[th + at(ws, static_cast<int>(sel + a))] += phi[a];
  } else {
    for (i64 c = 0; c < f; ++c) {
      double acc = ws[known + c];
      for (i64 a = 0; a < p; ++a) acc += ws[sel + c * p + a] * phi[a];
      ws[th + c] = acc;
    }
  }
  for (i64 c = 0; c < f; ++c) ws[g + c] = 0.0;
  const double coul_eps = ws[H_COUL_EPS];
  const i64 armature = at(ws, H_ARMATURE);
  for (i64 i = 0; i < n; ++i) {
    const double si = ws[s + i];
    double acc = 0.0;
    for (i64 c = 0; c < nin; ++c) {
      const double y = 2.0 * y1[i * cols + c] - y2[i * cols + c];
      acc += y * ws[th + c];
      ws[g + c] += y * si;
    }
    // Per-joint blocks: viscous (measured dq), Coulomb tanh(dq/eps), armature (ddq_r).
    i64 col = nin + i;
    double y = ws[dqm + i];
    acc += y * ws[th + col];
    ws[g + col] = y * si;
    if (coul_eps > 0.0) {
      col += n;
      y = std::tanh(ws[dqm + i] / coul_eps);
      acc += y * ws[th + col];
      ws[g + col] = y * si;
    }
    if (armature) {
      col += n;
      y = ws[ddqr + i];
      acc += y * ws[th + col];
      ws[g + col] = y * si;
    }
    tau[i] = acc;
  }
  rate_and_feedback(ws, tau, rate);
}

// The same for one adapted body: Y_p = J^T (2 A1 - A2), known part 2 t1 - t2 + B_k dq
// (a1, a2: 6 x 10; jac: 6 x nv; row-major).
void terms_body(double *ws, const double *t1, const double *a1, const double *t2, const double *a2,
                const double *jac, const double *phi, double *tau, double *rate) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 s = at(ws, O_S), dqm = at(ws, O_DQ), g = at(ws, O_G), js = at(ws, O_JS), bkn = at(ws, O_BKN),
            a_ = at(ws, O_AS);
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 10; ++c) ws[a_ + r * 10 + c] = 2.0 * a1[r * 10 + c] - a2[r * 10 + c];
  for (int r = 0; r < 6; ++r) {  // J s (for Y_p^T s = A^T (J s))
    double acc = 0.0;
    for (i64 i = 0; i < n; ++i) acc += jac[r * n + i] * ws[s + i];
    ws[js + r] = acc;
  }
  for (i64 c = 0; c < p; ++c) {
    double acc = 0.0;
    for (int r = 0; r < 6; ++r) acc += ws[a_ + r * 10 + c] * ws[js + r];
    ws[g + c] = acc;
  }
  double *wrench = ws + at(ws, O_TH);
  for (int r = 0; r < 6; ++r) {
    double acc = 0.0;
    for (int c = 0; c < 10; ++c) acc += ws[a_ + r * 10 + c] * phi[c];
    wrench[r] = acc;
  }
  for (i64 i = 0; i < n; ++i) {  // tau = J^T (A phi) + known
    double acc = 0.0;
    for (int r = 0; r < 6; ++r) acc += jac[r * n + i] * wrench[r];
    tau[i] = acc + (2.0 * t1[i] - t2[i]) + ws[bkn + i] * ws[dqm + i];
  }
  rate_and_feedback(ws, tau, rate);
}

// Computed torque on the fixed model: tau = 2 t1 - t2 + B dq - K_D s (two polarized RNEAs).
void terms_known(double *ws, const double *t1, const double *t2, double *tau) {
  const i64 n = at(ws, H_NV);
  const i64 dqm = at(ws, O_DQ), bkn = at(ws, O_BKN);
  for (i64 i = 0; i < n; ++i) tau[i] = (2.0 * t1[i] - t2[i]) + ws[bkn + i] * ws[dqm + i];
  rate_and_feedback(ws, tau, tau);  // (nothing adapted, p = 0: only the feedback)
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
  reference(ws, ws + xs, ws + xs + n, r, r + n, r + 2 * n);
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
    const double *r = table.row(2 * k);
    reference(ws, ws + mq, ws + mdq, r, r + n, r + 2 * n);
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
  for (i64 a = 0; a < p; ++a) ws[pend + a] = ws[x + 2 * n + a] + period * ws[rate + a];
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

// The models and the plan of one run, and the scratch its calls write into.
struct Run {
  const Model *model;  // the controller's (the body plan: the model carrying the known inertias)
  Data *data;
  const void *const *plants;  // (phases x 2) model, data per payload phase
  const i64 *switches;        // the first step of each phase (switches[0] = 0)
  i64 phases;
  i64 plan;   // PLAN_* of the workspace (H_PLAN)
  i64 joint;  // the adapted body's joint (body plan)
  i64 cols;   // the regressor's columns, 10 (njoints - 1)
  std::vector<double> y1, y2, t1, a1, t2, a2, jac;

  Run(const void *const *robot, const void *const *plants_, const i64 *switches_, i64 phases_, i64 plan_,
      i64 joint_)
      : model(static_cast<const Model *>(robot[0])), data(static_cast<Data *>(const_cast<void *>(robot[1]))),
        plants(plants_), switches(switches_), phases(phases_), plan(plan_), joint(joint_),
        cols(10 * (model->njoints - 1)) {
    const i64 nv = model->nv;
    if (plan == PLAN_BODY) {
      t1.resize(nv), t2.resize(nv), a1.resize(60), a2.resize(60), jac.resize(6 * nv);
    } else if (plan == PLAN_KNOWN) {
      t1.resize(nv), t2.resize(nv);
    } else {
      y1.resize(nv * cols), y2.resize(nv * cols);
    }
  }

  i64 phase_at(i64 k, i64 phase) const {
    while (phase + 1 < phases && k >= switches[phase + 1]) ++phase;
    return phase;
  }

  const Model &plant_model(i64 phase) const { return *static_cast<const Model *>(plants[2 * phase]); }
  Data &plant_data(i64 phase) const { return *static_cast<Data *>(const_cast<void *>(plants[2 * phase + 1])); }

  // The controller's Pinocchio calls at (q, v1, v2, a), in the numba engine's order.
  void calls(const double *q, const double *v1, const double *v2, const double *a) {
    const Model &m = *model;
    Data &d = *data;
    if (plan == PLAN_BODY) {
      call_rnea(m, d, q, v1, a, t1.data());
      call_body_regressor(m, d, joint, a1.data());
      call_rnea(m, d, q, v2, a, t2.data());
      call_body_regressor(m, d, joint, a2.data());
      call_joint_jacobian(m, d, q, joint, jac.data());
    } else if (plan == PLAN_KNOWN) {
      call_rnea(m, d, q, v1, a, t1.data());
      call_rnea(m, d, q, v2, a, t2.data());
    } else {
      call_regressor(m, d, q, v1, a, y1.data());
      call_regressor(m, d, q, v2, a, y2.data());
    }
  }

  // The controller's terms of the last calls: tau and the rate.
  void terms(double *ws, const double *phi, double *tau, double *rate) {
    if (plan == PLAN_BODY)
      terms_body(ws, t1.data(), a1.data(), t2.data(), a2.data(), jac.data(), phi, tau, rate);
    else if (plan == PLAN_KNOWN)
      terms_known(ws, t1.data(), t2.data(), tau);
    else
      terms_regressor(ws, y1.data(), y2.data(), cols, phi, tau, rate);
  }
};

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
// first step k whose closing was not finite (as adaptrack.engines._kernels.rk4_step).
i64 adaptrack_rk4_loop(double *ws, const double *table, i64 table_cols, double *states, i64 rows, i64 cols,
                       double *torques, const void *const *robot, const void *const *plants, const i64 *switches,
                       i64 phases, i64 joint, double *ddq, i64 start, i64 stop) {
  Run run(robot, plants, switches, phases, at(ws, H_PLAN), joint);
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
      run.calls(q, v1, v2, a);
      const i64 kc = at(ws, O_K) + stage * m;
      run.terms(ws, xs + 2 * n, tau, ws + kc + 2 * n);
      post(ws, stage);
      call_aba(pm, pd, q, dq, effort, ddq);
    }
  }
  return -1;
}

// Sampled control (ZOH, Euler adaptation), plant on RK4: steps start .. stop - 1 as
// adaptrack_rk4_loop; control every `control_steps` steps on the measured state; `noise_q`,
// `noise_dq`, `noise_tau` (samples x nv) or null. Returns -1, or k - 1 for the first step k whose
// closing left the bound (as adaptrack.engines._kernels.sampled_step).
i64 adaptrack_sampled_loop(double *ws, const double *table, i64 table_cols, double *states, i64 rows, i64 cols,
                           double *torques, double *commands, const double *noise_q, const double *noise_dq,
                           const double *noise_tau, const void *const *robot, const void *const *plants,
                           const i64 *switches, i64 phases, i64 joint, i64 control_steps, double *ddq, i64 start,
                           i64 stop) {
  Run run(robot, plants, switches, phases, at(ws, H_PLAN), joint);
  const Table tab{table, table_cols};
  const Logs logs{states, rows, cols, torques, commands};
  const Noise noise{noise_q, noise_dq, noise_tau};
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  double *xs = ws + at(ws, O_XS);
  const double *q = xs, *dq = xs + n;
  const double *mq = ws + at(ws, O_MQ);
  const double *v1 = ws + at(ws, O_V1), *v2 = ws + at(ws, O_V2), *a = ws + at(ws, O_DDQR);
  const double *effort = ws + at(ws, O_EFF);
  double *x = ws + at(ws, O_X);
  double *tau = ws + at(ws, O_TAU), *rate = ws + at(ws, O_RATE);
  i64 phase = run.phase_at(start, 0);
  for (i64 k = start; k < stop; ++k) {
    phase = run.phase_at(k, phase);
    const bool sample = k % control_steps == 0;
    if (!sampled_step(ws, tab, ddq, logs, noise, k, sample)) return k - 1;
    if (k == rows - 1) break;
    if (sample) {
      run.calls(mq, v1, v2, a);
      run.terms(ws, x + 2 * n, tau, rate);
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

// The 1-DOF closed form (adaptrack.engines.scalar; adaptrack.engines._kernels.scalar_rk4 operation for
// operation): steps start .. stop - 1; returns the first non-finite step, or -1. `rows` (5 x p)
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
    for (i64 c = 0; c < controller_stages; ++c) run.calls(qk, vk, ak, ak);
    for (i64 s = 0; s < stages; ++s) call_aba(pm, pd, qk, vk, ak, out.data());
  }
}

// The world position of frame `frame` at each of `count` rows of `q` (count, nq): row k of
// `out` (count, 3) is updateFramePlacement(model, data, frame).translation() after
// forwardKinematics(model, data, q_k), as pinocchio's Python calls compute it.
void adaptrack_frame_positions(const void *model, void *data, const double *q, i64 count, i64 frame, double *out) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  Arguments &args = arguments(m);
  for (i64 k = 0; k < count; ++k) {
    args.q = Eigen::Map<const Vector>(q + k * m.nq, m.nq);
    pinocchio::forwardKinematics(m, d, args.q);
    const auto &p = pinocchio::updateFramePlacement(m, d, static_cast<pinocchio::FrameIndex>(frame)).translation();
    for (int i = 0; i < 3; ++i) out[3 * k + i] = p[i];
  }
}

}  // extern "C"
