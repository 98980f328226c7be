// A 1 kHz torque loop of adaptrack's exported controller on MuJoCo's C API.
//
//   mujoco_loop PLANT_DIR PACKAGE_DIR [CONTROLLER] [--realtime] [--seconds S] [--out PREFIX]
//
// PLANT_DIR holds plant.txt and phase_<i>.mjb (adaptrack.deploy.mujoco_loop.write_plant: the
// scenario's MuJoCo plant, one compiled model per payload phase); PACKAGE_DIR an `adaptrack
// export` package, built. What a robot driver does, with MuJoCo standing in for the robot:
//
//   every control period: read q, dq  ->  adaptrack_step(t, q, dq, tau)  ->  command tau
//   (on an error status tau is the library's safe torque; a driver would also stop here)
//
// Default: as fast as possible, logging every state (PREFIX_states.bin, PREFIX_commands.bin:
// float64 rows), the closed loop that tests/test_deploy_mujoco.py compares with adaptrack's
// Python MuJoCo run. --realtime: paced by absolute-time wakeups (clock_nanosleep TIMER_ABSTIME
// on CLOCK_MONOTONIC, SCHED_FIFO and mlockall when permitted), reporting the wake-up jitter, the
// step's compute time and the deadline misses (a period whose work ended after the next wake-up).
#include <mujoco/mujoco.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "adaptrack_controller.h"

namespace {

std::map<std::string, std::vector<double>> read_plant(const std::string &path) {
  std::ifstream in(path);
  std::map<std::string, std::vector<double>> out;
  std::string line;
  std::getline(in, line);
  if (line.rfind("adaptrack-mujoco-plant 1", 0) != 0) {
    std::fprintf(stderr, "%s: not an adaptrack MuJoCo plant file\n", path.c_str());
    std::exit(2);
  }
  while (std::getline(in, line)) {
    std::istringstream tokens(line);
    std::string key;
    long count = 0;
    if (!(tokens >> key >> count)) continue;
    std::vector<double> values(count);
    for (long i = 0; i < count; ++i) tokens >> values[i];
    out[key] = values;
  }
  return out;
}

double now_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e9 * ts.tv_sec + ts.tv_nsec;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char **argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s PLANT_DIR PACKAGE_DIR [CONTROLLER] [--realtime] [--seconds S] [--out PREFIX]\n",
                 argv[0]);
    return 2;
  }
  const std::string plant_dir = argv[1], package = argv[2];
  std::string controller, prefix;
  bool realtime = false;
  double seconds = -1.0;
  for (int i = 3; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--realtime") realtime = true;
    else if (arg == "--seconds" && i + 1 < argc) seconds = std::atof(argv[++i]);
    else if (arg == "--out" && i + 1 < argc) prefix = argv[++i];
    else controller = arg;
  }
  auto plant = read_plant(plant_dir + "/plant.txt");
  const int nv = static_cast<int>(plant["nv"][0]);
  const double dt = plant["dt"][0];
  const int substeps = static_cast<int>(plant["substeps"][0]), m = static_cast<int>(plant["control_steps"][0]);
  long n = static_cast<long>(plant["samples"][0]);
  if (seconds > 0) n = static_cast<long>(std::llround(seconds / dt)) + 1;
  std::vector<int> qi, di, ai;
  for (double v : plant["qpos_index"]) qi.push_back(static_cast<int>(v));
  for (double v : plant["dof_index"]) di.push_back(static_cast<int>(v));
  for (double v : plant["actuator_index"]) ai.push_back(static_cast<int>(v));
  const std::vector<double> phase_steps = plant["phase_steps"];
  std::vector<mjModel *> models;
  std::vector<mjData *> datas;
  char error[1000] = "";
  for (size_t i = 0; i < phase_steps.size(); ++i) {
    const std::string file = plant_dir + "/phase_" + std::to_string(i) + ".mjb";
    mjModel *model = mj_loadModel(file.c_str(), nullptr);
    if (!model) {
      std::fprintf(stderr, "%s: MuJoCo could not load it\n", file.c_str());
      return 2;
    }
    models.push_back(model);
    datas.push_back(mj_makeData(model));
  }
  adaptrack_controller *ctrl = adaptrack_create((package + "/controller.dat").c_str(), controller.c_str(), error,
                                                sizeof error);
  if (!ctrl) {
    std::fprintf(stderr, "adaptrack_create: %s\n", error);
    return 2;
  }
  // Start: q0, dq0, phase 0 (adaptrack.engines.mujoco_plant.MujocoPlant.reset).
  int phase = 0;
  mjModel *model = models[0];
  mjData *data = datas[0];
  mj_resetData(model, data);
  for (int j = 0; j < nv; ++j) data->qpos[qi[j]] = plant["q0"][j], data->qvel[di[j]] = plant["dq0"][j];
  mj_forward(model, data);
  std::vector<double> q(nv), dq(nv), tau(nv, 0.0);
  std::vector<double> states(prefix.empty() ? 0 : n * 2 * nv), commands(prefix.empty() ? 0 : n * nv);
  std::vector<double> jitter, compute;
  long misses = 0, errors = 0, samples = 0;
  if (realtime) {
    sched_param sp{};
    sp.sched_priority = 80;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    std::printf("SCHED_FIFO %s, mlockall %s\n", fifo ? "on" : "refused (not permitted here)",
                locked ? "on" : "refused (not permitted here)");
    jitter.reserve(n), compute.reserve(n);
  }
  const long period_ns = static_cast<long>(std::llround(1e9 * m * dt));
  timespec next;
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (long k = 0; k < n; ++k) {
    while (phase + 1 < static_cast<int>(phase_steps.size()) && k >= phase_steps[phase + 1]) {  // set_phase
      mjData *old = data;
      ++phase;
      model = models[phase], data = datas[phase];
      mj_resetData(model, data);
      std::memcpy(data->qpos, old->qpos, sizeof(mjtNum) * model->nq);
      std::memcpy(data->qvel, old->qvel, sizeof(mjtNum) * model->nv);
      std::memcpy(data->qacc_warmstart, old->qacc_warmstart, sizeof(mjtNum) * model->nv);
      std::memcpy(data->ctrl, old->ctrl, sizeof(mjtNum) * model->nu);
      data->time = old->time;
    }
    if (k % m == 0) {
      if (realtime) {
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
        const double woke = now_ns();
        jitter.push_back(woke - (1e9 * next.tv_sec + next.tv_nsec));
      }
      const double started = realtime ? now_ns() : 0.0;
      for (int j = 0; j < nv; ++j) q[j] = data->qpos[qi[j]], dq[j] = data->qvel[di[j]];
      const int status = adaptrack_step(ctrl, k * dt, q.data(), dq.data(), tau.data());
      if (status & ADAPTRACK_ERROR) ++errors;
      for (int j = 0; j < nv; ++j) data->ctrl[ai[j]] = tau[j];
      ++samples;
      if (realtime) compute.push_back(now_ns() - started);
    }
    if (!prefix.empty()) {
      for (int j = 0; j < nv; ++j) commands[k * nv + j] = tau[j];
      if (k == 0)
        for (int j = 0; j < nv; ++j) states[j] = plant["q0"][j], states[nv + j] = plant["dq0"][j];
    }
    if (k == n - 1) break;
    for (int s = 0; s < substeps; ++s) mj_step(model, data);
    if (!prefix.empty())
      for (int j = 0; j < nv; ++j)
        states[(k + 1) * 2 * nv + j] = data->qpos[qi[j]], states[(k + 1) * 2 * nv + nv + j] = data->qvel[di[j]];
    if (realtime && (k + 1) % m == 0) {
      next.tv_nsec += period_ns;
      while (next.tv_nsec >= 1000000000L) next.tv_nsec -= 1000000000L, ++next.tv_sec;
      if (now_ns() > 1e9 * next.tv_sec + next.tv_nsec) ++misses;  // this period's work ended late
    }
  }
  if (!prefix.empty()) {
    FILE *f = std::fopen((prefix + "_states.bin").c_str(), "wb");
    std::fwrite(states.data(), sizeof(double), states.size(), f);
    std::fclose(f);
    f = std::fopen((prefix + "_commands.bin").c_str(), "wb");
    std::fwrite(commands.data(), sizeof(double), commands.size(), f);
    std::fclose(f);
  }
  std::printf("samples %ld errors %ld\n", samples, errors);
  if (realtime) {
    std::printf("period %.3f ms, deadline misses %ld of %ld (%.3f %%)\n", period_ns * 1e-6, misses, samples,
                100.0 * misses / std::max(1L, samples));
    std::printf("wake-up jitter [us]: median %.1f  p99 %.1f  p99.9 %.1f  worst %.1f\n", percentile(jitter, 0.5) * 1e-3,
                percentile(jitter, 0.99) * 1e-3, percentile(jitter, 0.999) * 1e-3, percentile(jitter, 1.0) * 1e-3);
    std::printf("step + plant compute [us]: median %.1f  p99 %.1f  p99.9 %.1f  worst %.1f\n",
                percentile(compute, 0.5) * 1e-3, percentile(compute, 0.99) * 1e-3, percentile(compute, 0.999) * 1e-3,
                percentile(compute, 1.0) * 1e-3);
  }
  adaptrack_destroy(ctrl);
  for (size_t i = 0; i < models.size(); ++i) mj_deleteData(datas[i]), mj_deleteModel(models[i]);
  return errors ? 3 : 0;
}
