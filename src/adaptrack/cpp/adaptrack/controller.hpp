// The per-sample controller update of adaptrack, in C++: one source for the simulator's native
// engine (`_native.cpp`, the `native` engine's loops) and for the exported controller library
// (`adaptrack export`, adaptrack.deploy).
//
// What one control sample does (the lesson, section 3; docs/deploy.md):
//
//   e = q - q_d,  de = dq - dq_d,  s = de + Lambda e,  dq_r = dq_d - Lambda e,  ddq_r = ddq_d - Lambda de
//   tau = Y(q, dq, dq_r, ddq_r) theta_hat - K_D s,        theta_hat = theta_k + P phi_hat
//   rate = law(Y P, s, phi_hat);   phi_hat(next sample) = phi_hat + T_c rate   (explicit Euler)
//
// with Y the Slotine-Li regressor from two polarized joint-torque regressors (adaptrack.model.regressor:
// Y = 2 Y_s(q, (dq + dq_r/4)/sqrt 2, ddq_r) - Y_s(q, dq - dq_r/4, ddq_r), plus the per-joint
// viscous / Coulomb / armature columns). The Pinocchio plans of a sample (`Plan`):
//
// * PLAN_COLUMNS / PLAN_BASIS: the full regressor, then the adapted columns (a selection or a
//   basis, e.g. base parameters);
// * PLAN_BODY: one adapted body (payload only): J^T (2 A1 - A2) from the body regressors, the
//   known part from two RNEAs of the model carrying the known inertias;
// * PLAN_KNOWN: the fixed-model controller (Slotine-Li's law frozen): 2 RNEA(v1) - RNEA(v2) + B dq;
//
// and the laws: the gradient law (rate = -Gamma (Y P)^T s) and the physically consistent one
// (natural gradient in each body's log-det geometry, adaptrack.control.laws.physically_consistent).
// The baselines that are not Slotine-Li's law (computed torque, PD + gravity, PD) are `Baseline`.
//
// The arithmetic of reference(), rate_and_feedback(), terms_*() is the NumPy reference's
// (adaptrack.control.slotine_li, adaptrack.engines.reference) in plain loops, in a fixed order;
// compiled with -ffp-contract=off and no fast-math, a run is the same to the last bit on every
// build and equals the reference engine's to rounding (tests/engines/test_native.py). `Slots` is a typed view of the controller's numbers: the native engine
// points it into the shared workspace of adaptrack.engines.compiled, the exported library into its own
// arrays (allocated once, at create). Nothing below allocates after construction.

#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "adaptrack/pinocchio_calls.hpp"

namespace adaptrack {

using i64 = std::int64_t;

enum PlanKind : int { PLAN_BODY, PLAN_COLUMNS, PLAN_BASIS, PLAN_KNOWN };
enum LawKind : int { LAW_GRADIENT, LAW_PHYSICAL };

const double INV_SQRT2 = 1.0 / std::sqrt(2.0);

// The physically consistent law's constants (adaptrack.control.laws.PhysicallyConsistent).
struct PhysicalLaw {
  i64 bodies = 0;                       // adapted bodies
  const i64 *body_index = nullptr;      // (bodies x 10): positions in phi of each body's parameters
  const double *gamma = nullptr;        // (bodies): gamma_b
  i64 viscous = 0;                      // non-inertial adapted parameters
  const i64 *viscous_index = nullptr;   // (viscous): their positions in phi
  double viscous_gamma = 0.0;           // gamma_v
  bool viscous_log = true;              // rule "log" (gamma_v phi^2) or "gradient" (gamma_v)
  const double *basis = nullptr;        // (10 x 16): theta -> J(theta), row-major (physical.py)
  const double *inverse = nullptr;      // (16 x 10): J -> theta (its pseudo-inverse; also the dual map)
};

// The controller's numbers: sizes, constants and scratch (a view; the owner keeps the arrays).
struct Slots {
  i64 nv = 0, p = 0, f = 0, nin = 0;  // joints, adapted, full columns, inertial columns
  i64 plan = PLAN_KNOWN;
  bool gamma_full = false;            // gam: (p x p) Gamma, else (p) -gamma_diag
  double coul_eps = 0.0;              // Coulomb columns tanh(dq / eps) when > 0
  bool armature = false;              // armature columns (ddq_r)
  i64 law = LAW_GRADIENT;
  const PhysicalLaw *physical = nullptr;
  const double *lam = nullptr, *kd = nullptr, *gam = nullptr;  // Lambda, K_D (nv x nv), the gain
  const double *known = nullptr;      // theta_k (f)
  const double *sel = nullptr;        // columns (p, as doubles) or basis (f x p, row-major)
  const double *bkn = nullptr;        // the known viscous coefficients (body and known plans)
  double *e = nullptr, *de = nullptr, *dq = nullptr, *s = nullptr, *dqr = nullptr, *ddqr = nullptr;
  double *v1 = nullptr, *v2 = nullptr;  // polarized velocities
  double *th = nullptr, *g = nullptr;   // theta_hat / projected scratch (f), Y^T s (f)
  double *js = nullptr, *as = nullptr;  // J s (6), 2 A1 - A2 (6 x 10)
};

// Errors, s, dq_r, ddq_r and the polarized velocities v1, v2 (lesson, section 3).
inline void reference(const Slots &w, const double *q, const double *dq, const double *q_d, const double *dq_d,
                      const double *ddq_d) {
  const i64 n = w.nv;
  for (i64 i = 0; i < n; ++i) {
    w.e[i] = q[i] - q_d[i];
    w.de[i] = dq[i] - dq_d[i];
    w.dq[i] = dq[i];
  }
  for (i64 i = 0; i < n; ++i) {
    double lam_e = 0.0;
    double lam_de = 0.0;
    for (i64 j = 0; j < n; ++j) {
      lam_e += w.lam[i * n + j] * w.e[j];
      lam_de += w.lam[i * n + j] * w.de[j];
    }
    w.s[i] = w.de[i] + lam_e;
    w.dqr[i] = dq_d[i] - lam_e;
    w.ddqr[i] = ddq_d[i] - lam_de;
    const double quarter = w.dqr[i] * 0.25;
    w.v1[i] = (dq[i] + quarter) * INV_SQRT2;
    w.v2[i] = dq[i] - quarter;
  }
}

// The physically consistent rate: rate = -(gamma_b J S J per body, gamma_v (phi^2) v viscous),
// S the symmetric matrix with tr(E_a S) = v_a (adaptrack.model.physical.logdet_hessian_solve).
inline void physical_rate(const PhysicalLaw &law, const double *phi, const double *projected, double *rate) {
  for (i64 b = 0; b < law.bodies; ++b) {
    const i64 *idx = law.body_index + 10 * b;
    double J[16], S[16], JS[16], X[16];
    for (int k = 0; k < 16; ++k) {
      double accJ = 0.0, accS = 0.0;
      for (int a = 0; a < 10; ++a) {
        accJ += phi[idx[a]] * law.basis[a * 16 + k];
        accS += projected[idx[a]] * law.inverse[k * 10 + a];
      }
      J[k] = accJ;
      S[k] = accS;
    }
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        double acc = 0.0;
        for (int m = 0; m < 4; ++m) acc += J[r * 4 + m] * S[m * 4 + c];
        JS[r * 4 + c] = acc;
      }
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        double acc = 0.0;
        for (int m = 0; m < 4; ++m) acc += JS[r * 4 + m] * J[m * 4 + c];
        X[r * 4 + c] = acc;
      }
    for (int a = 0; a < 10; ++a) {
      double acc = 0.0;
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) acc += 0.5 * (X[r * 4 + c] + X[c * 4 + r]) * law.inverse[(r * 4 + c) * 10 + a];
      rate[idx[a]] = -(law.gamma[b] * acc);
    }
  }
  for (i64 k = 0; k < law.viscous; ++k) {
    const i64 v = law.viscous_index[k];
    const double scale = law.viscous_gamma * (law.viscous_log ? phi[v] * phi[v] : 1.0);
    rate[v] = -(scale * projected[v]);
  }
}

// rate = law(P^T g) with g = Y^T s in w.g (full-space layout; the body plan: the p adapted entries).
inline void law_rate(const Slots &w, const double *phi, double *rate) {
  const i64 p = w.p;
  double *projected = w.th;  // theta_hat scratch is free again
  if (w.plan == PLAN_COLUMNS) {
    for (i64 a = 0; a < p; ++a) projected[a] = w.g[static_cast<i64>(w.sel[a])];
  } else if (w.plan == PLAN_BASIS) {
    const i64 f = w.f;
    for (i64 a = 0; a < p; ++a) {
      double acc = 0.0;
      for (i64 c = 0; c < f; ++c) acc += w.sel[c * p + a] * w.g[c];
      projected[a] = acc;
    }
  } else {  // body plan: g already holds the p adapted entries
    for (i64 a = 0; a < p; ++a) projected[a] = w.g[a];
  }
  if (w.law == LAW_PHYSICAL) {
    physical_rate(*w.physical, phi, projected, rate);
  } else if (!w.gamma_full) {
    for (i64 a = 0; a < p; ++a) rate[a] = w.gam[a] * projected[a];  // (-gamma) * projected
  } else {
    for (i64 a = 0; a < p; ++a) {
      double acc = 0.0;
      for (i64 b = 0; b < p; ++b) acc += w.gam[a * p + b] * projected[b];
      rate[a] = -acc;
    }
  }
}

// tau -= K_D s; rate = law(P^T g) with g = Y^T s in w.g.
inline void rate_and_feedback(const Slots &w, const double *phi, double *tau, double *rate) {
  const i64 n = w.nv;
  for (i64 i = 0; i < n; ++i) {
    double acc = 0.0;
    for (i64 j = 0; j < n; ++j) acc += w.kd[i * n + j] * w.s[j];
    tau[i] -= acc;
  }
  law_rate(w, phi, rate);
}

// tau = Y theta_hat - K_D s and the rate, from the two polarized regressors (y1, y2: nv x cols,
// row-major).
inline void terms_regressor(const Slots &w, const double *y1, const double *y2, i64 cols, const double *phi,
                            double *tau, double *rate) {
  const i64 n = w.nv, p = w.p, f = w.f, nin = w.nin;
  if (w.plan == PLAN_COLUMNS) {  // theta_hat = theta_k + P phi
    for (i64 c = 0; c < f; ++c) w.th[c] = w.known[c];
    for (i64 a = 0; a < p; ++a) w.th[static_cast<i64>(w.sel[a])] += phi[a];
  } else {
    for (i64 c = 0; c < f; ++c) {
      double acc = w.known[c];
      for (i64 a = 0; a < p; ++a) acc += w.sel[c * p + a] * phi[a];
      w.th[c] = acc;
    }
  }
  for (i64 c = 0; c < f; ++c) w.g[c] = 0.0;
  const double coul_eps = w.coul_eps;
  for (i64 i = 0; i < n; ++i) {
    const double si = w.s[i];
    double acc = 0.0;
    for (i64 c = 0; c < nin; ++c) {
      const double y = 2.0 * y1[i * cols + c] - y2[i * cols + c];
      acc += y * w.th[c];
      w.g[c] += y * si;
    }
    // Per-joint blocks: viscous (measured dq), Coulomb tanh(dq/eps), armature (ddq_r).
    i64 col = nin + i;
    double y = w.dq[i];
    acc += y * w.th[col];
    w.g[col] = y * si;
    if (coul_eps > 0.0) {
      col += n;
      y = std::tanh(w.dq[i] / coul_eps);
      acc += y * w.th[col];
      w.g[col] = y * si;
    }
    if (w.armature) {
      col += n;
      y = w.ddqr[i];
      acc += y * w.th[col];
      w.g[col] = y * si;
    }
    tau[i] = acc;
  }
  rate_and_feedback(w, phi, tau, rate);
}

// The same for one adapted body: Y_p = J^T (2 A1 - A2), known part 2 t1 - t2 + B_k dq
// (a1, a2: 6 x 10; jac: 6 x nv; row-major).
inline void terms_body(const Slots &w, const double *t1, const double *a1, const double *t2, const double *a2,
                       const double *jac, const double *phi, double *tau, double *rate) {
  const i64 n = w.nv, p = w.p;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 10; ++c) w.as[r * 10 + c] = 2.0 * a1[r * 10 + c] - a2[r * 10 + c];
  for (int r = 0; r < 6; ++r) {  // J s (for Y_p^T s = A^T (J s))
    double acc = 0.0;
    for (i64 i = 0; i < n; ++i) acc += jac[r * n + i] * w.s[i];
    w.js[r] = acc;
  }
  for (i64 c = 0; c < p; ++c) {
    double acc = 0.0;
    for (int r = 0; r < 6; ++r) acc += w.as[r * 10 + c] * w.js[r];
    w.g[c] = acc;
  }
  double *wrench = w.th;
  for (int r = 0; r < 6; ++r) {
    double acc = 0.0;
    for (int c = 0; c < 10; ++c) acc += w.as[r * 10 + c] * phi[c];
    wrench[r] = acc;
  }
  for (i64 i = 0; i < n; ++i) {  // tau = J^T (A phi) + known
    double acc = 0.0;
    for (int r = 0; r < 6; ++r) acc += jac[r * n + i] * wrench[r];
    tau[i] = acc + (2.0 * t1[i] - t2[i]) + w.bkn[i] * w.dq[i];
  }
  rate_and_feedback(w, phi, tau, rate);
}

// The fixed-model controller: tau = 2 t1 - t2 + B dq - K_D s (two polarized RNEAs).
inline void terms_known(const Slots &w, const double *t1, const double *t2, double *tau) {
  const i64 n = w.nv;
  for (i64 i = 0; i < n; ++i) tau[i] = (2.0 * t1[i] - t2[i]) + w.bkn[i] * w.dq[i];
  rate_and_feedback(w, nullptr, tau, tau);  // (nothing adapted, p = 0: only the feedback)
}

// The Pinocchio calls of a sample on the controller's model, and the scratch they write into.
struct Plan {
  const pin::Model *model = nullptr;  // the controller's (the body plan: the model of the known inertias)
  pin::Data *data = nullptr;
  i64 plan = PLAN_KNOWN;
  i64 joint = -1;  // the adapted body's joint (body plan)
  i64 cols = 0;    // the regressor's columns, 10 (njoints - 1)
  pin::Arguments args;
  std::vector<double> y1, y2, t1, a1, t2, a2, jac;

  Plan() = default;
  Plan(const pin::Model *model_, pin::Data *data_, i64 plan_, i64 joint_) { bind(model_, data_, plan_, joint_); }

  // Size the scratch for `plan_` on `model_` (allocates: call before the loop).
  void bind(const pin::Model *model_, pin::Data *data_, i64 plan_, i64 joint_) {
    model = model_, data = data_, plan = plan_, joint = joint_;
    cols = 10 * (model->njoints - 1);
    const i64 nv = model->nv;
    args.size(*model);
    if (plan == PLAN_BODY) {
      t1.resize(nv), t2.resize(nv), a1.resize(60), a2.resize(60), jac.resize(6 * nv);
    } else if (plan == PLAN_KNOWN) {
      t1.resize(nv), t2.resize(nv);
    } else {
      y1.resize(nv * cols), y2.resize(nv * cols);
    }
  }

  // The Pinocchio calls at (q, v1, v2, a), in a fixed order.
  void calls(const double *q, const double *v1, const double *v2, const double *a) {
    const pin::Model &m = *model;
    pin::Data &d = *data;
    if (plan == PLAN_BODY) {
      pin::rnea(m, d, q, v1, a, t1.data());
      pin::body_regressor(m, d, joint, a1.data());
      pin::rnea(m, d, q, v2, a, t2.data());
      pin::body_regressor(m, d, joint, a2.data());
      pin::joint_jacobian(m, d, args, q, joint, jac.data());
    } else if (plan == PLAN_KNOWN) {
      pin::rnea(m, d, q, v1, a, t1.data());
      pin::rnea(m, d, q, v2, a, t2.data());
    } else {
      pin::regressor(m, d, args, q, v1, a, y1.data());
      pin::regressor(m, d, args, q, v2, a, y2.data());
    }
  }

  // The terms of the last calls: tau and the rate.
  void terms(const Slots &w, const double *phi, double *tau, double *rate) {
    if (plan == PLAN_BODY)
      terms_body(w, t1.data(), a1.data(), t2.data(), a2.data(), jac.data(), phi, tau, rate);
    else if (plan == PLAN_KNOWN)
      terms_known(w, t1.data(), t2.data(), tau);
    else
      terms_regressor(w, y1.data(), y2.data(), cols, phi, tau, rate);
  }
};

// One control sample of Slotine-Li's law (or the fixed model): the errors at the measured
// (q, dq) and the desired motion, the plan's Pinocchio calls, tau and the rate of phi_hat.
inline void slotine_li_sample(const Slots &w, Plan &plan, const double *q, const double *dq, const double *q_d,
                              const double *dq_d, const double *ddq_d, const double *phi, double *tau,
                              double *rate) {
  reference(w, q, dq, q_d, dq_d, ddq_d);
  plan.calls(q, w.v1, w.v2, w.ddqr);
  plan.terms(w, phi, tau, rate);
}

// Saturation awareness (adaptrack.control.slotine_li, strategy "freeze"): the law sees
// s_j = 0 on every joint whose command is at or beyond its limit, |tau_j| >= limit_j. After
// slotine_li_sample on a regressor plan: if a joint saturates, the rate again from g = Y^T s_masked
// (`s_masked`: nv scratch). Returns whether a joint saturated.
inline bool saturation_aware_rate(const Slots &w, const Plan &plan, const double *limits, const double *tau,
                                  double *s_masked, const double *phi, double *rate) {
  const i64 n = w.nv, nin = w.nin, f = w.f, cols = plan.cols;
  bool any = false;
  for (i64 i = 0; i < n; ++i) {
    const bool saturated = std::fabs(tau[i]) >= limits[i];
    s_masked[i] = saturated ? 0.0 : w.s[i];
    any = any || saturated;
  }
  if (!any || w.p == 0) return any;
  for (i64 c = 0; c < f; ++c) w.g[c] = 0.0;
  const double *y1 = plan.y1.data(), *y2 = plan.y2.data();
  for (i64 i = 0; i < n; ++i) {
    const double si = s_masked[i];
    for (i64 c = 0; c < nin; ++c) w.g[c] += (2.0 * y1[i * cols + c] - y2[i * cols + c]) * si;
    i64 col = nin + i;
    w.g[col] = w.dq[i] * si;
    if (w.coul_eps > 0.0) {
      col += n;
      w.g[col] = std::tanh(w.dq[i] / w.coul_eps) * si;
    }
    if (w.armature) {
      col += n;
      w.g[col] = w.ddqr[i] * si;
    }
  }
  law_rate(w, phi, rate);
  return any;
}

// The sampled mode's adaptation update: phi_hat at the next sample, by explicit Euler over T_c.
inline void euler_update(i64 p, const double *phi, const double *rate, double period, double *next) {
  for (i64 a = 0; a < p; ++a) next[a] = phi[a] + period * rate[a];
}

// The baselines that are not Slotine-Li's law (adaptrack.control): computed torque
// tau = rnea(q, dq, ddq_d - K_v de - K_p e) + B dq; PD + gravity tau = -(K_p e + K_v de) + g(q);
// PD tau = -(K_p e + K_v de). K_p, K_v: (nv x nv) row-major; B: the model's damping.
enum BaselineKind : int { BASE_COMPUTED_TORQUE, BASE_PD_GRAVITY, BASE_PD };

struct Baseline {
  i64 kind = BASE_PD;
  i64 nv = 0;
  const double *kp = nullptr, *kv = nullptr, *damping = nullptr;
  double *e = nullptr, *de = nullptr, *acc = nullptr, *scratch = nullptr;  // (nv) each

  void sample(const pin::Model &m, pin::Data &d, const double *q, const double *dq, const double *q_d,
              const double *dq_d, const double *ddq_d, double *tau) const {
    const i64 n = nv;
    for (i64 i = 0; i < n; ++i) {
      e[i] = q[i] - q_d[i];
      de[i] = dq[i] - dq_d[i];
    }
    if (kind == BASE_COMPUTED_TORQUE) {
      for (i64 i = 0; i < n; ++i) {
        double kv_de = 0.0, kp_e = 0.0;
        for (i64 j = 0; j < n; ++j) kv_de += kv[i * n + j] * de[j];
        for (i64 j = 0; j < n; ++j) kp_e += kp[i * n + j] * e[j];
        acc[i] = (ddq_d[i] - kv_de) - kp_e;
      }
      pin::rnea(m, d, q, dq, acc, tau);  // M a + C(q, dq) dq + g
      for (i64 i = 0; i < n; ++i) tau[i] += damping[i] * dq[i];
      return;
    }
    for (i64 i = 0; i < n; ++i) {
      double kp_e = 0.0, kv_de = 0.0;
      for (i64 j = 0; j < n; ++j) kp_e += kp[i * n + j] * e[j];
      for (i64 j = 0; j < n; ++j) kv_de += kv[i * n + j] * de[j];
      tau[i] = -(kp_e + kv_de);
    }
    if (kind == BASE_PD_GRAVITY) {
      pin::gravity(m, d, q, scratch);
      for (i64 i = 0; i < n; ++i) tau[i] += scratch[i];
    }
  }
};

}  // namespace adaptrack
