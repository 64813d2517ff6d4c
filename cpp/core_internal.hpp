// Internal to the compiled core: the plant's model/workspace classes and what the closed loop
// (loop.cpp) needs of the plant (plant.cpp).  Two translation units compile in parallel.
#pragma once

#include "core.hpp"

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <memory>
#include <utility>
#include <vector>

namespace biofish {

namespace pin = pinocchio;
using Mat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, MAX_DOF>;

inline pin::SE3 to_se3(const Mat4& T) {
  return pin::SE3(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
}

// The columns of a frame's Jacobian its supporting joints move: (first column, count) spans
using ColumnSpans = std::vector<std::pair<int, int>>;

struct LinkModel {
  pin::FrameIndex frame;
  ColumnSpans cols;
  double volume;
  Mat6 MA;
  Vec6 Dl, Dq;
  Mat6 Xl, Xq, Du;       // off-diagonal and forward-speed damping (LinkSpec)
  Vec6 decay = Vec6::Zero();  // the linear damping's fading with speed [s/m] (LinkSpec)
  bool coupled = false;  // any of them nonzero
  int lead = 0;  // the Jacobian's nonzero columns lie in 0..lead-1
  // a frame on a free-flyer root only (the base): its LOCAL Jacobian J0 is constant (the
  // free flyer's velocity is its own body twist), and so is its added-mass term MA0 =
  // J0^T M_A J0 on the leading columns
  bool fixed = false;
  Mat6X J0;
  Mat6 MA0 = Mat6::Zero();
};

class PlantModel {
 public:
  pin::Model model;
  // restoring.py's buoyancy model (point masses rho V_k at the centres, gravity reversed) is
  // a point force rho V_k (-g) at each centre: Q_b = sum_k J_k^T (R_k^T rho V_k (-g), 0)
  Vec3 minus_g = Vec3::Zero();  // -g [m/s^2]
  WaterSpec water;
  std::vector<LinkModel> links;
  // the tracked frames: one per water.fins, then one per water.surfaces (from index
  // water.fins.size())
  std::vector<pin::FrameIndex> fin_frames;
  std::vector<ColumnSpans> fin_cols;
  bool euler = false;       // the root is model.py's Euler composite
  bool free_flyer = false;  // the root is a free flyer
  std::shared_ptr<const ExternalForces> external;
};

class PlantWorkspace {
 public:
  explicit PlantWorkspace(const PlantModel& p)
      : data(p.model), nv(p.model.nv) {
    const std::size_t n = p.links.size();
    J.assign(n, Mat6X::Zero(6, nv));
    for (std::size_t k = 0; k < n; ++k)
      if (p.links[k].fixed) J[k] = p.links[k].J0;
    vel.assign(n, Vec6::Zero());
    acc.assign(n, Vec6::Zero());
    vr.assign(n, Vec6::Zero());
    dnu.assign(n, Vec6::Zero());
    R.assign(n, Eigen::Matrix3d::Identity());
    const std::size_t nf = p.fin_frames.size();
    Jf.assign(nf, Mat6X::Zero(6, nv));
    vel_f.assign(nf, Vec6::Zero());
    acc_f.assign(nf, Vec6::Zero());
    vr_f.assign(nf, Vec6::Zero());
    dnu_f.assign(nf, Vec6::Zero());
    R_f.assign(nf, Eigen::Matrix3d::Identity());
    Mf = Mat::Zero(nv, nv);
    Mrb = Mat::Zero(nv, nv);
    Q0 = Vec::Zero(nv);
    current_mean = p.water.current_mean;
    current_amp = p.water.current_amp;
    current_omega = p.water.current_omega;
  }
  pin::Data data;
  int nv;
  std::vector<Mat6X> J;
  std::vector<Vec6> vel, acc, vr, dnu;
  std::vector<Eigen::Matrix3d> R;
  std::vector<Mat6X> Jf;  // per fin
  std::vector<Vec6> vel_f, acc_f, vr_f, dnu_f;
  std::vector<Eigen::Matrix3d> R_f;
  Mat Mf, Mrb;  // fluid part and rigid-body part of the mass matrix
  Mat Mx;       // the external (Python) force models' mass matrix
  Vec Q0, Qx;
  bool kinematics_ready = false;  // crba, frame Jacobians and M_f done at the next q (simulate)
  Vec3 current_mean, current_amp;
  double current_omega = 0.0, disturbance_scale = 1.0;
};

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
  std::vector<double> fin_mL;  // nominal virtual mass of each fin [kg] (zero when off)
};


// The water's velocity in the world at t [m/s] (the workspace's current).
Vec3 current_velocity(const PlantWorkspace& ws, double t);

// The configuration-only part of a plant evaluation (crba, frame Jacobians, M_f) at q.
void kinematics(const PlantModel& p, PlantWorkspace& ws, const Vec& q);
NominalRelation relate(const PlantModel& truth, const PlantModel& nom);
// M-bar(q) from the true plant's kinematics() at the same q (requires relate().shared)
void nominal_inertia(const NominalRelation& r, const PlantModel& truth, const PlantWorkspace& ws,
                     Mat& Mbar);

// ---------------------------------------------------------------- the sensing stage (sensing.cpp)
// The stage's memory (sensors, estimator) over a plant; sense() takes the true state of one
// control step and leaves what the law reads: q-hat, v-hat and (from the second step) the
// estimator's acceleration.
struct SensingState;
std::shared_ptr<SensingState> make_sensing(const SensingSpec& spec, const PlantModel& plant);
void sense(SensingState& s, const Vec& q, const Vec& v, double t, const Vec3& current);
const Vec& sensed_q(const SensingState& s);
const Vec& sensed_v(const SensingState& s);
const Vec* sensed_acceleration(const SensingState& s);  // nullptr: none yet

}  // namespace biofish
