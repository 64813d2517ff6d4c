// The compiled closed-loop core of biofish_pin (see core.hpp).
//
// Each block names the Python code it mirrors; that code is the readable reference and the
// tests hold the two together (tests/test_compiled.py).
#include "core.hpp"

#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/math/rpy.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace biofish {

namespace pin = pinocchio;
using Mat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, MAX_DOF>;

static pin::SE3 to_se3(const Mat4& T) {
  return pin::SE3(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
}

struct LinkModel {
  pin::FrameIndex frame;
  double volume;
  Mat6 MA;
  Vec6 Dl, Dq;
};

class PlantModel {
 public:
  pin::Model model;
  pin::Model buoyancy;  // point masses rho V_k at the centres, gravity reversed (restoring.py)
  WaterSpec water;
  std::vector<LinkModel> links;
  pin::FrameIndex fin_frame = 0;
  bool euler = false;
};

class PlantWorkspace {
 public:
  explicit PlantWorkspace(const PlantModel& p)
      : data(p.model), bdata(p.buoyancy), nv(p.model.nv) {
    const std::size_t n = p.links.size();
    J.assign(n, Mat6X::Zero(6, nv));
    vel.assign(n, Vec6::Zero());
    acc.assign(n, Vec6::Zero());
    vr.assign(n, Vec6::Zero());
    dnu.assign(n, Vec6::Zero());
    R.assign(n, Eigen::Matrix3d::Identity());
    Jf = Mat6X::Zero(6, nv);
    Mf = Mat::Zero(nv, nv);
    Mrb = Mat::Zero(nv, nv);
    Q0 = Vec::Zero(nv);
    a0 = Vec::Zero(nv);
    current_mean = p.water.current_mean;
    current_amp = p.water.current_amp;
    current_omega = p.water.current_omega;
  }
  pin::Data data, bdata;
  int nv;
  std::vector<Mat6X> J;
  std::vector<Vec6> vel, acc, vr, dnu;
  std::vector<Eigen::Matrix3d> R;
  Mat6X Jf;
  Vec6 vel_f, acc_f, vr_f, dnu_f;
  Eigen::Matrix3d R_f;
  Mat Mf, Mrb;  // fluid part and rigid-body part of the mass matrix
  Vec Q0, a0;
  bool kinematics_ready = false;  // crba, frame Jacobians and M_f done at the next q (simulate)
  Vec3 current_mean, current_amp;
  double current_omega = 0.0, disturbance_scale = 1.0;
};

std::shared_ptr<const PlantModel> make_plant(const PlantSpec& spec) {
  auto p = std::make_shared<PlantModel>();
  int nv = 0;
  for (const JointSpec& js : spec.joints) nv += js.type == EULER_ROOT || js.type == FREE_FLYER ? 6 : 1;
  if (nv + 1 > MAX_DOF) throw std::invalid_argument("the compiled core handles at most 31 DOF");
  pin::Model& m = p->model;
  for (std::size_t i = 0; i < spec.joints.size(); ++i) {
    const JointSpec& js = spec.joints[i];
    const pin::SE3 M = to_se3(js.placement);
    const std::string name = "joint_" + std::to_string(i + 1);
    pin::JointIndex id = 0;
    switch (js.type) {
      case EULER_ROOT: {  // model.py: PX PY PZ RZ RY RX
        pin::JointModelComposite root;
        root.addJoint(pin::JointModelPX());
        root.addJoint(pin::JointModelPY());
        root.addJoint(pin::JointModelPZ());
        root.addJoint(pin::JointModelRZ());
        root.addJoint(pin::JointModelRY());
        root.addJoint(pin::JointModelRX());
        id = m.addJoint(js.parent, root, M, name);
        p->euler = true;
        break;
      }
      case FREE_FLYER:
        id = m.addJoint(js.parent, pin::JointModelFreeFlyer(), M, name);
        break;
      case REVOLUTE_X:
        id = m.addJoint(js.parent, pin::JointModelRX(), M, name);
        break;
      case REVOLUTE_Y:
        id = m.addJoint(js.parent, pin::JointModelRY(), M, name);
        break;
      default:
        id = m.addJoint(js.parent, pin::JointModelRZ(), M, name);
        break;
    }
    m.inertias[id] = pin::Inertia(js.mass, js.lever, js.inertia);
  }
  m.gravity = pin::Motion(spec.gravity, Vec3::Zero());
  p->water = spec.water;
  const WaterSpec& w = spec.water;
  if (w.present) {
    for (std::size_t k = 0; k < w.links.size(); ++k) {
      const LinkSpec& ls = w.links[k];
      const pin::Frame f("hydro_" + std::to_string(k), ls.frame.parent,
                         to_se3(ls.frame.placement), pin::OP_FRAME);
      const pin::FrameIndex fid = m.addFrame(f, false);
      p->links.push_back({fid, ls.volume, ls.added_mass, ls.linear_damping, ls.quadratic_damping});
    }
    const pin::Frame fin("fin", w.fin.parent, to_se3(w.fin.placement), pin::OP_FRAME);
    p->fin_frame = m.addFrame(fin, false);
  }
  // the buoyancy model (hydro/restoring.py: _buoyancy_model)
  p->buoyancy = m;
  for (pin::JointIndex i = 1; i < (pin::JointIndex)p->buoyancy.njoints; ++i)
    p->buoyancy.inertias[i] = pin::Inertia::Zero();
  for (const LinkModel& l : p->links) {
    const pin::Frame& f = m.frames[l.frame];
    p->buoyancy.inertias[f.parentJoint] +=
        pin::Inertia(w.density * l.volume, f.placement.translation(), Eigen::Matrix3d::Zero());
  }
  p->buoyancy.gravity = pin::Motion(-spec.gravity, Vec3::Zero());
  return p;
}

std::shared_ptr<PlantWorkspace> make_workspace(const PlantModel& plant) {
  return std::make_shared<PlantWorkspace>(plant);
}
int plant_nq(const PlantModel& p) { return p.model.nq; }
int plant_nv(const PlantModel& p) { return p.model.nv; }

void set_override(PlantWorkspace& ws, const WaterOverride& o) {
  if (!o.set) return;
  ws.current_mean = o.current_mean;
  ws.current_amp = o.current_amp;
  ws.current_omega = o.current_omega;
  ws.disturbance_scale = o.disturbance_scale;
}

// ---------------------------------------------------------------- fluid kinematics
// hydro/context.py: FluidContext.update / update_jacobians

static void relative(const Eigen::Matrix3d& R, const Vec6& vel, const Vec3& uw, const Vec3& duw,
                     Vec6& vr, Vec6& dnu) {
  const Vec3 ub = R.transpose() * uw;
  vr = vel;
  vr.head<3>() -= ub;
  dnu.setZero();
  dnu.head<3>() = R.transpose() * duw - vel.tail<3>().cross(ub);
}

static void current_at(const PlantWorkspace& ws, double t, Vec3& u, Vec3& du) {
  const double wt = ws.current_omega * t;
  u = ws.current_mean + ws.current_amp * std::sin(wt);
  du = ws.current_amp * (ws.current_omega * std::cos(wt));
}

static void frame_jacobians(const PlantModel& p, PlantWorkspace& ws) {
  const pin::Model& m = p.model;
  for (std::size_t k = 0; k < p.links.size(); ++k) {
    ws.R[k] = pin::updateFramePlacement(m, ws.data, p.links[k].frame).rotation();
    ws.J[k].setZero();
    pin::getFrameJacobian(m, ws.data, p.links[k].frame, pin::LOCAL, ws.J[k]);
  }
  ws.R_f = pin::updateFramePlacement(m, ws.data, p.fin_frame).rotation();
  ws.Jf.setZero();
  pin::getFrameJacobian(m, ws.data, p.fin_frame, pin::LOCAL, ws.Jf);
}

// returns true when the water is still at t
static bool fluid_update(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                         double t) {
  const pin::Model& m = p.model;
  // the frame Jacobians come from kinematics() at the same q, just before
  pin::forwardKinematics(m, ws.data, q, v, ws.a0);
  Vec3 uw, duw;
  current_at(ws, t, uw, duw);
  const bool still = !(uw.any() || duw.any());
  for (std::size_t k = 0; k < p.links.size(); ++k) {
    ws.acc[k] = pin::getFrameAcceleration(m, ws.data, p.links[k].frame, pin::LOCAL).toVector();
    ws.vel[k] = ws.J[k] * v;
    if (still) {
      ws.vr[k] = ws.vel[k];
      ws.dnu[k].setZero();
    } else {
      relative(ws.R[k], ws.vel[k], uw, duw, ws.vr[k], ws.dnu[k]);
    }
  }
  ws.vel_f = ws.Jf * v;
  ws.acc_f = pin::getFrameAcceleration(m, ws.data, p.fin_frame, pin::LOCAL).toVector();
  if (still) {
    ws.vr_f = ws.vel_f;
    ws.dnu_f.setZero();
  } else {
    relative(ws.R_f, ws.vel_f, uw, duw, ws.vr_f, ws.dnu_f);
  }
  return still;
}

// ---------------------------------------------------------------- force models

// M_f: added mass (hydro/added_mass.py: mass) and the fin's virtual mass (lighthill.py: mass)
static void fluid_mass(const PlantModel& p, PlantWorkspace& ws) {
  const WaterSpec& w = p.water;
  ws.Mf.setZero();
  // lazyProduct: coefficient-based products, which beat Eigen's GEMM kernel at these sizes
  // (the GEMM path was 7 % of the step in a perf profile)
  if (w.added_mass)
    for (std::size_t k = 0; k < p.links.size(); ++k) {
      const Mat6X MAJ = p.links[k].MA.lazyProduct(ws.J[k]);
      ws.Mf.noalias() += ws.J[k].transpose().lazyProduct(MAJ);
    }
  if (w.lighthill && w.broken_term != 7) {
    const auto Jy = ws.Jf.row(1);
    ws.Mf.noalias() += w.fin_mL * Jy.transpose() * Jy;
  }
}

static Vec6 cross_force(const Vec6& nu, const Vec6& f) {  // nu x* f (added_mass.py)
  Vec6 out;
  const Vec3 u = nu.head<3>(), w = nu.tail<3>();
  out.head<3>() = w.cross(f.head<3>());
  out.tail<3>() = w.cross(f.tail<3>()) + u.cross(f.head<3>());
  return out;
}

// Q0: every force at zero generalized acceleration (hydro/base.py: ForceModelSum.force)
static void fluid_force(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                        double t, bool still) {
  const WaterSpec& w = p.water;
  const pin::Model& m = p.model;
  ws.Q0.setZero();
  const int broken = w.broken_term;
  if (w.restoring && broken != 4)  // restoring.py
    ws.Q0 -= pin::computeGeneralizedGravity(p.buoyancy, ws.bdata, q);
  for (std::size_t k = 0; k < p.links.size(); ++k) {
    const LinkModel& l = p.links[k];
    Vec6 f = Vec6::Zero();
    if (w.added_mass) {  // added_mass.py
      const Vec6 h = l.MA * ws.vr[k];
      const double sc = broken == 1 ? -1.0 : 1.0;
      f -= l.MA * (ws.acc[k] - ws.dnu[k]) + sc * cross_force(ws.vr[k], h);
    }
    if (w.damping) {  // damping.py
      const double qd = broken == 2 ? 0.0 : 1.0;
      f.array() -=
          (l.Dl.array() + qd * l.Dq.array() * ws.vr[k].array().abs()) * ws.vr[k].array();
    }
    ws.Q0.noalias() += ws.J[k].transpose() * f;
  }
  if (w.froude_krylov && !still) {  // froude_krylov.py
    Vec3 uw, duw;
    current_at(ws, t, uw, duw);
    if (duw.any())
      for (std::size_t k = 0; k < p.links.size(); ++k) {
        const Vec3 fl = (w.density * p.links[k].volume) *
                        (broken == 5 ? Vec3(ws.R[k] * duw) : Vec3(ws.R[k].transpose() * duw));
        ws.Q0.noalias() += ws.J[k].topRows<3>().transpose() * fl;
      }
  }
  if (w.lighthill) {  // lighthill.py (acceleration part in M_f)
    const double u = ws.vr_f[0], wv = ws.vr_f[1];
    const Vec3 om = ws.vel_f.tail<3>();
    const double wdot0 = ws.acc_f[1] - ws.dnu_f[1];
    Vec3 F;
    F[0] = 0.5 * w.fin_m * wv * wv + (broken == 3 ? 0.0 : w.fin_mL * wv * om[2]);
    F[1] = -w.fin_m * u * wv - w.fin_mL * wdot0;
    F[2] = -w.fin_mL * wv * om[0];
    ws.Q0.noalias() += ws.Jf.topRows<3>().transpose() * F;
  }
  if (w.disturbance) {  // disturbance.py: -d = k1 x + k2 sign(x) - k3 sin(w t)
    const double s = ws.disturbance_scale;
    const double k1 = s * w.k1, k2 = s * w.k2, k3 = s * w.k3;
    const double sn = k3 * std::sin(w.omega * t);
    const double sg = broken == 6 ? -1.0 : 1.0;
    auto sign = [sg](double x) { return sg * (x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0)); };
    if (p.euler) {
      const Vec& x = w.disturbance_state == 0 ? q : v;
      for (int i = 0; i < 6; ++i) ws.Q0[i] += k1 * x[i] + k2 * sign(x[i]) - sn;
    } else {
      const Eigen::Quaterniond quat(q[6], q[3], q[4], q[5]);
      const Eigen::Matrix3d Rh = quat.toRotationMatrix();
      const Vec3 rpy = pin::rpy::matrixToRpy(Rh);
      const Eigen::Matrix3d Jinv = pin::rpy::computeRpyJacobianInverse(rpy, pin::LOCAL);
      Vec6 x;
      if (w.disturbance_state == 0) {
        x.head<3>() = q.head<3>();
        x.tail<3>() = rpy;
      } else {
        x.head<3>() = Rh * v.head<3>();
        x.tail<3>() = Jinv * v.segment<3>(3);
      }
      Vec6 Qe;
      for (int i = 0; i < 6; ++i) Qe[i] = k1 * x[i] + k2 * sign(x[i]) - sn;
      ws.Q0.head<3>() += Rh.transpose() * Qe.head<3>();
      ws.Q0.segment<3>(3) += Jinv.transpose() * Qe.tail<3>();
    }
  }
  (void)m;
}

// The configuration-only part of a plant evaluation: data.M := M_rb + M_f (symmetric), with
// M_rb kept in ws.Mrb and the link frame Jacobians in ws.J (plant.py: _assemble, first half).
static void kinematics(const PlantModel& p, PlantWorkspace& ws, const Vec& q) {
  const pin::Model& m = p.model;
  pin::crba(m, ws.data, q, pin::Convention::WORLD);  // also fills oMi and the joint Jacobians
  ws.data.M.triangularView<Eigen::StrictlyLower>() =
      ws.data.M.transpose().triangularView<Eigen::StrictlyLower>();
  if (p.water.present) {
    ws.Mrb = ws.data.M;
    frame_jacobians(p, ws);  // data.J from crba (WORLD convention): no second pass
    fluid_mass(p, ws);
    ws.data.M += ws.Mf;
  }
}

// data.M := M + M_f; returns nle - Q0 (plant.py: _assemble).  The configuration part is
// skipped when simulate() has done it at this q already (ws.kinematics_ready).
static Vec assemble(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                    double t) {
  const pin::Model& m = p.model;
  if (!ws.kinematics_ready) kinematics(p, ws, q);
  ws.kinematics_ready = false;
  Vec b = pin::nonLinearEffects(m, ws.data, q, v);
  if (p.water.present) {
    const bool still = fluid_update(p, ws, q, v, t);
    fluid_force(p, ws, q, v, t, still);
    b -= ws.Q0;
  }
  return b;
}

Vec forward_dynamics(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                     const Vec& tau, double t) {
  Vec rhs = tau - assemble(p, ws, q, v, t);
  pin::cholesky::decompose(p.model, ws.data);
  pin::cholesky::solve(p.model, ws.data, rhs);
  return rhs;
}

Mat mass_matrix(const PlantModel& p, PlantWorkspace& ws, const Vec& q) {
  ws.kinematics_ready = false;
  kinematics(p, ws, q);
  return ws.data.M;
}

Vec bias(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v, double t) {
  return assemble(p, ws, q, v, t);
}

// ---------------------------------------------------------------- nominal from the true plant
// A nominal plant with the true plant's kinematics (every nominal family of the package: the
// parameters change, the geometry does not) has the same frame Jacobians at the same q, and
// the rigid-body mass matrix is linear in the link inertias.  When every nominal link
// inertia is k_rb times the true one, M_rb-bar(q) = k_rb M_rb(q), and M-bar follows from the
// true plant's evaluation at the same q with no second CRBA or Jacobian pass.  The general
// path (the nominal's own mass_matrix) stays for every other nominal.
struct NominalRelation {
  bool shared = false;     // same kinematics, rigid inertias proportional
  double k_rb = 1.0;
  bool fluid_scaled = false;  // M_f-bar = k_f M_f (added mass and fin virtual mass)
  double k_f = 1.0;
  std::vector<Mat6> MA;    // nominal added mass per link (zero when off)
  double fin_mL = 0.0;     // nominal fin virtual mass [kg] (zero when off)
};

static bool same_placement(const pin::SE3& a, const pin::SE3& b) {
  return a.rotation() == b.rotation() && a.translation() == b.translation();
}

// k with b = k a exactly to rounding (1e-14 of the largest entry); NaN when there is none
template <typename A>
static double proportional(const A& a, const A& b, double k_hint) {
  const double na = a.cwiseAbs().maxCoeff(), nb = b.cwiseAbs().maxCoeff();
  if (na == 0.0) return nb == 0.0 ? k_hint : std::numeric_limits<double>::quiet_NaN();
  Eigen::Index i, j;
  a.cwiseAbs().maxCoeff(&i, &j);
  const double k = b(i, j) / a(i, j);
  return (b - k * a).cwiseAbs().maxCoeff() <= 1e-14 * std::max(na * std::abs(k), nb)
             ? k
             : std::numeric_limits<double>::quiet_NaN();
}

static NominalRelation relate(const PlantModel& truth, const PlantModel& nom) {
  NominalRelation r;
  const pin::Model &a = truth.model, &b = nom.model;
  if (a.njoints != b.njoints || a.nq != b.nq || a.nv != b.nv || truth.euler != nom.euler ||
      truth.links.size() != nom.links.size() || !truth.water.present)
    return r;
  using Col = Eigen::Matrix<double, Eigen::Dynamic, 1>;
  Col pa(7 * (a.njoints - 1)), pb(pa.size());
  for (pin::JointIndex i = 1; i < (pin::JointIndex)a.njoints; ++i) {
    if (a.parents[i] != b.parents[i] || a.joints[i].shortname() != b.joints[i].shortname() ||
        !same_placement(a.jointPlacements[i], b.jointPlacements[i]))
      return r;
    const pin::Inertia &Ia = a.inertias[i], &Ib = b.inertias[i];
    if (Ia.lever() != Ib.lever()) return r;
    pa.segment<7>(7 * (i - 1)) << Ia.mass(), Ia.inertia().data();
    pb.segment<7>(7 * (i - 1)) << Ib.mass(), Ib.inertia().data();
  }
  const double k = proportional(pa, pb, 1.0);
  if (std::isnan(k)) return r;
  const bool wet = nom.water.present;
  for (std::size_t l = 0; l < truth.links.size(); ++l) {
    const pin::Frame &fa = a.frames[truth.links[l].frame];
    if (wet) {
      const pin::Frame& fb = b.frames[nom.links[l].frame];
      if (fa.parentJoint != fb.parentJoint || !same_placement(fa.placement, fb.placement)) return r;
    }
    r.MA.push_back(wet && nom.water.added_mass ? nom.links[l].MA : Mat6::Zero());
  }
  if (wet) {
    const pin::Frame &fa = a.frames[truth.fin_frame], &fb = b.frames[nom.fin_frame];
    if (fa.parentJoint != fb.parentJoint || !same_placement(fa.placement, fb.placement)) return r;
  }
  r.fin_mL = wet && nom.water.lighthill ? nom.water.fin_mL : 0.0;
  r.shared = true;
  r.k_rb = k;
  // M_f-bar = k_f M_f when every fluid coefficient of the nominal is k_f times the true one
  const WaterSpec& w = truth.water;
  if (w.broken_term == 7) return r;
  Col ca(6 * 6 * r.MA.size() + 1), cb(ca.size());
  for (std::size_t l = 0; l < r.MA.size(); ++l) {
    const Mat6 MAt = w.added_mass ? truth.links[l].MA : Mat6::Zero();
    ca.segment<36>(36 * l) = Eigen::Map<const Eigen::Matrix<double, 36, 1>>(MAt.data());
    cb.segment<36>(36 * l) = Eigen::Map<const Eigen::Matrix<double, 36, 1>>(r.MA[l].data());
  }
  ca[ca.size() - 1] = w.lighthill ? w.fin_mL : 0.0;
  cb[cb.size() - 1] = r.fin_mL;
  const double kf = proportional(ca, cb, 1.0);
  if (!std::isnan(kf)) {
    r.fluid_scaled = true;
    r.k_f = kf;
  }
  return r;
}

// M-bar(q) from the true plant's kinematics() at the same q (requires relate().shared)
static void nominal_inertia(const NominalRelation& r, const PlantModel& truth,
                            const PlantWorkspace& ws, Mat& Mbar) {
  Mbar = r.k_rb * ws.Mrb;
  if (truth.water.broken_term == 8) return;  // test hook: the nominal fluid part left out
  if (r.fluid_scaled) {
    Mbar.noalias() += r.k_f * ws.Mf;
    return;
  }
  for (std::size_t k = 0; k < truth.links.size(); ++k) {
    const Mat6X MAJ = r.MA[k].lazyProduct(ws.J[k]);
    Mbar.noalias() += ws.J[k].transpose().lazyProduct(MAJ);
  }
  if (r.fin_mL != 0.0) {
    const auto Jy = ws.Jf.row(1);
    Mbar.noalias() += r.fin_mL * Jy.transpose() * Jy;
  }
}

// ---------------------------------------------------------------- actuator (actuator.py)

struct ActuatorState {
  const ActuatorSpec* spec;
  Vec state;
  bool dynamic, ideal;
  Vec step(const Vec& cmd, double h) {
    const ActuatorSpec& a = *spec;
    if (!dynamic) {
      state = cmd.cwiseMax(-a.limits).cwiseMin(a.limits);
      zero_passive();
      return state;
    }
    Vec target = cmd;
    if (a.time_constant > 0.0) target = state + (1.0 - std::exp(-h / a.time_constant)) * (cmd - state);
    const Vec dmax = a.rate_limit * h;
    Vec tau = state + (target - state).cwiseMax(-dmax).cwiseMin(dmax);
    state = tau.cwiseMax(-a.limits).cwiseMin(a.limits);
    zero_passive();
    return state;
  }
  void zero_passive() {  // actuator.py: tau[passive] = 0.0
    const Vec& p = spec->passive;
    for (int i = 0; i < p.size(); ++i)
      if (p[i] != 0.0) state[i] = 0.0;
  }
};

// ---------------------------------------------------------------- controllers (control/)

struct ControllerState {
  const ControllerSpec* spec;
  const PlantModel* model;  // the controlled model (sizes, difference)
  std::shared_ptr<PlantWorkspace> nominal_ws;
  // TDE with a nominal that shares the true plant's kinematics: M-bar from the plant's own
  // evaluation at the same q (simulate() calls kinematics() before step())
  NominalRelation relation;
  const PlantWorkspace* plant_ws = nullptr;
  bool shared = false;
  int nv, nq;
  // TDE (tde.py)
  Mat tau_buf, macc_buf;
  long count = 0;
  bool has_prev = false, has_prev2 = false, has_filt = false;
  Vec prev_q, prev_v, prev_aref, prev_tau, prev2_q, acc_filt;
  Mat prev_Mbar, Mbar;
  Vec e, de;

  // joint space (tde.py: actuated): S the actuated, H the other coordinates
  std::vector<int> S, H;
  int m = 0;  // size of the law's coordinates (nv, or |S|)

  void reset() {
    const ControllerSpec& c = *spec;
    S = c.actuated;
    H.clear();
    for (int i = 0; i < nv; ++i)
      if (std::find(S.begin(), S.end(), i) == S.end()) H.push_back(i);
    m = S.empty() ? nv : static_cast<int>(S.size());
    tau_buf = Mat::Zero(c.delay_steps, m);
    macc_buf = Mat::Zero(c.delay_steps, m);
    count = 0;
    has_prev = has_prev2 = has_filt = false;
  }

  void errors(const Vec& q, const Vec& v, const double* qr, const double* vr) {
    const Eigen::Map<const Vec> qref(qr, nq), vref(vr, nv);
    if (nq == nv) {
      e = q - qref;
    } else {
      e.resize(nv);
      pin::difference(model->model, qref, q, e);
    }
    de = v - vref;
  }

  Mat inertia(const Vec& q) {
    const ControllerSpec& c = *spec;
    if (c.inertia_mode == 1) return c.inertia;
    if (shared) {
      Mat M;
      nominal_inertia(relation, *model, *plant_ws, M);
      return M;
    }
    return mass_matrix(*c.nominal, *nominal_ws, q);
  }

  Vec step(Vec q, Vec v, const double* qr, const double* vr, const double* ar, double t,
           long p) {
    const ControllerSpec& c = *spec;
    if (c.kind == PD) {
      errors(q, v, qr, vr);
      return -(c.kp.array() * e.array() + c.kd.array() * de.array()).matrix();
    }
    if (c.kind == CTC_PD) {  // ctc.py: tau = M (a_r - Kv de - Kp e) + bias
      errors(q, v, qr, vr);
      const Vec b = bias(*c.nominal, *nominal_ws, q, v, t);
      const Eigen::Map<const Vec> aref(ar, nv);
      const Vec cmd = aref - (c.kd.array() * de.array()).matrix() - (c.kp.array() * e.array()).matrix();
      Mbar = c.inertia_mode == 1 ? c.inertia : Mat(nominal_ws->data.M);
      return Mbar * cmd + b;
    }
    // TDE
    if (c.noise_q) {
      const Eigen::Map<const Vec> dq(c.noise_q + p * nv, nv);
      Vec qn(nq);
      pin::integrate(model->model, q, dq, qn);
      q = qn;
    }
    if (c.noise_v) v = v + Eigen::Map<const Vec>(c.noise_v + p * nv, nv);
    if (has_prev) {
      bool have = true;
      Vec acc(nv);
      Vec acc_s(m);
      if (c.estimator == 0) {
        acc = (v - prev_v) / c.dt;
      } else if (!has_prev2) {
        have = false;
      } else {
        Vec d1(nv), d0(nv);
        if (nq == nv) {
          d1 = q - prev_q;
          d0 = prev_q - prev2_q;
        } else {
          pin::difference(model->model, prev_q, q, d1);
          pin::difference(model->model, prev2_q, prev_q, d0);
        }
        acc = (d1 - d0) / (c.dt * c.dt);
      }
      if (have && !S.empty()) {
        for (int i = 0; i < m; ++i) acc_s[i] = acc[S[i]];
        acc = acc_s;
      }
      if (have) {
        if (c.alpha < 1.0) {
          if (!has_filt) {
            acc_filt = acc;
            has_filt = true;
          } else {
            acc_filt = acc_filt + c.alpha * (acc - acc_filt);
          }
          acc = acc_filt;
        }
        const long slot = count % c.delay_steps;
        tau_buf.row(slot) = prev_tau.transpose();
        macc_buf.row(slot) = (prev_Mbar * (acc - prev_aref)).transpose();
        ++count;
      }
    }
    errors(q, v, qr, vr);
    Mbar = inertia(q);
    Vec kp = c.kp, kd = c.kd, aref = Eigen::Map<const Vec>(ar, nv);
    if (!S.empty()) {
      Mbar = effective(Mbar);
      Vec es(m), des(m), kps(m), kds(m), as(m);
      for (int i = 0; i < m; ++i) {
        es[i] = e[S[i]], des[i] = de[S[i]], kps[i] = kp[S[i]], kds[i] = kd[S[i]];
        as[i] = aref[S[i]];
      }
      e = es, de = des, kp = kps, kd = kds, aref = as;
    }
    const Vec u = -(kd.array() * de.array() + kp.array() * e.array()).matrix();
    Vec tau = Mbar * u;
    if (count >= c.delay_steps) {
      const long slot = ((count - c.delay_steps) % c.delay_steps + c.delay_steps) % c.delay_steps;
      tau += (tau_buf.row(slot) - macc_buf.row(slot)).transpose();
    }
    if (has_prev) {
      prev2_q = prev_q;
      has_prev2 = true;
    }
    prev_q = q;
    prev_v = v;
    prev_aref = aref;
    prev_Mbar = Mbar;
    prev_tau = tau;
    has_prev = true;
    if (S.empty()) return tau;
    Vec full = Vec::Zero(nv);
    for (int i = 0; i < m; ++i) full[S[i]] = tau[i];
    return full;
  }

  // M seen at the actuated coordinates: M_SS - M_SH M_HH^-1 M_HS (tde.py: effective_inertia)
  Mat effective(const Mat& M) const {
    const int h = static_cast<int>(H.size());
    Mat MSS(m, m), MSH(m, h), MHH(h, h);
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < m; ++j) MSS(i, j) = M(S[i], S[j]);
      for (int j = 0; j < h; ++j) MSH(i, j) = M(S[i], H[j]);
    }
    for (int i = 0; i < h; ++i)
      for (int j = 0; j < h; ++j) MHH(i, j) = M(H[i], H[j]);
    const Mat X = MHH.partialPivLu().solve(Mat(MSH.transpose()));
    return MSS - MSH * X;
  }

  void applied(const Vec& tau) {
    if (spec->kind != TDE || !has_prev) return;
    if (S.empty()) {
      prev_tau = tau;
      return;
    }
    for (int i = 0; i < m; ++i) prev_tau[i] = tau[S[i]];
  }
};

// ---------------------------------------------------------------- the closed loop (simulation.py)

// Largest eigenvalue of the symmetric tridiagonal matrix (d, e) of size n, by Newton's method
// on the characteristic polynomial of each unreduced block, started at the block's
// Gershgorin upper bound: for a polynomial with only real roots Newton's iterates from the
// right of the largest root decrease monotonically to it.  Returns false when an iteration
// does not settle (the caller then uses the full eigensolver).
static bool tridiagonal_max(const double* d, const double* e, int n, double& out) {
  constexpr double eps = std::numeric_limits<double>::epsilon();
  double best = -std::numeric_limits<double>::infinity();
  int start = 0;
  for (int i = 0; i < n; ++i) {
    if (i < n - 1 && std::abs(e[i]) > eps * (std::abs(d[i]) + std::abs(d[i + 1]))) continue;
    double lam = -std::numeric_limits<double>::infinity();  // block start..i
    for (int k = start; k <= i; ++k)
      lam = std::max(lam, d[k] + (k > start ? std::abs(e[k - 1]) : 0.0) +
                              (k < i ? std::abs(e[k]) : 0.0));
    if (i > start) {
      int it = 0;
      for (; it < 200; ++it) {
        double p0 = 1.0, p1 = d[start] - lam, dp0 = 0.0, dp1 = -1.0;
        for (int k = start + 1; k <= i; ++k) {
          const double e2 = e[k - 1] * e[k - 1];
          const double p2 = (d[k] - lam) * p1 - e2 * p0;
          const double dp2 = -p1 + (d[k] - lam) * dp1 - e2 * dp0;
          p0 = p1, p1 = p2, dp0 = dp1, dp1 = dp2;
        }
        if (dp1 == 0.0 || p1 == 0.0) break;
        const double step = p1 / dp1, next = lam - step;
        if (!(next < lam)) break;
        lam = next;
        if (step <= 4.0 * eps * std::abs(lam)) break;
      }
      if (it == 200) return false;
    }
    best = std::max(best, lam);
    start = i + 1;
  }
  out = best;
  return true;
}

// ||X||_2 as the square root of the largest eigenvalue of X^T X: Householder
// tridiagonalization and Newton on the largest root (tridiagonal_max), the same number as an
// SVD's largest singular value to rounding at a third of a full eigensolver's cost (measured
// on 8x8: 0.9 us against 2.6 us; worst relative difference 2e-15 over 2e5 random and
// clustered spectra).
template <typename M>
static double spectral_norm(const M& X) {
  if (!X.allFinite()) return std::numeric_limits<double>::quiet_NaN();
  const M XtX = X.transpose().lazyProduct(X);
  const Eigen::Tridiagonalization<M> tri(XtX);
  const Vec d = tri.diagonal();  // copies: the diagonals of the packed matrix are strided
  const Vec e = tri.subDiagonal();
  double lmax;
  if (!tridiagonal_max(d.data(), e.data(), static_cast<int>(d.size()), lmax)) {
    Eigen::SelfAdjointEigenSolver<M> es(XtX, Eigen::EigenvaluesOnly);
    lmax = es.eigenvalues().maxCoeff();
  }
  return std::sqrt(std::max(0.0, lmax));
}

// Lemma 1's margin ||M^-1 Mbar - I||_2 (control/lemma.py)
static double lemma1(const Mat& Minv, const Mat& Mbar) {
  if (Minv.rows() == 8) {  // the fish: fixed-size 8x8 arithmetic (unrolled by Eigen)
    Eigen::Matrix<double, 8, 8> X = Minv * Mbar;
    X.diagonal().array() -= 1.0;
    return spectral_norm(X);
  }
  Mat X = Minv * Mbar;
  X.diagonal().array() -= 1.0;
  return spectral_norm(X);
}

struct LoopState {
  bool started = false;
  std::shared_ptr<PlantWorkspace> ws;
  ControllerState ctrl;
  ActuatorState act;
  Vec q, v;
};

std::shared_ptr<LoopState> make_loop_state() { return std::make_shared<LoopState>(); }
std::tuple<Vec, Vec> loop_state_qv(const LoopState& s) { return {s.q, s.v}; }

void simulate(const PlantModel& plant, const ControllerSpec& cspec, const ActuatorSpec& aspec,
              const RunSpec& run, const Vec& q0, const Vec& v0, const WaterOverride& water,
              RunOut& out, LoopState* state) {
  LoopState local;
  LoopState& st = state ? *state : local;
  const bool resume = st.started;
  const pin::Model& m = plant.model;
  const int nq = m.nq, nv = m.nv;
  if (!resume) {
    st.ws = make_workspace(plant);
    set_override(*st.ws, water);
  }
  auto& ws = st.ws;
  ControllerState& ctrl = st.ctrl;
  ctrl.spec = &cspec;
  ctrl.model = &plant;
  ctrl.nq = nq;
  ctrl.nv = nv;
  if (!resume) {
  if (cspec.kind == TDE && cspec.inertia_mode == 0 && !cspec.noise_q) {
    ctrl.relation = relate(plant, *cspec.nominal);
    ctrl.shared = ctrl.relation.shared;
    ctrl.plant_ws = ws.get();
  }
  if (cspec.kind == CTC_PD || (cspec.kind == TDE && cspec.inertia_mode == 0 && !ctrl.shared))
    ctrl.nominal_ws = make_workspace(*cspec.nominal);
  ctrl.reset();
  st.act = ActuatorState{&aspec, Vec::Zero(nv), false, false};
  }
  ActuatorState& act = st.act;
  act.spec = &aspec;
  const bool limited =
      aspec.limits.array().isFinite().any() || (aspec.passive.array() != 0.0).any();
  act.dynamic = aspec.time_constant > 0.0 || aspec.rate_limit.array().isFinite().any();
  act.ideal = !(limited || act.dynamic);
  st.started = true;

  const int sub = run.substeps;
  const double dtc = run.dt_control, dtp = dtc / sub;
  const double bound2 = run.divergence_bound * run.divergence_bound;
  const long every = run.log_every;
  Vec q = resume ? st.q : q0, v = resume ? st.v : v0;
  Vec tau_sum(nv), tau(nv), tau_mean(nv), a(nv), qn(nq);
  Mat Minv(nv, nv), Jd(nv, nv);
  long row = 0;
  out.status = 0;

  auto dyn = [&](const Vec& qq, const Vec& vv, const Vec& tt, double ts) {
    return forward_dynamics(plant, *ws, qq, vv, tt, ts);
  };
  auto dexp_inv = [&](const Vec& theta, const Vec& w) -> Vec {
    if (nq == nv) return w;
    Jd.setZero();
    pin::dIntegrate(m, q, theta, Jd, pin::ARG1);
    return Jd.partialPivLu().solve(w);
  };
  // one plant step from (q, v); `log_minv` takes M^-1 at (q_p, v_p) after the first evaluation
  auto plant_step = [&](const Vec& tq, double ts, bool log_minv) {
    if (run.integrator == 0) {
      a = dyn(q, v, tq, ts);
      if (log_minv) pin::cholesky::computeMinv(m, ws->data, Minv);
      v = v + dtp * a;
      pin::integrate(m, q, dtp * v, qn);
      q = qn;
      return;
    }
    const double h = 0.5 * dtp;
    const Vec a1 = dyn(q, v, tq, ts);
    if (log_minv) pin::cholesky::computeMinv(m, ws->data, Minv);
    const Vec k1 = v;
    const Vec th2 = h * k1, v2 = v + h * a1;
    pin::integrate(m, q, th2, qn);
    const Vec a2 = dyn(qn, v2, tq, ts + h);
    const Vec k2 = dexp_inv(th2, v2);
    const Vec th3 = h * k2, v3 = v + h * a2;
    pin::integrate(m, q, th3, qn);
    const Vec a3 = dyn(qn, v3, tq, ts + h);
    const Vec k3 = dexp_inv(th3, v3);
    const Vec th4 = dtp * k3, v4 = v + dtp * a3;
    pin::integrate(m, q, th4, qn);
    const Vec a4 = dyn(qn, v4, tq, ts + dtp);
    const Vec k4 = dexp_inv(th4, v4);
    const Vec theta = (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (dtp / 6.0);
    const Vec am = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0;
    pin::integrate(m, q, theta, qn);
    q = qn;
    v = v + dtp * am;
  };

  const long n = run.n_steps;
  for (long p = 0; p < n; ++p) {
    const double t = run.t0 + p * dtc;
    const bool logged = p % every == 0;
    const double* qr = run.q_ref + p * nq;
    const double* vr = run.v_ref + p * nv;
    const double* ar = run.a_ref + p * nv;
    if (ctrl.shared) {  // the plant's configuration pass at q, used by M-bar and the first step
      kinematics(plant, *ws, q);
      ws->kinematics_ready = true;
    }
    const Vec cmd = ctrl.step(q, v, qr, vr, ar, t, p);
    // as the Python simulator: logged for every law that reports an inertia (TDE, CTC-PD)
    const bool want_l1 = logged && run.lemma_every > 0 && (p % run.lemma_every == 0) &&
                         cspec.kind != PD && cspec.actuated.empty();
    if (!std::isfinite(cmd.squaredNorm())) {
      out.status = 1;
      out.step = p;
      out.time = t;
      out.reason = "non-finite tau";
      break;
    }
    if (logged) {
      Eigen::Map<Vec>(out.Q + row * nq, nq) = q;
      Eigen::Map<Vec>(out.V + row * nv, nv) = v;
      Eigen::Map<Vec>(out.TAUC + row * nv, nv) = cmd;
    }
    if (p == n - 1 && !run.advance_only) {
      const Vec tl = act.ideal ? cmd : act.step(cmd, dtp);
      if (logged) {
        Eigen::Map<Vec>(out.TAU + row * nv, nv) = tl;
        if (want_l1) {
          const Mat M = mass_matrix(plant, *ws, q);
          out.L1[row] = lemma1(M.inverse(), ctrl.Mbar);
        }
        ++row;
      }
      break;
    }
    const Vec v_before = v;
    if (act.ideal || !act.dynamic) {
      tau = act.ideal ? cmd : act.step(cmd, dtp);
      for (int j = 0; j < sub; ++j) {
        plant_step(tau, t + j * dtp, j == 0 && want_l1);
        if (j == 0 && want_l1) out.L1[row] = lemma1(Minv, ctrl.Mbar);
      }
      tau_mean = tau;
    } else {
      tau_sum.setZero();
      for (int j = 0; j < sub; ++j) {
        tau = act.step(cmd, dtp);
        tau_sum += tau;
        plant_step(tau, t + j * dtp, j == 0 && want_l1);
        if (j == 0 && want_l1) out.L1[row] = lemma1(Minv, ctrl.Mbar);
      }
      tau_mean = tau_sum / sub;
    }
    if (!act.ideal) ctrl.applied(tau_mean);
    if (logged) {
      Eigen::Map<Vec>(out.TAU + row * nv, nv) = tau_mean;
      Eigen::Map<Vec>(out.A + row * nv, nv) = (v - v_before) / dtc;
      ++row;
    }
    const double vv = v.squaredNorm(), qq = q.squaredNorm();
    if (!(vv <= bound2 && qq <= bound2)) {
      const bool finite = q.allFinite() && v.allFinite();
      out.status = finite ? 2 : 3;
      out.step = p + 1;
      out.time = t + dtc;
      out.reason = finite ? "above divergence_bound" : "non-finite state";
      break;
    }
  }
  out.rows = row;
  st.q = q;
  st.v = v;
}

}  // namespace biofish
