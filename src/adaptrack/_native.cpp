// adaptrack's native bridge: the Pinocchio calls of the Slotine-Li loop as plain C functions.
//
// Compiled on first use by adaptrack.native against the installed Pinocchio's headers and
// libraries, then loaded twice: by ctypes (to read the C++ objects behind pinocchio.Model and
// pinocchio.Data Python objects) and by LLVM, so that the Numba loops of
// adaptrack._native_kernels call the functions below directly, with no Python in between.
//
// Every function takes the Model and Data by address (from adaptrack_model_address and
// adaptrack_data_address) and plain double arrays; matrices are written row-major (NumPy's
// C order). The algorithms are Pinocchio's own, called with Eigen::VectorXd arguments, so the
// explicit template instantiations of libpinocchio_default (the ones the Python bindings use)
// do the work: the results equal the Python calls' to the last bit (tests/test_native.py).

#include <Python.h>

#include <boost/python.hpp>
#include <cstdint>

#include <pinocchio/algorithm/aba.hpp>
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

}  // namespace

extern "C" {

// The C++ Model behind a pinocchio.Model (nullptr if it is not one). Call with the GIL held.
void *adaptrack_model_address(PyObject *object) { return address<Model>(object); }

// The C++ Data behind a pinocchio.Data (nullptr if it is not one). Call with the GIL held.
void *adaptrack_data_address(PyObject *object) { return address<Data>(object); }

// nq, nv, njoints as this build sees the Model: a layout check against the Python values.
void adaptrack_model_sizes(const void *model, std::int64_t *out) {
  const Model &m = *static_cast<const Model *>(model);
  out[0] = m.nq;
  out[1] = m.nv;
  out[2] = m.njoints;
}

// ddq = ABA(q, v, tau).
void adaptrack_aba(const void *model, void *data, const double *q, const double *v, const double *tau,
                   double *ddq) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  Arguments &args = load(m, q, v, tau);
  Eigen::Map<Vector>(ddq, m.nv) = pinocchio::aba(m, d, args.q, args.v, args.a);
}

// tau = RNEA(q, v, a); leaves the kinematics of (q, v, a) in data for the body regressor.
void adaptrack_rnea(const void *model, void *data, const double *q, const double *v, const double *a,
                    double *tau) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  Arguments &args = load(m, q, v, a);
  Eigen::Map<Vector>(tau, m.nv) = pinocchio::rnea(m, d, args.q, args.v, args.a);
}

// The joint-torque regressor Y(q, v, a), nv x 10 (njoints - 1), row-major.
void adaptrack_regressor(const void *model, void *data, const double *q, const double *v, const double *a,
                         double *out) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  Arguments &args = load(m, q, v, a);
  const auto &y = pinocchio::computeJointTorqueRegressor(m, d, args.q, args.v, args.a);
  Eigen::Map<RowMajor>(out, y.rows(), y.cols()) = y;
}

// The 6 x 10 body regressor of joint `joint` from the last RNEA's kinematics, row-major.
void adaptrack_body_regressor(const void *model, void *data, std::int64_t joint, double *out) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  const auto &a = pinocchio::jointBodyRegressor(m, d, static_cast<pinocchio::JointIndex>(joint));
  Eigen::Map<Eigen::Matrix<double, 6, 10, Eigen::RowMajor>> target(out);
  target = a;
}

// The 6 x nv Jacobian of joint `joint` in its local frame at q, row-major.
void adaptrack_joint_jacobian(const void *model, void *data, const double *q, std::int64_t joint, double *out) {
  const Model &m = *static_cast<const Model *>(model);
  Data &d = *static_cast<Data *>(data);
  Arguments &args = arguments(m);
  args.q = Eigen::Map<const Vector>(q, m.nq);
  args.jacobian.setZero();
  pinocchio::computeJointJacobian(m, d, args.q, static_cast<pinocchio::JointIndex>(joint), args.jacobian);
  Eigen::Map<RowMajor>(out, 6, m.nv) = args.jacobian;
}

}  // extern "C"
