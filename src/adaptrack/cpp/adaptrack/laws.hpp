// The general loop's laws in C++: the gradient law with a full or diagonal gain, the physically
// consistent law (closed-form inverse metric), the composite law (generalized-momentum
// regressors, filters, prediction error, Riccati equation of P(t) with bounded-gain forgetting),
// the robust modifications (dead zone, sigma-modification, parameter bounds) and saturation
// awareness.
//
// The arithmetic is the NumPy reference's (adaptrack.control.laws, adaptrack.control.slotine_li)
// in plain loops, in a fixed order; compiled with -ffp-contract=off and no fast-math, a run is
// the same to the last bit on every build and equals the reference engine's to rounding
// (tests/engines/test_native_laws.py). `LawSlots` is a typed view
// of the two workspaces of adaptrack.engines.compiled_laws.GeneralLoop: the controller's (ws,
// adaptrack.engines.compiled_layout.Layout) and the law's (lw, LawLayout), resolved once per loop call.
// Nothing below allocates.

#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "adaptrack/pinocchio_calls.hpp"

namespace pinocchio {
namespace impl {
// Declared as libpinocchio_default instantiates it (adaptrack/pinocchio_calls.hpp's convention).
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType,
          typename TangentVectorType>
const typename DataTpl<Scalar, Options, JointCollectionTpl>::Matrix6x &computeJointJacobiansTimeVariation(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const Eigen::MatrixBase<ConfigVectorType> &q, const Eigen::MatrixBase<TangentVectorType> &v);
}  // namespace impl
}  // namespace pinocchio

namespace adaptrack {
namespace pin {

// The joint Jacobians data.J and their time variation data.dJ (world axes) and the placements
// data.oMi at (q, v): the composite law's kinematics.
inline void jacobians_time_variation(const Model &m, Data &d, const double *q, const double *v) {
  const ConstRef rq(Map(q, m.nq)), rv(Map(v, m.nv));
  pinocchio::impl::computeJointJacobiansTimeVariation<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef,
                                                      ConstRef>(m, d, rq, rv);
}

}  // namespace pin

enum GeneralLawKind : int { GLAW_GRADIENT, GLAW_PHYSICAL, GLAW_COMPOSITE };  // compiled_layout.LAW_*

// The numbers the general loop's law reads and the scratch it writes (a view; the owner keeps the arrays).
struct LawSlots {
  // sizes and flags (the controller's workspace header)
  std::int64_t nv = 0, p = 0, f = 0, nin = 0, plan = 0;
  double coul_eps = 0.0;
  bool armature = false, columns = false;  // columns: the column-selection plan (else a basis)
  // the controller's workspace fields
  const double *s = nullptr, *kd = nullptr, *dq = nullptr, *ddqr = nullptr, *known = nullptr, *sel = nullptr,
               *bkn = nullptr;
  // the law's constants (the law workspace header)
  std::int64_t law = GLAW_GRADIENT, bodies = 0, viscous = 0, internal = 0;
  bool gamma_full = false, bounds = false, sat_aware = false, viscous_log = false, selection = false;
  double sigma = 0.0, deadzone = 0.0, viscous_gamma = 0.0, lf = 0.0, forgetting = 0.0, kbound = 0.0;
  // the law workspace's fields (constants and scratch)
  double *yp = nullptr, *tk = nullptr, *sl = nullptr, *g = nullptr, *t1 = nullptr, *t2 = nullptr;
  const double *gamma = nullptr, *center = nullptr, *lower = nullptr, *upper = nullptr, *satlim = nullptr;
  const double *bidx = nullptr, *bgam = nullptr, *vidx = nullptr, *eb = nullptr, *pinv = nullptr;
  double *scratch = nullptr, *yf = nullptr;
  const double *baug = nullptr;
  double *ypm = nullptr, *ybm = nullptr, *ypa = nullptr, *yba = nullptr, *w = nullptr, *eps = nullptr;
  const double *weight = nullptr;
  double *psym = nullptr, *pw = nullptr;
  const double *csel = nullptr;
  double *tlaw = nullptr;
  const double *sup = nullptr, *grav = nullptr;
  double *sums = nullptr;  // (nv): P W^T's row sums (composite_rate's np.empty(n))
};

// P v with the symmetrized P of the controller `state` (estimates, filters, P).
inline void composite_gain_times(const LawSlots &L, const double *state, const double *vector, double *out) {
  const std::int64_t n = L.nv, p = L.p;
  const std::int64_t gain = p + 2 * n * (p + 1) + n;
  for (std::int64_t a = 0; a < p; ++a) {
    double acc = 0.0;
    for (std::int64_t b = 0; b < p; ++b) acc += 0.5 * (state[gain + a * p + b] + state[gain + b * p + a]) * vector[b];
    out[a] = acc;
  }
}

// The law's current gain applied to `vector` (out = G v): Gamma v; the composite law's P(t) v;
// the natural gradient's gamma_b E^-1(J_b S J_b) per body and gamma_v (b^2) v on the viscous entries.
inline void gain_times(const LawSlots &L, const double *phi, const double *vector, double *out) {
  const std::int64_t p = L.p;
  if (L.law == GLAW_COMPOSITE) {
    composite_gain_times(L, phi, vector, out);
    return;
  }
  if (L.law == GLAW_GRADIENT) {
    const double *gam = L.gamma;
    if (!L.gamma_full) {
      for (std::int64_t a = 0; a < p; ++a) out[a] = gam[a * p + a] * vector[a];
    } else {
      for (std::int64_t a = 0; a < p; ++a) {
        double acc = 0.0;
        for (std::int64_t b = 0; b < p; ++b) acc += gam[a * p + b] * vector[b];
        out[a] = acc;
      }
    }
    return;
  }
  double *jm = L.scratch, *sm = L.scratch + 16, *xm = L.scratch + 32;
  const double *basis = L.eb, *pinv = L.pinv;
  for (std::int64_t body = 0; body < L.bodies; ++body) {
    const double *rows = L.bidx + 10 * body;
    for (int k = 0; k < 16; ++k) {  // J = sum_a theta_a E_a ; S from tr(E_a S) = v_a
      double acc_j = 0.0;
      double acc_s = 0.0;
      for (int a = 0; a < 10; ++a) {
        const std::int64_t idx = static_cast<std::int64_t>(rows[a]);
        acc_j += phi[idx] * basis[a * 16 + k];
        acc_s += pinv[k * 10 + a] * vector[idx];
      }
      jm[k] = acc_j;
      sm[k] = acc_s;
    }
    for (int i = 0; i < 4; ++i)  // X = (J S) J, into xm (J S first, then times J)
      for (int j = 0; j < 4; ++j) {
        double acc = 0.0;
        for (int c = 0; c < 4; ++c) acc += jm[i * 4 + c] * sm[c * 4 + j];
        xm[i * 4 + j] = acc;
      }
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        double acc = 0.0;
        for (int c = 0; c < 4; ++c) acc += xm[i * 4 + c] * jm[c * 4 + j];
        sm[i * 4 + j] = acc;  // S is free again: X = J S J
      }
    for (int i = 0; i < 4; ++i)  // symmetrized, as physical.from_pseudo_inertia does
      for (int j = 0; j < 4; ++j) xm[i * 4 + j] = 0.5 * (sm[i * 4 + j] + sm[j * 4 + i]);
    const double gamma = L.bgam[body];
    for (int a = 0; a < 10; ++a) {
      double acc = 0.0;
      for (int k = 0; k < 16; ++k) acc += xm[k] * pinv[k * 10 + a];
      out[static_cast<std::int64_t>(rows[a])] = gamma * acc;
    }
  }
  for (std::int64_t v = 0; v < L.viscous; ++v) {
    const std::int64_t a = static_cast<std::int64_t>(L.vidx[v]);
    const double scale = L.viscous_log ? L.viscous_gamma * (phi[a] * phi[a]) : L.viscous_gamma;
    out[a] = scale * vector[a];
  }
}

// The composite law's rate [d phi_hat/dt, d(Y_pf, Y_bf, tau_f, P)/dt] (Composite.rate_context_into's order).
inline void composite_rate(const LawSlots &L, const double *state, double *rate) {
  const std::int64_t n = L.nv, p = L.p, nin = L.nin;
  const std::int64_t q1 = p + 1;
  const std::int64_t ypf = p, ybf = p + n * q1, tauf = p + 2 * n * q1, gain = p + 2 * n * q1 + n;
  const double lf = L.lf;
  const bool viscous = L.f > nin;
  for (std::int64_t i = 0; i < n; ++i) {  // augmented regressors [Y P_phi | Y theta_k], W, the prediction error
    for (std::int64_t a = 0; a < q1; ++a) {
      double acc_p = 0.0;
      double acc_b = 0.0;
      if (L.selection && a < p) {  // a column selection: P_phi picks column c of the full regressor
        const std::int64_t c = static_cast<std::int64_t>(L.csel[a]);
        if (c < nin) {
          acc_p = L.ypm[i * nin + c];
          acc_b = L.ybm[i * nin + c];
        } else if (c == nin + i) {  // this joint's viscous column
          acc_b = L.dq[i];
        }
      } else {
        for (std::int64_t c = 0; c < nin; ++c) {
          acc_p += L.ypm[i * nin + c] * L.baug[c * q1 + a];
          acc_b += L.ybm[i * nin + c] * L.baug[c * q1 + a];
        }
        if (viscous) acc_b += L.dq[i] * L.baug[(nin + i) * q1 + a];
      }
      L.ypa[i * q1 + a] = acc_p;
      L.yba[i * q1 + a] = acc_b;
      L.w[i * q1 + a] = lf * (acc_p - state[ypf + i * q1 + a]) + state[ybf + i * q1 + a];
    }
    double acc = 0.0;
    for (std::int64_t a = 0; a < p; ++a) acc += L.w[i * q1 + a] * state[a];
    L.eps[i] = (acc + L.w[i * q1 + p]) - state[tauf + i];
  }
  const double *gain_state = state + gain;
  double *sym = L.psym;
  for (std::int64_t a = 0; a < p; ++a)  // the symmetrized P (upper triangle, mirrored)
    for (std::int64_t b = a; b < p; ++b) {
      const double value = 0.5 * (gain_state[a * p + b] + gain_state[b * p + a]);
      sym[a * p + b] = value;
      sym[b * p + a] = value;
    }
  double *gvec = L.g;
  for (std::int64_t a = 0; a < p; ++a) {  // g = (Y P)^T s + W^T (R eps)
    double acc_s = 0.0;
    double acc_e = 0.0;
    for (std::int64_t i = 0; i < n; ++i) {
      acc_s += L.yp[i * p + a] * L.sl[i];
      acc_e += L.w[i * q1 + a] * (L.weight[i] * L.eps[i]);
    }
    gvec[a] = acc_s + acc_e;
  }
  const double *wmat = L.w;
  double *pwm = L.pw, *sums = L.sums;
  for (std::int64_t a = 0; a < p; ++a) {  // rate = -P g and P W^T, one pass over each row of P
    const std::int64_t row = a * p;
    double acc = 0.0;
    for (std::int64_t i = 0; i < n; ++i) sums[i] = 0.0;
    for (std::int64_t b = 0; b < p; ++b) {
      const double pab = sym[row + b];
      acc += pab * gvec[b];
      for (std::int64_t i = 0; i < n; ++i) sums[i] += pab * wmat[i * q1 + b];
    }
    rate[a] = -acc;
    for (std::int64_t i = 0; i < n; ++i) pwm[a * n + i] = sums[i];
  }
  for (std::int64_t i = 0; i < n; ++i) {  // the filters
    for (std::int64_t a = 0; a < q1; ++a) {
      rate[ypf + i * q1 + a] = lf * (L.ypa[i * q1 + a] - state[ypf + i * q1 + a]);
      rate[ybf + i * q1 + a] = lf * (L.yba[i * q1 + a] - state[ybf + i * q1 + a]);
    }
    rate[tauf + i] = lf * (L.tlaw[i] - state[tauf + i]);
  }
  const double forgetting = L.forgetting;
  double lam = 0.0;
  if (forgetting > 0.0) {
    double norm = 0.0;
    for (std::int64_t a = 0; a < p * p; ++a) norm += L.psym[a] * L.psym[a];
    lam = forgetting * std::max(0.0, 1.0 - std::sqrt(norm) / L.kbound);
  }
  const double *weights = L.weight;
  for (std::int64_t a = 0; a < p; ++a)  // symmetric: the upper triangle, mirrored
    for (std::int64_t b = a; b < p; ++b) {
      double acc = 0.0;
      for (std::int64_t i = 0; i < n; ++i) acc += (pwm[a * n + i] * weights[i]) * pwm[b * n + i];
      double value = -acc;
      if (forgetting > 0.0) value += lam * sym[a * p + b];
      rate[gain + a * p + b] = value;
      rate[gain + b * p + a] = value;
    }
}

// tau = Y P phi_hat + Y theta_k - K_D s and the modified law's rate (SlotineLi._general_rate's
// order): dead-zoned s, zeroed on saturated joints; the law's rate -G (Y P)^T s (the composite
// law's with its internal states' rates); sigma-modification -sigma G (phi_hat - phi_0);
// parameter bounds. `phi` and `rate`: the controller's state and its rate (estimates first).
inline void law_terms(const LawSlots &L, const double *phi, double *tau, double *rate) {
  const std::int64_t n = L.nv, p = L.p;
  for (std::int64_t i = 0; i < n; ++i) {
    double acc = 0.0;
    for (std::int64_t a = 0; a < p; ++a) acc += L.yp[i * p + a] * phi[a];
    acc += L.tk[i];
    double feedback = 0.0;
    for (std::int64_t j = 0; j < n; ++j) feedback += L.kd[i * n + j] * L.s[j];
    tau[i] = acc - feedback;
  }
  const double deadzone = L.deadzone;
  double factor = 1.0;
  if (deadzone > 0.0) {
    double norm = 0.0;
    for (std::int64_t i = 0; i < n; ++i) norm += L.s[i] * L.s[i];
    norm = std::sqrt(norm);
    factor = norm <= deadzone ? 0.0 : 1.0 - deadzone / norm;
  }
  for (std::int64_t i = 0; i < n; ++i) L.sl[i] = deadzone > 0.0 ? L.s[i] * factor : L.s[i];
  if (L.sat_aware) {
    for (std::int64_t i = 0; i < n; ++i)
      if (std::fabs(tau[i]) >= L.satlim[i]) L.sl[i] = 0.0;
  }
  if (L.law == GLAW_COMPOSITE) {  // fed the torque the plant receives as far as the controller knows
    for (std::int64_t i = 0; i < n; ++i) {
      double value = tau[i];
      if (L.sat_aware) {
        const double limit = L.satlim[i];
        value = value > limit ? limit : value < -limit ? -limit : value;
      }
      L.tlaw[i] = value;
    }
    composite_rate(L, phi, rate);
  } else {
    double *g = L.g;
    for (std::int64_t a = 0; a < p; ++a) {
      double acc = 0.0;
      for (std::int64_t i = 0; i < n; ++i) acc += L.yp[i * p + a] * L.sl[i];
      g[a] = acc;
    }
    gain_times(L, phi, g, rate);
    for (std::int64_t a = 0; a < p; ++a) rate[a] = -rate[a];
  }
  const double sigma = L.sigma;
  if (sigma > 0.0) {
    for (std::int64_t a = 0; a < p; ++a) L.t1[a] = phi[a] - L.center[a];
    gain_times(L, phi, L.t1, L.t2);
    for (std::int64_t a = 0; a < p; ++a) rate[a] -= sigma * L.t2[a];
  }
  if (L.bounds) {
    for (std::int64_t a = 0; a < p; ++a)
      if ((phi[a] >= L.upper[a] && rate[a] > 0.0) || (phi[a] <= L.lower[a] && rate[a] < 0.0)) rate[a] = 0.0;
  }
}

// Y P and Y theta_k from the two polarized regressors (y1, y2: nv x cols, row-major; full Y row by row).
inline void adapted_regressor(const LawSlots &L, const double *y1, const double *y2, std::int64_t cols) {
  const std::int64_t n = L.nv, p = L.p, f = L.f, nin = L.nin;
  for (std::int64_t i = 0; i < n; ++i) {
    double *row = L.yf + i * f;
    for (std::int64_t c = 0; c < nin; ++c) row[c] = 2.0 * y1[i * cols + c] - y2[i * cols + c];
    for (std::int64_t c = nin; c < f; ++c) row[c] = 0.0;
    std::int64_t col = nin + i;  // per-joint blocks: viscous (measured dq), Coulomb tanh(dq/eps), armature
    row[col] = L.dq[i];
    if (L.coul_eps > 0.0) {
      col += n;
      row[col] = std::tanh(L.dq[i] / L.coul_eps);
    }
    if (L.armature) {
      col += n;
      row[col] = L.ddqr[i];
    }
    double acc = 0.0;
    for (std::int64_t c = 0; c < f; ++c) acc += row[c] * L.known[c];
    L.tk[i] = acc;
    if (L.columns) {
      for (std::int64_t a = 0; a < p; ++a) L.yp[i * p + a] = row[static_cast<std::int64_t>(L.sel[a])];
    } else {
      for (std::int64_t a = 0; a < p; ++a) {
        double sum = 0.0;
        for (std::int64_t c = 0; c < f; ++c) sum += row[c] * L.sel[c * p + a];
        L.yp[i * p + a] = sum;
      }
    }
  }
}

// The same for one adapted body: Y P = J^T (2 A1 - A2), known part 2 t1 - t2 + B_k dq
// (a1, a2: 6 x 10; jac: 6 x nv; row-major).
inline void adapted_body(const LawSlots &L, const double *t1, const double *a1, const double *t2, const double *a2,
                         const double *jac) {
  const std::int64_t n = L.nv, p = L.p;
  for (std::int64_t i = 0; i < n; ++i) {
    for (std::int64_t c = 0; c < p; ++c) {
      double acc = 0.0;
      for (int r = 0; r < 6; ++r) acc += jac[r * n + i] * (2.0 * a1[r * 10 + c] - a2[r * 10 + c]);
      L.yp[i * p + c] = acc;
    }
    L.tk[i] = (2.0 * t1[i] - t2[i]) + L.bkn[i] * L.dq[i];
  }
}

// -- the composite law's momentum regressors ------------------------------------------------------

// The ten coefficients of a^T I(theta) v (theta in Pinocchio's order) into out.
inline void pairing(const double *a, const double *v, double *out) {
  out[0] = a[0] * v[0] + a[1] * v[1] + a[2] * v[2];
  out[1] = (a[1] * v[5] - a[2] * v[4]) + (v[1] * a[5] - v[2] * a[4]);
  out[2] = (a[2] * v[3] - a[0] * v[5]) + (v[2] * a[3] - v[0] * a[5]);
  out[3] = (a[0] * v[4] - a[1] * v[3]) + (v[0] * a[4] - v[1] * a[3]);
  out[4] = a[3] * v[3];
  out[5] = a[3] * v[4] + a[4] * v[3];
  out[6] = a[4] * v[4];
  out[7] = a[3] * v[5] + a[5] * v[3];
  out[8] = a[4] * v[5] + a[5] * v[4];
  out[9] = a[5] * v[5];
}

// A placement as the 4 x 4 homogeneous matrix's entries h(i, j) (i, j < 3: rotation; column 3: translation).
struct Placement {
  const double *rotation;     // 3 x 3, column-major (Eigen's default)
  const double *translation;  // 3
  double h(int i, int j) const { return j == 3 ? translation[i] : rotation[j * 3 + i]; }
};

// The motion `motion` (world axes, at the world origin) in the frame of placement `h`.
inline void act_inv(const Placement &h, const double *motion, double *out) {
  // linear: R^T (nu - p x w); angular: R^T w
  const double d0 = motion[0] - (h.h(1, 3) * motion[5] - h.h(2, 3) * motion[4]);
  const double d1 = motion[1] - (h.h(2, 3) * motion[3] - h.h(0, 3) * motion[5]);
  const double d2 = motion[2] - (h.h(0, 3) * motion[4] - h.h(1, 3) * motion[3]);
  for (int i = 0; i < 3; ++i) {
    out[i] = h.h(0, i) * d0 + h.h(1, i) * d1 + h.h(2, i) * d2;
    out[3 + i] = h.h(0, i) * motion[3] + h.h(1, i) * motion[4] + h.h(2, i) * motion[5];
  }
}

// Every body's columns of Y_p and Y_b = Y_g - Y_{C^T} (momentum regressors). `jac`, `djac`:
// Pinocchio's data.J, data.dJ (6 x nv, column-major, world axes) after
// computeJointJacobiansTimeVariation; `placements`: each body's oMi (bodies of joints 1 ..).
inline void momentum_regressors(const LawSlots &L, const double *jac, const double *djac,
                                const Placement *placements, std::int64_t bodies) {
  const std::int64_t n = L.nv, nin = L.nin;
  double *a = L.scratch, *a_ct = L.scratch + 6, *v = L.scratch + 12, *a_g = L.scratch + 18;
  double *row = L.scratch + 24, *world = L.scratch + 34;
  for (std::int64_t body = 0; body < bodies; ++body) {
    const Placement &h = placements[body];
    for (int r = 0; r < 6; ++r) {  // the body's velocity: X^-1 (sum of its supporting joints' J^0_k dq_k)
      double acc = 0.0;
      for (std::int64_t k = 0; k < n; ++k)
        if (L.sup[body * n + k] != 0.0) acc += jac[k * 6 + r] * L.dq[k];
      world[r] = acc;
    }
    act_inv(h, world, v);
    for (int i = 0; i < 3; ++i) {  // gravity motion in body axes: R^T (-g)
      double acc = 0.0;
      for (int j = 0; j < 3; ++j) acc += h.h(j, i) * L.grav[j];
      a_g[i] = acc;
      a_g[3 + i] = 0.0;
    }
    const std::int64_t column = 10 * body;
    for (std::int64_t k = 0; k < n; ++k) {
      const std::int64_t base = k * nin + column;
      if (L.sup[body * n + k] == 0.0) {
        for (int c = 0; c < 10; ++c) {
          L.ypm[base + c] = 0.0;
          L.ybm[base + c] = 0.0;
        }
        continue;
      }
      act_inv(h, jac + 6 * k, a);
      act_inv(h, djac + 6 * k, a_ct);
      pairing(a, v, L.ypm + base);
      pairing(a, a_g, L.ybm + base);
      pairing(a_ct, v, row);
      for (int c = 0; c < 10; ++c) L.ybm[base + c] -= row[c];
    }
  }
}

}  // namespace adaptrack
