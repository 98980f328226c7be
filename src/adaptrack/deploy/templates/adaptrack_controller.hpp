// A C++ class over adaptrack's C interface (adaptrack_controller.h): RAII for the handle.
//
//   adaptrack::Controller ctrl("controller.dat");          // throws std::runtime_error at create only
//   int status = ctrl.step(t, q, dq, tau);                  // noexcept: real-time safe
//   if (status & ADAPTRACK_ERROR) { /* tau is the safe torque */ }
#pragma once

#include <stdexcept>
#include <string>

#include "adaptrack_controller.h"

namespace adaptrack {

class Controller {
 public:
  explicit Controller(const std::string &data_file, const std::string &name = "") {
    char error[512] = {0};
    handle_ = adaptrack_create(data_file.c_str(), name.c_str(), error, sizeof(error));
    if (handle_ == nullptr) throw std::runtime_error(error);
  }
  ~Controller() { adaptrack_destroy(handle_); }
  Controller(const Controller &) = delete;
  Controller &operator=(const Controller &) = delete;

  int step(double t, const double *q, const double *dq, double *tau) noexcept {
    return adaptrack_step(handle_, t, q, dq, tau);
  }
  int step(double t, const double *q, const double *dq, const double *q_d, const double *dq_d, const double *ddq_d,
           double *tau) noexcept {
    return adaptrack_step_desired(handle_, t, q, dq, q_d, dq_d, ddq_d, tau);
  }
  void reset() noexcept { adaptrack_reset(handle_); }
  int estimates(double *out, int capacity) const noexcept { return adaptrack_estimates(handle_, out, capacity); }
  int nv() const noexcept { return adaptrack_nv(handle_); }
  int n_estimates() const noexcept { return adaptrack_n_estimates(handle_); }
  double period() const noexcept { return adaptrack_period(handle_); }
  adaptrack_controller *handle() noexcept { return handle_; }

 private:
  adaptrack_controller *handle_ = nullptr;
};

}  // namespace adaptrack
