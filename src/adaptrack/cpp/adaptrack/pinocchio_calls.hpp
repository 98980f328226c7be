// The Pinocchio algorithms adaptrack calls, declared, not defined: their definitions are the
// explicit template instantiations that the installed Pinocchio ships compiled in
// libpinocchio_default (the ones its Python bindings run), so a file including this header
// compiles against <pinocchio/multibody.hpp> only (Model, Data, the joints) and links them.
//
// Each declaration below repeats one instantiated signature exactly (`nm -DC
// libpinocchio_default.so` lists them): the template parameters, the argument types and the
// return type as Pinocchio's own headers spell them (they are part of the mangled name). The
// wrappers in `adaptrack::pin` take plain double arrays (contiguous, size nq / nv) and pass them
// as the instantiated argument types without copying, except the joint-torque regressor, which
// Pinocchio instantiates for Eigen::VectorXd only (so its arguments are copied into vectors the
// caller owns: no allocation once they have their size).
//
// Nothing here allocates once Data exists: the algorithms write into Data's own buffers.

#pragma once

#include <cstdint>

#include <pinocchio/multibody.hpp>

namespace pinocchio {

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType,
          typename TangentVectorType1, typename TangentVectorType2>
const typename DataTpl<Scalar, Options, JointCollectionTpl>::TangentVectorType &aba(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const Eigen::MatrixBase<ConfigVectorType> &q, const Eigen::MatrixBase<TangentVectorType1> &v,
    const Eigen::MatrixBase<TangentVectorType2> &tau, const Convention convention);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType,
          typename TangentVectorType1, typename TangentVectorType2>
typename DataTpl<Scalar, Options, JointCollectionTpl>::MatrixXs &computeJointTorqueRegressor(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const Eigen::MatrixBase<ConfigVectorType> &q, const Eigen::MatrixBase<TangentVectorType1> &v,
    const Eigen::MatrixBase<TangentVectorType2> &a);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl>
typename DataTpl<Scalar, Options, JointCollectionTpl>::BodyRegressorType &jointBodyRegressor(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    JointIndex jointId);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl>
const typename DataTpl<Scalar, Options, JointCollectionTpl>::SE3 &updateFramePlacement(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const FrameIndex frame_id);

namespace impl {

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType,
          typename TangentVectorType1, typename TangentVectorType2>
const typename DataTpl<Scalar, Options, JointCollectionTpl>::TangentVectorType &rnea(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const Eigen::MatrixBase<ConfigVectorType> &q, const Eigen::MatrixBase<TangentVectorType1> &v,
    const Eigen::MatrixBase<TangentVectorType2> &a);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType>
const typename DataTpl<Scalar, Options, JointCollectionTpl>::TangentVectorType &computeGeneralizedGravity(
    const ModelTpl<Scalar, Options, JointCollectionTpl> &model, DataTpl<Scalar, Options, JointCollectionTpl> &data,
    const Eigen::MatrixBase<ConfigVectorType> &q);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType,
          typename Matrix6xLike>
void computeJointJacobian(const ModelTpl<Scalar, Options, JointCollectionTpl> &model,
                          DataTpl<Scalar, Options, JointCollectionTpl> &data,
                          const Eigen::MatrixBase<ConfigVectorType> &q, const JointIndex joint_id,
                          const Eigen::MatrixBase<Matrix6xLike> &J);

template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl, typename ConfigVectorType>
void forwardKinematics(const ModelTpl<Scalar, Options, JointCollectionTpl> &model,
                       DataTpl<Scalar, Options, JointCollectionTpl> &data,
                       const Eigen::MatrixBase<ConfigVectorType> &q);

}  // namespace impl
}  // namespace pinocchio

namespace adaptrack {
namespace pin {

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Vector = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vector>;  // the argument type of the Ref instantiations
using Map = Eigen::Map<const Vector>;
using Jacobian = pinocchio::Data::Matrix6x;
using JacobianRef = Eigen::Ref<Jacobian, 0, Eigen::OuterStride<>>;
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The regressor's argument vectors (VectorXd: the only instantiation) and the Jacobian's.
struct Arguments {
  Vector q, v, a;
  Jacobian jacobian;
  void size(const Model &m) {
    if (q.size() != m.nq) q.resize(m.nq);
    if (v.size() != m.nv) {
      v.resize(m.nv);
      a.resize(m.nv);
      jacobian.resize(6, m.nv);
    }
  }
};

// ddq = ABA(q, v, tau) (local convention, Pinocchio's default).
inline void aba(const Model &m, Data &d, const double *q, const double *v, const double *tau, double *ddq) {
  const ConstRef rq(Map(q, m.nq)), rv(Map(v, m.nv)), rt(Map(tau, m.nv));
  const Vector &out = pinocchio::aba<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef, ConstRef, ConstRef>(m, d, rq, rv, rt,
                                                                                    pinocchio::Convention::LOCAL);
  Eigen::Map<Vector>(ddq, m.nv) = out;
}

// tau = RNEA(q, v, a); leaves the kinematics of (q, v, a) in d (for the body regressor).
inline void rnea(const Model &m, Data &d, const double *q, const double *v, const double *a, double *tau) {
  const ConstRef rq(Map(q, m.nq)), rv(Map(v, m.nv)), ra(Map(a, m.nv));
  const Vector &out = pinocchio::impl::rnea<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef, ConstRef, ConstRef>(m, d, rq, rv, ra);
  Eigen::Map<Vector>(tau, m.nv) = out;
}

// g(q), the generalized gravity.
inline void gravity(const Model &m, Data &d, const double *q, double *out) {
  const ConstRef rq(Map(q, m.nq));
  const Vector &g = pinocchio::impl::computeGeneralizedGravity<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef>(m, d, rq);
  Eigen::Map<Vector>(out, m.nv) = g;
}

// The joint-torque regressor Y(q, v, a), nv x 10 (njoints - 1), written row-major.
inline void regressor(const Model &m, Data &d, Arguments &args, const double *q, const double *v, const double *a,
                      double *out) {
  args.q = Map(q, m.nq);
  args.v = Map(v, m.nv);
  args.a = Map(a, m.nv);
  const auto &y = pinocchio::computeJointTorqueRegressor<double, 0, pinocchio::JointCollectionDefaultTpl, Vector, Vector, Vector>(m, d, args.q, args.v,
                                                                                               args.a);
  Eigen::Map<RowMajor>(out, y.rows(), y.cols()) = y;
}

// The 6 x 10 body regressor of `joint` from the last RNEA's kinematics, written row-major.
inline void body_regressor(const Model &m, Data &d, std::int64_t joint, double *out) {
  const auto &a = pinocchio::jointBodyRegressor<double, 0, pinocchio::JointCollectionDefaultTpl>(m, d, static_cast<pinocchio::JointIndex>(joint));
  Eigen::Map<Eigen::Matrix<double, 6, 10, Eigen::RowMajor>> target(out);
  target = a;
}

// The 6 x nv Jacobian of `joint` in its local frame at q, written row-major.
inline void joint_jacobian(const Model &m, Data &d, Arguments &args, const double *q, std::int64_t joint,
                           double *out) {
  const ConstRef rq(Map(q, m.nq));
  args.jacobian.setZero();
  JacobianRef target(args.jacobian);
  pinocchio::impl::computeJointJacobian<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef, JacobianRef>(
      m, d, rq, static_cast<pinocchio::JointIndex>(joint), target);
  Eigen::Map<RowMajor>(out, 6, m.nv) = args.jacobian;
}

// World position of `frame` at q (forward kinematics, then the frame's placement).
inline void frame_position(const Model &m, Data &d, const double *q, std::int64_t frame, double *out) {
  const ConstRef rq(Map(q, m.nq));
  pinocchio::impl::forwardKinematics<double, 0, pinocchio::JointCollectionDefaultTpl, ConstRef>(m, d, rq);
  const auto &p =
      pinocchio::updateFramePlacement<double, 0, pinocchio::JointCollectionDefaultTpl>(m, d, static_cast<pinocchio::FrameIndex>(frame)).translation();
  for (int i = 0; i < 3; ++i) out[i] = p[i];
}

}  // namespace pin
}  // namespace adaptrack
