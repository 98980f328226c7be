// The native engine's general loop: the modified laws (adaptrack/laws.hpp) and the realistic
// plant (sensor noise, torque noise and saturation) in the continuous RK4 mode and in the sampled
// one (the law at the samples, the controller's states advanced by Euler over the period, ZOH).
//
// The stage and step glue of the loop (the reference engine's continuous_loop / sampled_loop,
// adaptrack.engines.reference, with the workspaces of adaptrack.engines.compiled_laws.GeneralLoop),
// chunk by chunk as GeneralLoop.run_rk4 / run_sampled drive it. Included by _native.cpp inside its anonymous
// namespace, after the workspace layout (Header, Field, at), plant_effort, plant_pre, Table,
// Logs, Noise and Run it uses; the law workspace's layout (adaptrack.engines.compiled_layout's L_* and
// Q_*) is below, checked at load through adaptrack_law_layout.

#pragma once

#include <vector>

#include "adaptrack/laws.hpp"  // (included by _native.cpp first, outside the anonymous namespace)


// The law workspace: header slots and field offsets (adaptrack.engines.compiled_layout.LawLayout).
enum LawHeader : int {
  L_LAW, L_GAMMA_FULL, L_SIGMA, L_DEADZONE, L_BOUNDS, L_SAT_AWARE, L_NB, L_NVISC, L_VGAMMA, L_VLOG, L_NI, L_LF,
  L_FORGET, L_KBOUND, L_CSEL,
};
enum LawField : int {
  Q_YP = 15, Q_TK, Q_SL, Q_G, Q_T1, Q_T2, Q_GAMMA, Q_CENTER, Q_LOWER, Q_UPPER, Q_SATLIM, Q_TCMD0, Q_TAPP0, Q_BIDX,
  Q_BGAM, Q_VIDX, Q_EB, Q_PINV, Q_M, Q_YF, Q_BAUG, Q_YPM, Q_YBM, Q_YPA, Q_YBA, Q_W, Q_EPS, Q_R, Q_PSYM, Q_PW,
  Q_CSEL, Q_TLAW, Q_PEND, Q_RATE, Q_SUP, Q_GRAV, LAW_HEADER,
};

// The typed view of both workspaces the law reads (pointers resolved once per call).
adaptrack::LawSlots law_slots_of(double *ws, double *lw, std::vector<double> &sums) {
  adaptrack::LawSlots L;
  L.nv = at(ws, H_NV), L.p = at(ws, H_P), L.f = at(ws, H_F), L.nin = at(ws, H_NIN), L.plan = at(ws, H_PLAN);
  L.coul_eps = ws[H_COUL_EPS];
  L.armature = at(ws, H_ARMATURE) != 0;
  L.columns = L.plan == adaptrack::PLAN_COLUMNS;
  L.s = ws + at(ws, O_S), L.kd = ws + at(ws, O_KD), L.dq = ws + at(ws, O_DQ), L.ddqr = ws + at(ws, O_DDQR);
  L.known = ws + at(ws, O_KNOWN), L.sel = ws + at(ws, O_SEL), L.bkn = ws + at(ws, O_BKN);
  L.law = at(lw, L_LAW), L.bodies = at(lw, L_NB), L.viscous = at(lw, L_NVISC), L.internal = at(lw, L_NI);
  L.gamma_full = at(lw, L_GAMMA_FULL) != 0, L.bounds = at(lw, L_BOUNDS) != 0, L.sat_aware = at(lw, L_SAT_AWARE) != 0;
  L.viscous_log = at(lw, L_VLOG) != 0, L.selection = at(lw, L_CSEL) != 0;
  L.sigma = lw[L_SIGMA], L.deadzone = lw[L_DEADZONE], L.viscous_gamma = lw[L_VGAMMA], L.lf = lw[L_LF];
  L.forgetting = lw[L_FORGET], L.kbound = lw[L_KBOUND];
  auto f = [lw](int slot) { return lw + at(lw, slot); };
  L.yp = f(Q_YP), L.tk = f(Q_TK), L.sl = f(Q_SL), L.g = f(Q_G), L.t1 = f(Q_T1), L.t2 = f(Q_T2);
  L.gamma = f(Q_GAMMA), L.center = f(Q_CENTER), L.lower = f(Q_LOWER), L.upper = f(Q_UPPER), L.satlim = f(Q_SATLIM);
  L.bidx = f(Q_BIDX), L.bgam = f(Q_BGAM), L.vidx = f(Q_VIDX), L.eb = f(Q_EB), L.pinv = f(Q_PINV);
  L.scratch = f(Q_M), L.yf = f(Q_YF), L.baug = f(Q_BAUG), L.ypm = f(Q_YPM), L.ybm = f(Q_YBM);
  L.ypa = f(Q_YPA), L.yba = f(Q_YBA), L.w = f(Q_W), L.eps = f(Q_EPS), L.weight = f(Q_R), L.psym = f(Q_PSYM);
  L.pw = f(Q_PW), L.csel = f(Q_CSEL), L.tlaw = f(Q_TLAW), L.sup = f(Q_SUP), L.grav = f(Q_GRAV);
  sums.assign(static_cast<std::size_t>(L.nv), 0.0);
  L.sums = sums.data();
  return L;
}

// The composite law's kinematics on its own model and data (the controller's model): per stage
// computeJointJacobiansTimeVariation at the measurement, then the momentum regressors.
struct Momentum {
  const Model *model = nullptr;
  Data *data = nullptr;
  std::vector<adaptrack::Placement> placements;

  explicit Momentum(const void *const *pair) {
    if (pair == nullptr) return;
    model = static_cast<const Model *>(pair[0]);
    data = static_cast<Data *>(const_cast<void *>(pair[1]));
    for (int joint = 1; joint < model->njoints; ++joint) {
      const auto &placement = data->oMi[joint];
      placements.push_back({placement.rotation().data(), placement.translation().data()});
    }
  }

  void stage(const adaptrack::LawSlots &L, const double *mq, const double *mdq) {
    if (model == nullptr) return;
    pin::jacobians_time_variation(*model, *data, mq, mdq);
    adaptrack::momentum_regressors(L, data->J.data(), data->dJ.data(), placements.data(),
                                   static_cast<i64>(placements.size()));
  }
};

// The adapted regressor Y P and the known torque from the plan's last calls.
void adapted_terms(const adaptrack::LawSlots &L, const adaptrack::Plan &plan) {
  if (plan.plan == PLAN_BODY)
    adaptrack::adapted_body(L, plan.t1.data(), plan.a1.data(), plan.t2.data(), plan.a2.data(), plan.jac.data());
  else
    adaptrack::adapted_regressor(L, plan.y1.data(), plan.y2.data(), plan.cols);
}

// The applied torque sat(tau_cmd (1 + sigma xi)) into O_TAPP (the factor row `factor`, or none).
void applied_torque(double *ws, const double *factor) {
  const i64 n = at(ws, H_NV);
  const i64 tcmd = at(ws, O_TAU), tapp = at(ws, O_TAPP), lim = at(ws, O_LIM);
  const i64 saturate = at(ws, H_SATURATION);
  for (i64 j = 0; j < n; ++j) {
    double value = ws[tcmd + j];
    if (factor != nullptr) value = value * factor[j];
    if (saturate) {
      if (value > ws[lim + j])
        value = ws[lim + j];
      else if (value < -ws[lim + j])
        value = -ws[lim + j];
    }
    ws[tapp + j] = value;
  }
}

// Stage state x + c dt k_{stage-1} (storing the previous stage's ABA result), the measurement
// (state + the step's noise) into O_MQ / O_MDQ, then the errors (general_pre).
void general_pre(double *ws, double *lw, const Table &table, const double *ddq, const Noise &noise, i64 k,
                 int stage) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p + at(lw, L_NI);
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
  const i64 mq = at(ws, O_MQ), mdq = at(ws, O_MDQ);
  for (i64 j = 0; j < n; ++j) {
    ws[mq + j] = noise.q != nullptr ? ws[xs + j] + noise.q[k * n + j] : ws[xs + j];
    ws[mdq + j] = noise.dq != nullptr ? ws[xs + n + j] + noise.dq[k * n + j] : ws[xs + n + j];
  }
  const double *r = table.row(row);
  adaptrack::reference(slots_of(ws), ws + mq, ws + mdq, r, r + n, r + 2 * n);
}

// The dq slope, the applied torque and ABA's input at the true dq (_general_close).
void general_close(double *ws, double *lw, const Noise &noise, i64 k, int stage) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p + at(lw, L_NI);
  const i64 xs = at(ws, O_XS), kc = at(ws, O_K) + stage * m, tcmd = at(ws, O_TAU), tapp = at(ws, O_TAPP);
  for (i64 i = 0; i < n; ++i) ws[kc + i] = ws[xs + n + i];
  applied_torque(ws, noise.tau != nullptr ? noise.tau + k * n : nullptr);
  if (stage == 0) {
    const i64 c0 = at(lw, Q_TCMD0), a0 = at(lw, Q_TAPP0);
    for (i64 i = 0; i < n; ++i) {
      lw[c0 + i] = ws[tcmd + i];
      lw[a0 + i] = ws[tapp + i];
    }
  }
  plant_effort(ws, ws + xs + n, ws + tapp);
}

// Close step k-1 (RK4 combination, logs of x_k and of step k-1's applied and commanded torques)
// and open step k; false when x_k or that command is not finite or beyond the bound (general_step).
bool general_step(double *ws, double *lw, const Table &table, const double *ddq, const Logs &logs,
                  const Noise &noise, i64 k) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p + at(lw, L_NI);
  const i64 x = at(ws, O_X), k1 = at(ws, O_K);
  const double bound = ws[H_BOUND];
  bool ok = true;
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
      ok = ok && std::isfinite(value) && std::fabs(value) <= bound;
    }
    const i64 c0 = at(lw, Q_TCMD0), a0 = at(lw, Q_TAPP0);
    for (i64 i = 0; i < n; ++i) {
      logs.torques[(k - 1) * n + i] = lw[a0 + i];
      logs.commands[(k - 1) * n + i] = lw[c0 + i];
      ok = ok && std::isfinite(lw[c0 + i]) && std::fabs(lw[c0 + i]) <= bound;
    }
  }
  if (ok && k < logs.rows - 1) general_pre(ws, lw, table, ddq, noise, k, 0);
  return ok;
}

// Close step k-1 (plant RK4; at a sample boundary the controller's pending states, estimates and
// law states alike; logs; bound check), then open step k: at a control instant the measurement
// and the errors, else plant stage 0 (general_sampled_step).
bool general_sampled_step(double *ws, double *lw, const Table &table, const double *ddq, const Logs &logs,
                          const Noise &noise, i64 k, bool control) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p + at(lw, L_NI);
  const i64 stride = 2 * n + p;  // the RK4 slopes' stride of plant_pre
  const i64 x = at(ws, O_X), k1 = at(ws, O_K);
  const double bound = ws[H_BOUND];
  bool ok = true;
  if (k > 0) {
    const i64 k2 = k1 + stride, k3 = k1 + 2 * stride, k4 = k1 + 3 * stride;
    for (i64 i = 0; i < n; ++i) ws[k4 + n + i] = ddq[i];
    const double sixth = ws[H_DT] / 6.0;
    for (i64 i = 0; i < 2 * n; ++i) {
      double acc = ws[k1 + i] + ws[k2 + i] * 2.0;
      acc += ws[k3 + i] * 2.0;
      acc += ws[k4 + i];
      acc *= sixth;
      ws[x + i] = ws[x + i] + acc;
    }
    if (control) {  // k is a sample instant: the states computed at the last one take effect
      const i64 pend = at(lw, Q_PEND);
      for (i64 a = 0; a < m - 2 * n; ++a) ws[x + 2 * n + a] = lw[pend + a];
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
    adaptrack::reference(slots_of(ws), ws + mq, ws + mdq, r, r + n, r + 2 * n);
  } else {
    plant_pre(ws, ddq, 0);
  }
  return ok;
}

// After the law: the pending Euler update x + T rate, the applied torque, plant stage 0
// (_general_sampled_close).
void general_sampled_close(double *ws, double *lw, const Noise &noise, i64 i) {
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 x = at(ws, O_X), pend = at(lw, Q_PEND), rate = at(lw, Q_RATE);
  adaptrack::euler_update(p + at(lw, L_NI), ws + x + 2 * n, lw + rate, ws[H_PERIOD], lw + pend);
  applied_torque(ws, noise.tau != nullptr ? noise.tau + i * n : nullptr);
  plant_pre(ws, ws + at(ws, O_TAPP), 0);  // (ddq is not read at stage 0)
}

// The continuous general loop, steps start .. stop - 1 (GeneralLoop.run_rk4's): per stage the
// plan's calls at the measurement, the composite law's kinematics, the law, ABA at the true state.
i64 general_rk4(double *ws, double *lw, const Table &tab, const Logs &logs, const Noise &noise, Run &run,
                Momentum &momentum, double *ddq, i64 start, i64 stop) {
  std::vector<double> sums;
  const adaptrack::LawSlots L = law_slots_of(ws, lw, sums);
  const i64 n = at(ws, H_NV), p = at(ws, H_P);
  const i64 m = 2 * n + p + at(lw, L_NI);
  double *xs = ws + at(ws, O_XS);
  const double *q = xs, *dq = xs + n;
  const double *mq = ws + at(ws, O_MQ), *mdq = ws + at(ws, O_MDQ);
  const double *v1 = ws + at(ws, O_V1), *v2 = ws + at(ws, O_V2), *a = ws + at(ws, O_DDQR);
  const double *effort = ws + at(ws, O_EFF);
  double *tau = ws + at(ws, O_TAU);
  i64 phase = run.phase_at(start, 0);
  for (i64 k = start; k < stop; ++k) {
    phase = run.phase_at(k, phase);
    if (!general_step(ws, lw, tab, ddq, logs, noise, k)) return k - 1;
    if (k == logs.rows - 1) break;
    const Model &pm = run.plant_model(phase);
    Data &pd = run.plant_data(phase);
    for (int stage = 0; stage < 4; ++stage) {
      if (stage > 0) general_pre(ws, lw, tab, ddq, noise, k, stage);
      run.plan.calls(mq, v1, v2, a);
      momentum.stage(L, mq, mdq);
      adapted_terms(L, run.plan);
      const i64 kc = at(ws, O_K) + stage * m;
      adaptrack::law_terms(L, xs + 2 * n, tau, ws + kc + 2 * n);
      general_close(ws, lw, noise, k, stage);
      call_aba(pm, pd, q, dq, effort, ddq);
    }
  }
  return -1;
}

// The sampled general loop, steps start .. stop - 1 (GeneralLoop.run_sampled's): the law every
// `control_steps` steps at the measurement, Euler over the period, the torque held; plant RK4.
i64 general_sampled(double *ws, double *lw, const Table &tab, const Logs &logs, const Noise &noise, Run &run,
                    Momentum &momentum, i64 control_steps, double *ddq, i64 start, i64 stop) {
  std::vector<double> sums;
  const adaptrack::LawSlots L = law_slots_of(ws, lw, sums);
  const i64 n = at(ws, H_NV);
  double *xs = ws + at(ws, O_XS);
  const double *q = xs, *dq = xs + n;
  const double *mq = ws + at(ws, O_MQ), *mdq = ws + at(ws, O_MDQ);
  const double *v1 = ws + at(ws, O_V1), *v2 = ws + at(ws, O_V2), *a = ws + at(ws, O_DDQR);
  const double *effort = ws + at(ws, O_EFF);
  double *x = ws + at(ws, O_X);
  double *tau = ws + at(ws, O_TAU), *rate = lw + at(lw, Q_RATE);
  i64 phase = run.phase_at(start, 0);
  for (i64 k = start; k < stop; ++k) {
    phase = run.phase_at(k, phase);
    const bool sample = k % control_steps == 0;
    if (!general_sampled_step(ws, lw, tab, ddq, logs, noise, k, sample)) return k - 1;
    if (k == logs.rows - 1) break;
    if (sample) {
      run.plan.calls(mq, v1, v2, a);
      momentum.stage(L, mq, mdq);
      adapted_terms(L, run.plan);
      adaptrack::law_terms(L, x + 2 * n, tau, rate);
      general_sampled_close(ws, lw, noise, k / control_steps);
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
  return -1;
}
