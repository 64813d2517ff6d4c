// The compiled plant (see core.hpp): model, workspace, fluid kinematics, every built-in force
// model, forward dynamics, and the nominal-from-plant relation.  Each block names the Python
// code it mirrors; that code is the readable reference (tests/test_compiled.py).
#include "core_internal.hpp"

#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/visitor.hpp>
#include <pinocchio/math/rpy.hpp>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace biofish {

// The Pinocchio joint of a spec (a composite's children recursively).
static pin::JointModel make_joint(const JointSpec& js) {
  switch (js.type) {
    case EULER_ROOT: {
      // model.py's PX PY PZ RZ RY RX as the two joints they make: a translation, then
      // Z-Y-X Euler angles (Pinocchio's SphericalZYX: the same q, v = q-dot and motion; a
      // composite of two visits instead of six: callgrind, about a tenth of a step less)
      pin::JointModelComposite root;
      root.addJoint(pin::JointModelTranslation());
      root.addJoint(pin::JointModelSphericalZYX());
      return root;
    }
    case FREE_FLYER: return pin::JointModelFreeFlyer();
    case REVOLUTE_X: return pin::JointModelRX();
    case REVOLUTE_Y: return pin::JointModelRY();
    case REVOLUTE_Z: return pin::JointModelRZ();
    case PRISMATIC_X: return pin::JointModelPX();
    case PRISMATIC_Y: return pin::JointModelPY();
    case PRISMATIC_Z: return pin::JointModelPZ();
    case REVOLUTE_UNBOUNDED_X: return pin::JointModelRUBX();
    case REVOLUTE_UNBOUNDED_Y: return pin::JointModelRUBY();
    case REVOLUTE_UNBOUNDED_Z: return pin::JointModelRUBZ();
    case REVOLUTE_UNALIGNED: return pin::JointModelRevoluteUnaligned(js.axis);
    case PRISMATIC_UNALIGNED: return pin::JointModelPrismaticUnaligned(js.axis);
    case SPHERICAL: return pin::JointModelSpherical();
    case PLANAR: return pin::JointModelPlanar();
    case TRANSLATION: return pin::JointModelTranslation();
    case COMPOSITE: {
      if (js.children.empty()) throw std::invalid_argument("a composite joint with no joints");
      pin::JointModelComposite c;
      for (const JointSpec& child : js.children) c.addJoint(make_joint(child), to_se3(child.placement));
      return c;
    }
  }
  throw std::invalid_argument("unknown joint type");
}

// Each joint's body matrix [kg, kg m, kg m^2] in its own frame: the rigid inertia scaled by
// k_rb, plus the added mass M_A of every link frame on it and the virtual mass m_L of every
// fin frame on it, moved to the joint frame (X^T M_A X with v_frame = X v_joint; a fin's is
// m_L x^T x with x the row of X for the frame's lateral velocity).  The frames are fixed to
// their joints, so the matrices are constant; the configuration pass's composite recursion
// then gives M_rb + M_f (hydro/added_mass.py and lighthill.py: mass) with no frame Jacobian.
// Test hook 22 moves them with the frames' rotations only (their offsets forgotten).
static std::vector<Mat6> body_matrices(const pin::Model& m, double k_rb,
                                       const std::vector<pin::FrameIndex>& link_frames,
                                       const std::vector<Mat6>& MA,
                                       const std::vector<pin::FrameIndex>& fin_frames,
                                       const std::vector<double>& mL, bool broken) {
  auto to_frame = [&](const pin::Frame& fr) {  // v_frame = X v_joint
    return broken ? pin::SE3(fr.placement.rotation(), Vec3::Zero()).toActionMatrixInverse()
                  : fr.placement.toActionMatrixInverse();
  };
  std::vector<Mat6> bodies(m.njoints, Mat6::Zero());
  for (pin::JointIndex i = 1; i < (pin::JointIndex)m.njoints; ++i)
    bodies[i] = k_rb * m.inertias[i].matrix();
  for (std::size_t k = 0; k < MA.size(); ++k) {
    const pin::Frame& fr = m.frames[link_frames[k]];
    const Mat6 X = to_frame(fr);
    bodies[fr.parentJoint].noalias() += X.transpose() * MA[k] * X;
  }
  for (std::size_t f = 0; f < mL.size(); ++f) {
    const pin::Frame& fr = m.frames[fin_frames[f]];
    const Vec6 x = to_frame(fr).row(1).transpose();
    bodies[fr.parentJoint].noalias() += mL[f] * x * x.transpose();
  }
  return bodies;
}

std::shared_ptr<const PlantModel> make_plant(const PlantSpec& spec) {
  auto p = std::make_shared<PlantModel>();
  pin::Model& m = p->model;
  for (std::size_t i = 0; i < spec.joints.size(); ++i) {
    const JointSpec& js = spec.joints[i];
    const std::string name = "joint_" + std::to_string(i + 1);
    const pin::JointIndex id = m.addJoint(js.parent, make_joint(js), to_se3(js.placement), name);
    if (js.type == EULER_ROOT) p->euler = true;
    if (js.type == FREE_FLYER && js.parent == 0) p->free_flyer = true;
    m.inertias[id] = pin::Inertia(js.mass, js.lever, js.inertia);
  }
  if (m.nq > MAX_DOF || m.nv + 1 > MAX_DOF)
    throw std::invalid_argument("the compiled core handles at most 31 DOF and 32 coordinates");
  m.gravity = pin::Motion(spec.gravity, Vec3::Zero());
  p->water = spec.water;
  p->external = spec.external;
  const WaterSpec& w = spec.water;
  if (w.present && w.disturbance && !p->euler && !p->free_flyer)
    throw std::invalid_argument("the paper disturbance acts on a floating base (an Euler or free-flyer root)");
  if (w.present) {
    for (std::size_t k = 0; k < w.links.size(); ++k) {
      const LinkSpec& ls = w.links[k];
      const pin::Frame f("hydro_" + std::to_string(k), ls.frame.parent,
                         to_se3(ls.frame.placement), pin::OP_FRAME);
      const pin::FrameIndex fid = m.addFrame(f, false);
      const bool coupled = ls.linear_coupling.any() || ls.quadratic_coupling.any() ||
                           ls.speed_damping.any();
      p->links.push_back({fid, ls.volume, ls.added_mass,
                          ls.linear_damping, ls.quadratic_damping, ls.linear_coupling,
                          ls.quadratic_coupling, ls.speed_damping, ls.linear_damping_decay,
                          coupled});
    }
    for (std::size_t k = 0; k < w.fins.size(); ++k) {
      const FrameSpec& fs = w.fins[k].frame;
      const pin::Frame fin("fin_" + std::to_string(k), fs.parent, to_se3(fs.placement),
                           pin::OP_FRAME);
      p->fin_frames.push_back(m.addFrame(fin, false));
    }
    for (std::size_t k = 0; k < w.surfaces.size(); ++k) {  // after the fins (core_internal.hpp)
      const FrameSpec& fs = w.surfaces[k].frame;
      const pin::Frame sf("surface_" + std::to_string(k), fs.parent, to_se3(fs.placement),
                          pin::OP_FRAME);
      p->fin_frames.push_back(m.addFrame(sf, false));
    }
  }
  p->minus_g = -spec.gravity;
  std::vector<pin::FrameIndex> link_frames;
  std::vector<Mat6> MA;
  std::vector<double> mL;
  if (w.present && w.added_mass)
    for (const LinkModel& l : p->links) {
      link_frames.push_back(l.frame);
      MA.push_back(l.MA);
    }
  if (w.present && w.lighthill && w.broken_term != 7)
    for (const FinSpec& f : w.fins) mL.push_back(f.mL);
  p->bodies = body_matrices(m, 1.0, link_frames, MA, p->fin_frames, mL, w.broken_term == 22);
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

Vec3 current_velocity(const PlantWorkspace& ws, double t) {
  Vec3 u, du;
  current_at(ws, t, u, du);
  return u;
}

// ---------------------------------------------------------------- the configuration pass
// One forward pass over the joints (placements and motion subspaces) and one backward pass of
// composite body matrices: the composite-rigid-body algorithm (Featherstone, Rigid Body
// Dynamics Algorithms, sec. 6.2; Pinocchio's crba in its LOCAL convention) with general
// symmetric 6x6 body matrices, so that the added mass and the fins' virtual mass ride in it:
// M = M_rb + M_f in one recursion.  The force models then need no frame Jacobian: a frame's
// twist is its joint's moved to it, a frame's force is moved to its joint and projected in one
// more backward pass (project_forces).  The readable reference is the Python plant
// (plant.py, hydro/): tests/test_compiled.py holds the two together.

// joint placements liMi, oMi and the motion subspace S_i (LOCAL) of every joint into ws.S
struct ConfigForward : pin::fusion::JointUnaryVisitorBase<ConfigForward> {
  typedef boost::fusion::vector<const pin::Model&, pin::Data&, Mat6X&, const Vec&> ArgsType;
  template <typename JointModel>
  static void algo(const pin::JointModelBase<JointModel>& jmodel,
                   pin::JointDataBase<typename JointModel::JointDataDerived>& jdata,
                   const pin::Model& m, pin::Data& d, Mat6X& S, const Vec& q) {
    const pin::JointIndex i = jmodel.id();
    jmodel.calc(jdata.derived(), q);
    d.liMi[i] = m.jointPlacements[i] * jdata.M();
    const pin::JointIndex parent = m.parents[i];
    d.oMi[i] = parent > 0 ? d.oMi[parent] * d.liMi[i] : d.liMi[i];
    jmodel.jointCols(S) = jdata.S().matrix();
  }
};

// X* I X*^T: a body matrix I [kg, kg m, kg m^2] (any 6x6, linear rows first) moved from a
// joint's frame to its parent's, X = liMi, X* its action on forces (f_p = R f, n_p = R n +
// t x R f).  (The same in 3x3 blocks measured no fewer instructions: callgrind.)  Test hook
// 15 forgets t.
static Mat6 move_to_parent(const pin::SE3& X, const Mat6& I, bool broken) {
  const Mat6 Xd = broken ? pin::SE3(X.rotation(), Vec3::Zero()).toDualActionMatrix()
                         : X.toDualActionMatrix();
  const Mat6 XI = Xd.lazyProduct(I);
  return XI.lazyProduct(Xd.transpose());
}

// F[:, c0..c0+n) = Ic S_i and M[c0..c0+n, c0..c0+ns) = S_i^T F[:, c0..c0+ns) for a joint of
// N columns (Eigen::Dynamic: n)
template <int N, typename Out>
static void joint_rows(const Mat6& Ic, const Mat6X& S, Mat6X& F, int c0, int ns,
                       Eigen::PlainObjectBase<Out>& out, int n = N) {
  const Eigen::Matrix<double, 6, N, 0, 6, N == Eigen::Dynamic ? 6 : N> Si = S.middleCols(c0, n);
  F.middleCols(c0, n).noalias() = Ic * Si;
  out.block(c0, c0, n, ns).noalias() = Si.transpose().lazyProduct(F.middleCols(c0, ns));
}

// out := the joint-space inertia of the body matrices `bodies` over the placements and
// subspaces of the last configuration pass (upper triangle and its mirror); Ic and F are
// scratch.  Test hook 15 drops the joint placements' translation from the composite's move to
// the parent joint.
template <typename Out>
static void composite_inertia(const pin::Model& m, const pin::Data& d, const Mat6X& S,
                              const std::vector<Mat6>& bodies, std::vector<Mat6>& Ic, Mat6X& F,
                              Eigen::PlainObjectBase<Out>& out, bool broken) {
  Ic = bodies;
  out.resize(m.nv, m.nv);
  for (pin::JointIndex i = (pin::JointIndex)m.njoints - 1; i > 0; --i) {
    const int c0 = m.idx_vs[i], n = m.nvs[i], ns = d.nvSubtree[i];
    // F_i = Ic_i S_i, M[i, subtree] = S_i^T F[subtree], fixed-size for 1 and 6 columns (a
    // revolute or prismatic joint, a free or Euler root; callgrind: 460 fewer instructions a
    // step than the dynamic-size products)
    if (n == 1)
      joint_rows<1>(Ic[i], S, F, c0, ns, out);
    else if (n == 6)
      joint_rows<6>(Ic[i], S, F, c0, ns, out);
    else
      joint_rows<Eigen::Dynamic>(Ic[i], S, F, c0, ns, out, n);
    const pin::JointIndex parent = m.parents[i];
    if (parent == 0) continue;
    const pin::SE3& X = d.liMi[i];
    Ic[parent] += move_to_parent(X, Ic[i], broken);
    const Mat6X Fi = F.middleCols(c0, ns);  // the subtree's force columns, to the parent
    if (broken)
      pin::forceSet::se3Action(pin::SE3(X.rotation(), Vec3::Zero()), Fi, F.middleCols(c0, ns));
    else
      pin::forceSet::se3Action(X, Fi, F.middleCols(c0, ns));
  }
  out.template triangularView<Eigen::StrictlyLower>() =
      out.transpose().template triangularView<Eigen::StrictlyLower>();
}

// Q += the generalized force of the per-joint wrenches fj (each in its joint's frame, the
// frames' forces moved there), in one backward pass; fj is consumed
static void project_forces(const pin::Model& m, const pin::Data& d, const Mat6X& S,
                           std::vector<pin::Force>& fj, Vec& Q) {
  for (pin::JointIndex i = (pin::JointIndex)m.njoints - 1; i > 0; --i) {
    const int c0 = m.idx_vs[i], n = m.nvs[i];
    Q.segment(c0, n).noalias() += S.middleCols(c0, n).transpose() * fj[i].toVector();
    const pin::JointIndex parent = m.parents[i];
    if (parent > 0) fj[parent] += d.liMi[i].act(fj[i]);
  }
}

// a wrench f = (force, moment) [N, N m] at frame fid, in the frame's axes, onto its joint
static void add_frame_force(const pin::Model& m, PlantWorkspace& ws, pin::FrameIndex fid,
                            const Vec6& f) {
  const pin::Frame& fr = m.frames[fid];
  ws.fj[fr.parentJoint] += fr.placement.act(pin::Force(f));
}

// a frame's rotation in the world and its LOCAL twist from its joint's (data.v: the
// nonLinearEffects pass)
static Eigen::Matrix3d frame_rotation(const pin::Model& m, const pin::Data& d, pin::FrameIndex fid) {
  const pin::Frame& fr = m.frames[fid];
  return d.oMi[fr.parentJoint].rotation() * fr.placement.rotation();
}
static Vec6 frame_velocity(const pin::Model& m, const pin::Data& d, pin::FrameIndex fid) {
  const pin::Frame& fr = m.frames[fid];
  return fr.placement.actInv(d.v[fr.parentJoint]).toVector();
}

// The LOCAL spatial acceleration of a frame at zero generalized acceleration, from the
// nonLinearEffects pass just before (its a_gf[i] = a_i + X_i0 (-g)): the acceleration a
// forwardKinematics(q, v, 0) would give, with no second pass over the tree
static Vec6 frame_acceleration(const PlantModel& p, const pin::Data& d, pin::FrameIndex fid) {
  const pin::Frame& fr = p.model.frames[fid];
  const pin::JointIndex i = fr.parentJoint;
  pin::Motion a = d.a_gf[i];
  if (p.water.broken_term != 14)  // test hook 14
    a.linear() -= d.oMi[i].rotation().transpose() * p.minus_g;  // X_i0 (-g)
  return fr.placement.actInv(a).toVector();
}

// returns true when the water is still at t; the frame rotations come from kinematics() at
// the same q, the twists and accelerations from the nonLinearEffects pass at (q, v)
static bool fluid_update(const PlantModel& p, PlantWorkspace& ws, double t) {
  Vec3 uw, duw;
  current_at(ws, t, uw, duw);
  const bool still = !(uw.any() || duw.any());
  for (std::size_t k = 0; k < p.links.size(); ++k) {
    ws.acc[k] = frame_acceleration(p, ws.data, p.links[k].frame);
    ws.vel[k] = frame_velocity(p.model, ws.data, p.links[k].frame);
    if (still) {
      ws.vr[k] = ws.vel[k];
      ws.dnu[k].setZero();
    } else {
      relative(ws.R[k], ws.vel[k], uw, duw, ws.vr[k], ws.dnu[k]);
    }
  }
  for (std::size_t f = 0; f < p.fin_frames.size(); ++f) {
    ws.vel_f[f] = frame_velocity(p.model, ws.data, p.fin_frames[f]);
    ws.acc_f[f] = frame_acceleration(p, ws.data, p.fin_frames[f]);
    if (still) {
      ws.vr_f[f] = ws.vel_f[f];
      ws.dnu_f[f].setZero();
    } else {
      relative(ws.R_f[f], ws.vel_f[f], uw, duw, ws.vr_f[f], ws.dnu_f[f]);
    }
  }
  return still;
}

// ---------------------------------------------------------------- force models

static Vec6 cross_force(const Vec6& nu, const Vec6& f) {  // nu x* f (added_mass.py)
  Vec6 out;
  const Vec3 u = nu.head<3>(), w = nu.tail<3>();
  out.head<3>() = w.cross(f.head<3>());
  out.tail<3>() = w.cross(f.tail<3>()) + u.cross(f.head<3>());
  return out;
}

constexpr double kPi = 3.14159265358979323846;

// Q0: every force at zero generalized acceleration (hydro/base.py: ForceModelSum.force)
static void fluid_force(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                        double t, bool still) {
  const WaterSpec& w = p.water;
  const pin::Model& m = p.model;
  ws.Q0.setZero();
  for (pin::Force& f : ws.fj) f.setZero();
  const int broken = w.broken_term;
  for (std::size_t k = 0; k < p.links.size(); ++k) {
    const LinkModel& l = p.links[k];
    Vec6 f = Vec6::Zero();
    if (w.restoring && broken != 4)  // restoring.py: buoyancy rho V (-g) at the centre
      f.head<3>() = (w.density * l.volume) * (ws.R[k].transpose() * p.minus_g);
    if (w.added_mass) {  // added_mass.py
      const Vec6 h = l.MA * ws.vr[k];
      const double sc = broken == 1 ? -1.0 : 1.0;
      if (w.added_mass_coriolis) {
        Vec6 c = cross_force(ws.vr[k], h);
        if (!w.munk_moment && broken != 17) {  // minus the entries of C_A PVS sets to zero
          const Vec6& n = ws.vr[k];
          c(0) -= h(2) * n(4) - h(1) * n(5);
          c(1) -= h(0) * n(5);
          c(2) += h(0) * n(4);
          c(4) -= -h(2) * n(0) + h(0) * n(2);
          c(5) -= h(1) * n(0) - h(0) * n(1);
        }
        // one expression, as before the switches: the textbook path is bit for bit unchanged
        f -= l.MA * (ws.acc[k] - ws.dnu[k]) + sc * c;
      } else {
        f -= l.MA * (ws.acc[k] - ws.dnu[k]);
      }
    }
    if (w.damping) {  // damping.py
      const double qd = broken == 2 ? 0.0 : 1.0;
      const Vec6& n = ws.vr[k];
      if (l.decay.any() && broken != 20) {  // Dl exp(-c U_r)
        const Vec6 dl = l.Dl.array() * (-l.decay.array() * n.segment<3>(0).norm()).exp();
        f.array() -= (dl.array() + qd * l.Dq.array() * n.array().abs()) * n.array();
      } else {
        f.array() -= (l.Dl.array() + qd * l.Dq.array() * n.array().abs()) * n.array();
      }
      if (l.coupled) {
        const Vec6 nn = n.array().abs() * n.array();
        f.noalias() -= (l.Xl + std::abs(n(0)) * l.Du) * n;
        if (broken != 16) f.noalias() -= l.Xq * nn;
      }
    }
    add_frame_force(m, ws, l.frame, f);
  }
  if (w.hull_lift_drag || w.crossflow) {  // hull.py, at the hull link's centre
    const int k = w.hull_link;
    const Vec6& n = ws.vr[k];
    Vec6 f = Vec6::Zero();
    const double u = n(0), wv = n(2), speed2 = n.segment<3>(0).squaredNorm();
    if (w.hull_lift_drag && speed2 > 0.0) {
      const double alpha = std::atan2(wv, u);
      const double ar = w.hull_diameter * w.hull_diameter / w.hull_area;
      const double cl = kPi * ar / (1.0 + std::sqrt(1.0 + 0.25 * ar * ar)) * alpha;
      const double cd = w.hull_cd0 + cl * cl / (kPi * w.hull_oswald * ar);
      const double qd = 0.5 * w.density * speed2 * w.hull_area * w.hull_factor;
      const double drag = qd * cd, lift = (broken == 18 ? -qd : qd) * cl;
      f(0) = -std::cos(alpha) * drag + std::sin(alpha) * lift;
      f(2) = -std::sin(alpha) * drag - std::cos(alpha) * lift;
    }
    if (w.crossflow) {
      const double vy = n(1), r = n(5), L = w.hull_length;
      double y = 0.0, nm = 0.0;
      if (w.crossflow_pvs) {  // PVS's 21 stations, L/20 apart
        const double dx = L / 20.0;
        double x = -0.5 * L;
        for (int i = 0; i < 21; ++i) {
          const double s = vy + x * r;
          y += std::abs(s) * s * dx;
          nm += x * std::abs(s) * s * dx;
          x += dx;
        }
      } else {  // two-point Gauss on each side of the sign change: exact
        const double g0 = 0.5 - 0.5 / std::sqrt(3.0), g1 = 0.5 + 0.5 / std::sqrt(3.0);
        double cuts[3] = {-0.5 * L, 0.5 * L, 0.5 * L};
        int nc = 2;
        if (r != 0.0 && -0.5 * L < -vy / r && -vy / r < 0.5 * L) {
          cuts[1] = -vy / r;
          nc = 3;
        }
        for (int c = 0; c + 1 < nc; ++c) {
          const double lo = cuts[c], width = cuts[c + 1] - lo;
          for (const double g : {g0, g1}) {
            const double x = lo + g * width, s = vy + x * r;
            y += 0.5 * width * std::abs(s) * s;
            nm += 0.5 * width * x * std::abs(s) * s;
          }
        }
      }
      const double c = -0.5 * w.density * w.hull_diameter * w.hull_cd2d * w.hull_factor;
      f(1) += c * y;
      if (broken != 19) f(5) += c * nm;
    }
    add_frame_force(m, ws, p.links[k].frame, f);
  }
  if (w.froude_krylov && !still) {  // froude_krylov.py
    Vec3 uw, duw;
    current_at(ws, t, uw, duw);
    if (duw.any())
      for (std::size_t k = 0; k < p.links.size(); ++k) {
        const Vec3 fl = (w.density * p.links[k].volume) *
                        (broken == 5 ? Vec3(ws.R[k] * duw) : Vec3(ws.R[k].transpose() * duw));
        Vec6 f = Vec6::Zero();
        f.head<3>() = fl;
        add_frame_force(m, ws, p.links[k].frame, f);
      }
  }
  if (w.lighthill)  // lighthill.py, at each fin (acceleration part in M_f)
    for (std::size_t f = 0; f < w.fins.size(); ++f) {
      const double fm = w.fins[f].m, fmL = w.fins[f].mL;
      const double u = ws.vr_f[f][0], wv = ws.vr_f[f][1];
      const Vec3 om = ws.vel_f[f].tail<3>();
      const double wdot0 = ws.acc_f[f][1] - ws.dnu_f[f][1];
      Vec3 F;
      F[0] = 0.5 * fm * wv * wv + (broken == 3 ? 0.0 : fmL * wv * om[2]);
      F[1] = -fm * u * wv - fmL * wdot0;
      F[2] = -fmL * wv * om[0];
      Vec6 wr = Vec6::Zero();
      wr.head<3>() = F;
      add_frame_force(m, ws, p.fin_frames[f], wr);
    }
  for (std::size_t k = 0; k < w.surfaces.size(); ++k) {  // lift_drag.py: surface_wrench
    const SurfaceSpec& s = w.surfaces[k];
    const std::size_t f = w.fins.size() + k;
    const Vec3 u = ws.vr_f[f].segment<3>(0);
    const double speed = u.norm();
    if (speed <= 0.01 || (!s.reversible && s.forward.dot(u) <= 0.0)) continue;
    const Vec3 span = s.forward.cross(s.upward).normalized();
    const double sin_sweep = std::min(std::max(span.dot(u) / speed, -1.0), 1.0);
    const double cos2 = 1.0 - sin_sweep * sin_sweep;
    const Vec3 in_plane = u - u.dot(span) * span;
    const double plane_speed = in_plane.norm();
    if (plane_speed == 0.0) continue;
    const Vec3 drag_dir = -in_plane / plane_speed;
    const Vec3 lift = span.cross(in_plane).normalized();
    const double cos_alpha = std::min(std::max(lift.dot(s.upward), -1.0), 1.0);
    double alpha = lift.dot(s.forward) >= 0.0 ? s.a0 + std::acos(cos_alpha)
                                              : s.a0 - std::acos(cos_alpha);
    while (std::abs(alpha) > 0.5 * kPi) alpha = alpha > 0 ? alpha - kPi : alpha + kPi;
    const double q = 0.5 * s.rho * plane_speed * plane_speed;
    const double st = broken == 21 ? 1e300 : s.alpha_stall;
    auto stalled = [&](double slope, double stall_slope) {
      if (alpha > st) return (slope * st + stall_slope * (alpha - st)) * cos2;
      if (alpha < -st) return (-slope * st + stall_slope * (alpha + st)) * cos2;
      return slope * alpha * cos2;
    };
    double cl = stalled(s.cla, s.cla_stall), cm = stalled(s.cma, s.cma_stall);
    if (alpha > st) {
      cl = std::max(0.0, cl);
      cm = std::max(0.0, cm);
    } else if (alpha < -st) {
      cl = std::min(0.0, cl);
      cm = std::min(0.0, cm);
    }
    const double cd = std::abs(stalled(s.cda, s.cda_stall));
    const Vec3 F = cl * q * s.area * lift + cd * q * s.area * drag_dir;
    const Vec3 M = cm * q * s.area * span;
    Vec6 wr;
    wr << F, M;
    add_frame_force(m, ws, p.fin_frames[f], wr);
  }
  project_forces(m, ws.data, ws.S, ws.fj, ws.Q0);
  if (w.disturbance) {  // disturbance.py: -d = k1 x + k2 sign(x) - k3 sin(w t)
    const double s = ws.disturbance_scale;
    const double k1 = s * w.k1, k2 = s * w.k2, k3 = s * w.k3;
    const double sn = k3 * std::sin(w.omega * t);
    const double sg = broken == 6 ? -1.0 : 1.0;
    auto sign = [sg](double x) { return sg * (x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0)); };
    if (p.euler) {
      const Vec& x = w.disturbance_state == 0 ? q : v;
      for (int i = 0; i < 6; ++i) ws.Q0[i] += k1 * x[i] + k2 * sign(x[i]) - sn;
    } else if (p.free_flyer) {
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
}

// The configuration-only part of a plant evaluation (plant.py: _assemble, first half):
// data.M := M_rb + M_f (symmetric) in one composite pass, the frames' rotations in ws.R, ws.R_f
void kinematics(const PlantModel& p, PlantWorkspace& ws, const Vec& q) {
  const pin::Model& m = p.model;
  pin::Data& d = ws.data;
  for (pin::JointIndex i = 1; i < (pin::JointIndex)m.njoints; ++i)
    ConfigForward::run(m.joints[i], d.joints[i], ConfigForward::ArgsType(m, d, ws.S, q));
  composite_inertia(m, d, ws.S, p.bodies, ws.Ic, ws.F, d.M, p.water.broken_term == 15);
  if (p.water.present) {
    for (std::size_t k = 0; k < p.links.size(); ++k)
      ws.R[k] = frame_rotation(m, d, p.links[k].frame);
    for (std::size_t f = 0; f < p.fin_frames.size(); ++f)
      ws.R_f[f] = frame_rotation(m, d, p.fin_frames[f]);
  }
  if (p.external && p.external->mass) {
    ws.Mx.resize(0, 0);
    p.external->mass(q, ws.Mx);
    if (ws.Mx.size()) d.M += ws.Mx;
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
    const bool still = fluid_update(p, ws, t);
    fluid_force(p, ws, q, v, t, still);
    b -= ws.Q0;
  }
  if (p.external && p.external->force) {
    ws.Qx = Vec::Zero(m.nv);
    p.external->force(q, v, t, ws.Qx);
    b -= ws.Qx;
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

NominalRelation relate(const PlantModel& truth, const PlantModel& nom) {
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
  // the nominal's fluid mass on the plant's frames (test hook 8: left out of M-bar)
  const bool wet = nom.water.present, fluid = truth.water.broken_term != 8;
  std::vector<pin::FrameIndex> link_frames;
  std::vector<Mat6> MA;
  for (std::size_t l = 0; l < truth.links.size(); ++l) {
    const pin::Frame &fa = a.frames[truth.links[l].frame];
    if (wet) {
      const pin::Frame& fb = b.frames[nom.links[l].frame];
      if (fa.parentJoint != fb.parentJoint || !same_placement(fa.placement, fb.placement)) return r;
    }
    if (wet && nom.water.added_mass && fluid) {
      link_frames.push_back(truth.links[l].frame);
      MA.push_back(nom.links[l].MA);
    }
  }
  const std::size_t nf = truth.water.fins.size();  // the Lighthill fins (not the surfaces)
  const bool nom_fins = wet && nom.water.lighthill;
  if (nom_fins && nom.water.fins.size() != nf) return r;
  std::vector<double> mL;
  for (std::size_t f = 0; f < nf; ++f) {
    if (nom_fins) {
      const pin::Frame &fa = a.frames[truth.fin_frames[f]], &fb = b.frames[nom.fin_frames[f]];
      if (fa.parentJoint != fb.parentJoint || !same_placement(fa.placement, fb.placement))
        return r;
      if (fluid) mL.push_back(nom.water.fins[f].mL);
    }
  }
  r.shared = true;
  r.k_rb = k;
  r.bodies = body_matrices(a, k, link_frames, MA, truth.fin_frames, mL, false);
  // M-bar = k M exactly when every nominal body matrix is k times the plant's
  Col ba(36 * r.bodies.size()), bb(ba.size());
  for (std::size_t i = 0; i < r.bodies.size(); ++i) {
    ba.segment<36>(36 * i) = Eigen::Map<const Eigen::Matrix<double, 36, 1>>(truth.bodies[i].data());
    bb.segment<36>(36 * i) = Eigen::Map<const Eigen::Matrix<double, 36, 1>>(r.bodies[i].data());
  }
  const double kb = proportional(ba, bb, k);
  r.proportional = !std::isnan(kb) && std::abs(kb - k) <= 1e-14 * std::abs(k);
  return r;
}

// M-bar(q) from the true plant's kinematics() at the same q (requires relate().shared): the
// plant's own matrix times r when M-bar = r M exactly, else the composite pass over the
// nominal's body matrices with the plant's placements
void nominal_inertia(const NominalRelation& r, const PlantModel& truth, PlantWorkspace& ws,
                     Mat& Mbar) {
  const bool external_mass = truth.external && truth.external->mass && ws.Mx.size();
  if (r.proportional && !external_mass) {
    Mbar = r.k_rb * ws.data.M;
    return;
  }
  composite_inertia(truth.model, ws.data, ws.S, r.bodies, ws.Ic, ws.F, Mbar,
                    truth.water.broken_term == 15);
}

}  // namespace biofish
