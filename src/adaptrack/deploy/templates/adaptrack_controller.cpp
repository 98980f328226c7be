// adaptrack's exported controller library (written by `adaptrack export`; docs/deploy.md).
//
// adaptrack_create reads controller.dat (the models, gains, law, estimates, trajectory and safety
// options of one controller), builds the Pinocchio models and allocates every buffer; the step
// then runs adaptrack/controller.hpp — the same per-sample update as the simulator's native
// engine — on those buffers, allocating nothing. No exception leaves this file.

#include "adaptrack_controller.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "adaptrack/controller.hpp"

namespace {

using adaptrack::i64;
using Model = pinocchio::Model;
using Data = pinocchio::Data;

// -- the data file ---------------------------------------------------------------------------------

struct Entries {
  std::map<std::string, std::vector<std::string>> values;
  std::string where;

  bool has(const std::string &key) const { return values.count(key) != 0; }

  const std::vector<std::string> &raw(const std::string &key) const {
    auto it = values.find(key);
    if (it == values.end()) throw std::runtime_error(where + ": missing key '" + key + "'");
    return it->second;
  }

  std::string word(const std::string &key) const {
    const auto &v = raw(key);
    if (v.size() != 1) throw std::runtime_error(where + ": '" + key + "' must be one word");
    return v[0];
  }

  std::vector<double> numbers(const std::string &key, i64 expected = -1) const {
    const auto &v = raw(key);
    if (v.empty()) throw std::runtime_error(where + ": '" + key + "' has no count");
    const i64 count = std::strtoll(v[0].c_str(), nullptr, 10);
    if (count < 0 || static_cast<i64>(v.size()) != count + 1)
      throw std::runtime_error(where + ": '" + key + "' says " + v[0] + " values, has " + std::to_string(v.size() - 1));
    if (expected >= 0 && count != expected)
      throw std::runtime_error(where + ": '" + key + "' has " + std::to_string(count) + " values, expected " +
                               std::to_string(expected));
    std::vector<double> out(count);
    for (i64 i = 0; i < count; ++i) {
      char *end = nullptr;
      out[i] = std::strtod(v[i + 1].c_str(), &end);
      if (end == v[i + 1].c_str() || *end != '\0')
        throw std::runtime_error(where + ": '" + key + "' value '" + v[i + 1] + "' is not a number");
    }
    return out;
  }

  std::vector<i64> integers(const std::string &key, i64 expected = -1) const {
    std::vector<double> d = numbers(key, expected);
    std::vector<i64> out(d.size());
    for (size_t i = 0; i < d.size(); ++i) out[i] = static_cast<i64>(d[i]);
    return out;
  }

  double number(const std::string &key) const { return numbers(key, 1)[0]; }
  i64 integer(const std::string &key) const { return integers(key, 1)[0]; }
};

struct DataFile {
  Entries top;
  std::vector<std::pair<std::string, Entries>> models;       // name, entries
  std::vector<std::pair<std::string, Entries>> controllers;  // name, entries
};

DataFile read_data(const char *path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(std::string(path) + ": cannot be read");
  DataFile file;
  file.top.where = path;
  std::string line;
  if (!std::getline(in, line) || line.rfind("adaptrack-controller 1", 0) != 0)
    throw std::runtime_error(std::string(path) + ": not an adaptrack controller data file (format 1)");
  Entries *current = &file.top;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    std::istringstream tokens(line);
    std::string key;
    if (!(tokens >> key)) continue;
    if (key == "begin") {
      std::string kind, name;
      tokens >> kind >> name;
      auto &list = kind == "model" ? file.models : file.controllers;
      if ((kind != "model" && kind != "controller") || name.empty())
        throw std::runtime_error(std::string(path) + ":" + std::to_string(number) + ": bad section");
      list.emplace_back(name, Entries{});
      current = &list.back().second;
      current->where = std::string(path) + ": " + kind + " " + name;
      continue;
    }
    if (key == "end") {
      current = &file.top;
      continue;
    }
    std::vector<std::string> values;
    std::string token;
    while (tokens >> token) values.push_back(token);
    current->values[key] = values;
  }
  return file;
}

// -- the models --------------------------------------------------------------------------------------

struct ModelBox {
  std::unique_ptr<Model> model;
  std::unique_ptr<Data> data;
  std::vector<double> damping;
};

ModelBox build_model(const Entries &e) {
  ModelBox box;
  box.model.reset(new Model());
  Model &m = *box.model;
  const std::vector<i64> parents = e.integers("parents");
  const i64 joints = static_cast<i64>(parents.size());
  const std::vector<i64> types = e.integers("joint_types", joints);
  const std::vector<double> axes = e.numbers("joint_axes", 3 * joints);
  const std::vector<double> placements = e.numbers("placements", 12 * joints);
  const std::vector<double> inertias = e.numbers("inertias", 10 * joints);
  for (i64 j = 0; j < joints; ++j) {
    const double *P = placements.data() + 12 * j;
    Eigen::Matrix3d R;
    R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
    const pinocchio::SE3 placement(R, Eigen::Vector3d(P[9], P[10], P[11]));
    const Eigen::Vector3d axis(axes[3 * j], axes[3 * j + 1], axes[3 * j + 2]);
    const std::string name = "joint_" + std::to_string(j + 1);
    const auto parent = static_cast<pinocchio::JointIndex>(parents[j]);
    switch (types[j]) {
      case 0: m.addJoint(parent, pinocchio::JointModelRX(), placement, name); break;
      case 1: m.addJoint(parent, pinocchio::JointModelRY(), placement, name); break;
      case 2: m.addJoint(parent, pinocchio::JointModelRZ(), placement, name); break;
      case 3: m.addJoint(parent, pinocchio::JointModelPX(), placement, name); break;
      case 4: m.addJoint(parent, pinocchio::JointModelPY(), placement, name); break;
      case 5: m.addJoint(parent, pinocchio::JointModelPZ(), placement, name); break;
      case 6: m.addJoint(parent, pinocchio::JointModelRevoluteUnaligned(axis), placement, name); break;
      case 7: m.addJoint(parent, pinocchio::JointModelPrismaticUnaligned(axis), placement, name); break;
      default: throw std::runtime_error(e.where + ": unknown joint type " + std::to_string(types[j]));
    }
    const double *I = inertias.data() + 10 * j;
    m.inertias[j + 1] = pinocchio::Inertia(I[0], Eigen::Vector3d(I[1], I[2], I[3]),
                                           pinocchio::Symmetric3(I[4], I[5], I[6], I[7], I[8], I[9]));
  }
  const i64 nv = m.nv;
  if (m.nq != nv || e.integer("nv") != nv) throw std::runtime_error(e.where + ": model sizes do not match");
  const std::vector<double> gravity = e.numbers("gravity", 6);
  m.gravity = pinocchio::Motion(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]),
                                Eigen::Vector3d(gravity[3], gravity[4], gravity[5]));
  auto vec = [&](const char *key) { const auto v = e.numbers(key, nv); return Eigen::Map<const Eigen::VectorXd>(v.data(), nv).eval(); };
  m.damping = vec("damping");
  m.friction = vec("friction");
  m.armature = vec("armature");
  m.effortLimit = vec("effort_limit");
  m.velocityLimit = vec("velocity_limit");
  m.lowerPositionLimit = vec("lower_position_limit");
  m.upperPositionLimit = vec("upper_position_limit");
  box.damping = e.numbers("damping", nv);
  box.data.reset(new Data(m));
  return box;
}

// -- the desired motion ------------------------------------------------------------------------------

enum TrajectoryKind { TRAJ_SINES, TRAJ_FOURIER, TRAJ_SETPOINT, TRAJ_EXTERNAL };

struct Trajectory {
  int kind = TRAJ_EXTERNAL;
  i64 nv = 0;
  std::vector<double> offsets;
  std::vector<i64> joint;                          // sines: per term
  std::vector<double> omega, phase, a, aw, aww;    // sines
  std::vector<double> wl, fa, fb;                  // fourier: (L), (nv x L) x 2
  std::vector<double> qs, qc, dc, ds, dds, ddc;    // fourier sums (nv each)

  void read(const Entries &e, i64 nv_) {
    nv = nv_;
    const std::string kind_ = e.word("trajectory");
    if (kind_ == "external") {
      kind = TRAJ_EXTERNAL;
      return;
    }
    offsets = e.numbers("offsets", nv);
    if (kind_ == "sines") {
      kind = TRAJ_SINES;
      joint = e.integers("term_joint");
      const i64 n = static_cast<i64>(joint.size());
      omega = e.numbers("term_omega", n), phase = e.numbers("term_phase", n), a = e.numbers("term_a", n);
      aw = e.numbers("term_aw", n), aww = e.numbers("term_aww", n);
      for (i64 j : joint)
        if (j < 0 || j >= nv) throw std::runtime_error(e.where + ": term_joint out of range");
    } else if (kind_ == "fourier") {
      kind = TRAJ_FOURIER;
      wl = e.numbers("fourier_wl");
      const i64 L = static_cast<i64>(wl.size());
      fa = e.numbers("fourier_a", nv * L), fb = e.numbers("fourier_b", nv * L);
      for (auto *v : {&qs, &qc, &dc, &ds, &dds, &ddc}) v->assign(nv, 0.0);
    } else if (kind_ == "setpoint") {
      kind = TRAJ_SETPOINT;
    } else {
      throw std::runtime_error(e.where + ": trajectory '" + kind_ + "' (allowed: sines, fourier, setpoint, external)");
    }
  }

  // q_d, dq_d, ddq_d at t (adaptrack.control.trajectories: the same operations in the same order).
  void evaluate(double t, double *q, double *dq, double *ddq) {
    for (i64 j = 0; j < nv; ++j) q[j] = offsets[j], dq[j] = 0.0, ddq[j] = 0.0;
    if (kind == TRAJ_SINES) {
      for (size_t i = 0; i < joint.size(); ++i) {
        const double arg = omega[i] * t + phase[i];
        const double s = std::sin(arg), c = std::cos(arg);
        const i64 j = joint[i];
        q[j] += a[i] * s;
        dq[j] += aw[i] * c;
        ddq[j] -= aww[i] * s;
      }
    } else if (kind == TRAJ_FOURIER) {
      const i64 L = static_cast<i64>(wl.size());
      for (i64 j = 0; j < nv; ++j) qs[j] = qc[j] = dc[j] = ds[j] = dds[j] = ddc[j] = 0.0;
      for (i64 l = 0; l < L; ++l) {
        const double arg = t * wl[l];
        const double s = std::sin(arg), c = std::cos(arg);
        for (i64 j = 0; j < nv; ++j) {
          const double aj = fa[j * L + l], bj = fb[j * L + l];
          qs[j] += (s / wl[l]) * aj;
          qc[j] += (c / wl[l]) * bj;
          dc[j] += c * aj;
          ds[j] += s * bj;
          dds[j] += (-s * wl[l]) * aj;
          ddc[j] += (c * wl[l]) * bj;
        }
      }
      for (i64 j = 0; j < nv; ++j) {
        q[j] = offsets[j] + qs[j] - qc[j];
        dq[j] = dc[j] + ds[j];
        ddq[j] = dds[j] + ddc[j];
      }
    }
  }
};

// -- one controller ------------------------------------------------------------------------------------

enum Form { FORM_SLOTINE_LI, FORM_FIXED_MODEL, FORM_COMPUTED_TORQUE, FORM_PD_GRAVITY, FORM_PD };

bool all_finite(const double *x, i64 n) {
  for (i64 i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

}  // namespace

struct adaptrack_controller {
  i64 nv = 0, p = 0;
  int form = FORM_PD;
  double period = 0.0;
  Trajectory trajectory;
  // safety
  bool clamp_effort = false, first_zero = false, safe_last = false;
  double rate_limit = 0.0, position_margin = 0.5, velocity_factor = 3.0;
  std::vector<double> effort, lower, upper, velocity;
  // models per phase
  std::vector<ModelBox> models;
  std::vector<double> phase_times;
  // Slotine-Li / fixed model
  adaptrack::Slots slots;
  std::vector<adaptrack::Plan> plans;  // one per phase
  adaptrack::PhysicalLaw physical;
  std::vector<i64> body_index, viscous_index;
  std::vector<double> lam, kd, gam, known, sel, bkn, e, de, dqm, s, dqr, ddqr, v1, v2, th, g, js, as;
  std::vector<double> body_gamma, basis, inverse;
  std::vector<double> phi0, phi, rate, next;
  bool saturation_aware = false;
  std::vector<double> torque_limits, s_masked;
  // baselines
  adaptrack::Baseline baseline;
  std::vector<double> kp, kv, acc, scratch;
  // step buffers
  std::vector<double> q_d, dq_d, ddq_d, tau, last;
  bool first = true;

  i64 phase_at(double t) const {
    i64 phase = 0;
    while (phase + 1 < static_cast<i64>(phase_times.size()) && t >= phase_times[phase + 1]) ++phase;
    return phase;
  }

  void safe(double *tau_out) const {
    for (i64 i = 0; i < nv; ++i) tau_out[i] = safe_last ? last[i] : 0.0;
  }

  int run(double t, const double *q, const double *dq, const double *qd, const double *dqd, const double *ddqd,
          double *tau_out) {
#ifdef ADAPTRACK_TEST_ALLOCATE_IN_STEP  // tests/test_deploy_realtime.py: proves the allocation counter sees one
    void *(*volatile allocate)(size_t) = std::malloc;
    std::free(allocate(64));
#endif
    int status = first ? ADAPTRACK_FIRST_CALL : ADAPTRACK_OK;
    if (!std::isfinite(t) || !all_finite(q, nv) || !all_finite(dq, nv) || !all_finite(qd, nv) ||
        !all_finite(dqd, nv) || !all_finite(ddqd, nv)) {
      safe(tau_out);
      return status | ADAPTRACK_E_NONFINITE_INPUT;
    }
    for (i64 i = 0; i < nv; ++i) {
      const bool low = std::isfinite(lower[i]) && q[i] < lower[i] - position_margin;
      const bool high = std::isfinite(upper[i]) && q[i] > upper[i] + position_margin;
      const bool fast = velocity[i] > 0.0 && std::isfinite(velocity[i]) && std::fabs(dq[i]) > velocity_factor * velocity[i];
      if (low || high || fast) {
        safe(tau_out);
        return status | ADAPTRACK_E_OUT_OF_RANGE;
      }
    }
    const i64 phase = phase_at(t);
    double *out = tau.data();
    if (form == FORM_SLOTINE_LI || form == FORM_FIXED_MODEL) {
      adaptrack::Slots w = slots;
      w.bkn = form == FORM_FIXED_MODEL ? models[phase].damping.data() : bkn.data();
      adaptrack::Plan &plan = plans[form == FORM_FIXED_MODEL ? phase : 0];
      adaptrack::slotine_li_sample(w, plan, q, dq, qd, dqd, ddqd, phi.data(), out, rate.data());
      if (saturation_aware)
        adaptrack::saturation_aware_rate(w, plan, torque_limits.data(), out, s_masked.data(), phi.data(), rate.data());
      adaptrack::euler_update(p, phi.data(), rate.data(), period, next.data());
    } else {
      adaptrack::Baseline b = baseline;
      b.damping = models[phase].damping.data();
      b.sample(*models[phase].model, *models[phase].data, q, dq, qd, dqd, ddqd, out);
    }
    if (!all_finite(out, nv) || !all_finite(next.data(), p)) {
      safe(tau_out);
      return status | ADAPTRACK_E_NONFINITE_TORQUE;
    }
    for (i64 a = 0; a < p; ++a) phi[a] = next[a];
    if (first && first_zero) {
      for (i64 i = 0; i < nv; ++i) out[i] = 0.0;
      status |= ADAPTRACK_FIRST_ZERO;
    }
    if (rate_limit > 0.0) {
      const double step = rate_limit * period;
      for (i64 i = 0; i < nv; ++i) {
        if (out[i] > last[i] + step) out[i] = last[i] + step, status |= ADAPTRACK_RATE_LIMITED;
        else if (out[i] < last[i] - step) out[i] = last[i] - step, status |= ADAPTRACK_RATE_LIMITED;
      }
    }
    if (clamp_effort) {
      for (i64 i = 0; i < nv; ++i) {
        if (out[i] > effort[i]) out[i] = effort[i], status |= ADAPTRACK_EFFORT_CLAMPED;
        else if (out[i] < -effort[i]) out[i] = -effort[i], status |= ADAPTRACK_EFFORT_CLAMPED;
      }
    }
    for (i64 i = 0; i < nv; ++i) last[i] = tau_out[i] = out[i];
    first = false;
    return status;
  }

  void reset() {
    phi = phi0;
    for (double &v : last) v = 0.0;
    first = true;
  }
};

namespace {

void fill(std::vector<double> &v, i64 n) { v.assign(n, 0.0); }

void build(adaptrack_controller &c, const DataFile &file, const Entries &e) {
  const Entries &top = file.top;
  c.nv = top.integer("nv");
  c.period = top.number("period");
  if (!(c.period > 0.0) || !std::isfinite(c.period)) throw std::runtime_error(top.where + ": period must be > 0");
  c.trajectory.read(top, c.nv);
  c.safe_last = top.word("safe_torque") == "last";
  c.clamp_effort = top.integer("clamp_effort") != 0;
  c.rate_limit = top.number("torque_rate_limit");
  c.first_zero = top.integer("first_command_zero") != 0;
  c.position_margin = top.number("position_margin");
  c.velocity_factor = top.number("velocity_factor");
  const std::string form = e.word("form");
  const std::map<std::string, int> forms = {{"slotine_li", FORM_SLOTINE_LI}, {"fixed_model", FORM_FIXED_MODEL},
                                            {"computed_torque", FORM_COMPUTED_TORQUE}, {"pd_gravity", FORM_PD_GRAVITY},
                                            {"pd", FORM_PD}};
  if (!forms.count(form)) throw std::runtime_error(e.where + ": unknown form '" + form + "'");
  c.form = forms.at(form);
  const i64 nv = c.nv;
  for (i64 index : e.integers("models")) {
    if (index < 0 || index >= static_cast<i64>(file.models.size())) throw std::runtime_error(e.where + ": bad model index");
    c.models.push_back(build_model(file.models[index].second));
    if (c.models.back().model->nv != nv) throw std::runtime_error(e.where + ": model size is not nv");
  }
  c.phase_times = e.numbers("phase_times", static_cast<i64>(c.models.size()));
  const Model &robot = *c.models[0].model;
  c.effort.assign(robot.effortLimit.data(), robot.effortLimit.data() + nv);
  c.lower.assign(robot.lowerPositionLimit.data(), robot.lowerPositionLimit.data() + nv);
  c.upper.assign(robot.upperPositionLimit.data(), robot.upperPositionLimit.data() + nv);
  c.velocity.assign(robot.velocityLimit.data(), robot.velocityLimit.data() + nv);
  c.lam = e.numbers("lambda", nv * nv);
  c.kd = e.numbers("kd", nv * nv);
  for (auto *v : {&c.e, &c.de, &c.dqm, &c.s, &c.dqr, &c.ddqr, &c.v1, &c.v2, &c.q_d, &c.dq_d, &c.ddq_d, &c.tau,
                  &c.last, &c.acc, &c.scratch})
    fill(*v, nv);
  adaptrack::Slots &w = c.slots;
  w.nv = nv;
  if (c.form == FORM_SLOTINE_LI) {
    c.p = e.integer("p");
    w.p = c.p, w.f = e.integer("f"), w.nin = e.integer("nin"), w.plan = e.integer("plan");
    w.coul_eps = e.number("coulomb_epsilon");
    w.armature = e.integer("armature_columns") != 0;
    w.law = e.integer("law");
    w.gamma_full = e.integer("gamma_full") != 0;
    c.gam = e.numbers("gamma", w.gamma_full ? c.p * c.p : c.p);
    c.known = e.numbers("known", w.f);
    if (w.plan == adaptrack::PLAN_COLUMNS) c.sel = e.numbers("selection", c.p);
    if (w.plan == adaptrack::PLAN_BASIS) c.sel = e.numbers("selection", w.f * c.p);
    c.bkn = e.numbers("known_viscous", nv);
    c.phi0 = e.numbers("initial_estimates", c.p);
    c.saturation_aware = e.integer("saturation_aware") != 0;
    if (c.saturation_aware) {
      if (w.plan == adaptrack::PLAN_BODY) throw std::runtime_error(e.where + ": saturation awareness needs a regressor plan");
      c.torque_limits = e.numbers("torque_limits", nv);
      fill(c.s_masked, nv);
    }
    if (w.law == adaptrack::LAW_PHYSICAL) {
      c.body_index = e.integers("body_index");
      c.body_gamma = e.numbers("body_gamma", static_cast<i64>(c.body_index.size()) / 10);
      c.viscous_index = e.integers("viscous_index");
      c.basis = e.numbers("pseudo_inertia_basis", 160);
      c.inverse = e.numbers("pseudo_inertia_inverse", 160);
      for (i64 i : c.body_index)
        if (i < 0 || i >= c.p) throw std::runtime_error(e.where + ": body_index out of range");
      for (i64 i : c.viscous_index)
        if (i < 0 || i >= c.p) throw std::runtime_error(e.where + ": viscous_index out of range");
      adaptrack::PhysicalLaw &law = c.physical;
      law.bodies = static_cast<i64>(c.body_gamma.size());
      law.body_index = c.body_index.data(), law.gamma = c.body_gamma.data();
      law.viscous = static_cast<i64>(c.viscous_index.size()), law.viscous_index = c.viscous_index.data();
      law.viscous_gamma = e.number("viscous_gamma"), law.viscous_log = e.integer("viscous_log") != 0;
      law.basis = c.basis.data(), law.inverse = c.inverse.data();
      w.physical = &c.physical;
    }
    const i64 joint = e.integer("joint");
    if (w.plan == adaptrack::PLAN_BODY && (joint < 1 || joint >= robot.njoints))
      throw std::runtime_error(e.where + ": joint out of range");
    c.plans.emplace_back(c.models[0].model.get(), c.models[0].data.get(), w.plan, joint);
    if (w.plan != adaptrack::PLAN_BODY && w.nin != 10 * (robot.njoints - 1))
      throw std::runtime_error(e.where + ": nin does not match the model");
  } else if (c.form == FORM_FIXED_MODEL) {
    c.p = 0;
    w.p = 0, w.plan = adaptrack::PLAN_KNOWN;
    for (auto &box : c.models) c.plans.emplace_back(box.model.get(), box.data.get(), adaptrack::PLAN_KNOWN, -1);
    fill(c.bkn, nv);
  } else {
    c.p = 0;
    c.kp = e.numbers("kp", nv * nv);
    c.kv = e.numbers("kv", nv * nv);
    adaptrack::Baseline &b = c.baseline;
    b.kind = c.form == FORM_COMPUTED_TORQUE ? adaptrack::BASE_COMPUTED_TORQUE
             : c.form == FORM_PD_GRAVITY   ? adaptrack::BASE_PD_GRAVITY
                                           : adaptrack::BASE_PD;
    b.nv = nv, b.kp = c.kp.data(), b.kv = c.kv.data();
    b.e = c.e.data(), b.de = c.de.data(), b.acc = c.acc.data(), b.scratch = c.scratch.data();
  }
  const i64 f = std::max<i64>(w.f, 6);
  fill(c.th, f), fill(c.g, f), fill(c.js, 6), fill(c.as, 60);
  fill(c.rate, c.p), fill(c.next, c.p);
  w.lam = c.lam.data(), w.kd = c.kd.data(), w.gam = c.gam.data(), w.known = c.known.data(), w.sel = c.sel.data();
  w.bkn = c.bkn.data();
  w.e = c.e.data(), w.de = c.de.data(), w.dq = c.dqm.data(), w.s = c.s.data(), w.dqr = c.dqr.data();
  w.ddqr = c.ddqr.data(), w.v1 = c.v1.data(), w.v2 = c.v2.data(), w.th = c.th.data(), w.g = c.g.data();
  w.js = c.js.data(), w.as = c.as.data();
  c.reset();
}

void set_error(char *error, size_t size, const std::string &text) {
  if (error == nullptr || size == 0) return;
  std::snprintf(error, size, "%s", text.c_str());
}

}  // namespace

extern "C" {

adaptrack_controller *adaptrack_create(const char *data_file, const char *controller, char *error, size_t error_size) {
  set_error(error, error_size, "");
  if (data_file == nullptr) {
    set_error(error, error_size, "adaptrack_create: no data file");
    return nullptr;
  }
  try {
    const DataFile file = read_data(data_file);
    if (file.controllers.empty()) throw std::runtime_error(std::string(data_file) + ": no controller");
    const Entries *chosen = &file.controllers.front().second;
    if (controller != nullptr && controller[0] != '\0') {
      chosen = nullptr;
      std::string names;
      for (const auto &entry : file.controllers) {
        if (entry.first == controller) chosen = &entry.second;
        names += (names.empty() ? "" : ", ") + entry.first;
      }
      if (chosen == nullptr)
        throw std::runtime_error(std::string(data_file) + ": no controller '" + controller + "' (has: " + names + ")");
    }
    std::unique_ptr<adaptrack_controller> made(new adaptrack_controller());
    build(*made, file, *chosen);
    return made.release();
  } catch (const std::exception &exc) {
    set_error(error, error_size, exc.what());
  } catch (...) {
    set_error(error, error_size, "adaptrack_create: unknown failure");
  }
  return nullptr;
}

void adaptrack_reset(adaptrack_controller *handle) {
  if (handle != nullptr) handle->reset();
}

int adaptrack_step(adaptrack_controller *handle, double t, const double *q, const double *dq, double *tau_out) {
  if (handle == nullptr || q == nullptr || dq == nullptr || tau_out == nullptr) return ADAPTRACK_E_BAD_ARGUMENT;
  if (handle->trajectory.kind == TRAJ_EXTERNAL) {
    handle->safe(tau_out);
    return (handle->first ? ADAPTRACK_FIRST_CALL : 0) | ADAPTRACK_E_NO_TRAJECTORY;
  }
  double *qd = handle->q_d.data(), *dqd = handle->dq_d.data(), *ddqd = handle->ddq_d.data();
  if (std::isfinite(t)) {
    handle->trajectory.evaluate(t, qd, dqd, ddqd);
  } else {
    for (i64 i = 0; i < handle->nv; ++i) qd[i] = dqd[i] = ddqd[i] = 0.0;
  }
  return handle->run(t, q, dq, qd, dqd, ddqd, tau_out);
}

int adaptrack_step_desired(adaptrack_controller *handle, double t, const double *q, const double *dq,
                           const double *q_d, const double *dq_d, const double *ddq_d, double *tau_out) {
  if (handle == nullptr || q == nullptr || dq == nullptr || q_d == nullptr || dq_d == nullptr || ddq_d == nullptr ||
      tau_out == nullptr)
    return ADAPTRACK_E_BAD_ARGUMENT;
  return handle->run(t, q, dq, q_d, dq_d, ddq_d, tau_out);
}

int adaptrack_estimates(const adaptrack_controller *handle, double *out, int capacity) {
  if (handle == nullptr) return 0;
  const i64 n = handle->p < capacity ? handle->p : capacity;
  for (i64 i = 0; out != nullptr && i < n; ++i) out[i] = handle->phi[i];
  return static_cast<int>(handle->p);
}

int adaptrack_nv(const adaptrack_controller *handle) { return handle == nullptr ? 0 : static_cast<int>(handle->nv); }

int adaptrack_n_estimates(const adaptrack_controller *handle) {
  return handle == nullptr ? 0 : static_cast<int>(handle->p);
}

double adaptrack_period(const adaptrack_controller *handle) { return handle == nullptr ? 0.0 : handle->period; }

void adaptrack_set_safety(adaptrack_controller *handle, int clamp_effort, double torque_rate_limit,
                          int first_command_zero, int safe_last) {
  if (handle == nullptr) return;
  handle->clamp_effort = clamp_effort != 0;
  handle->rate_limit = std::isfinite(torque_rate_limit) && torque_rate_limit > 0.0 ? torque_rate_limit : 0.0;
  handle->first_zero = first_command_zero != 0;
  handle->safe_last = safe_last != 0;
}

void adaptrack_destroy(adaptrack_controller *handle) { delete handle; }

}  // extern "C"
