// Internal to the compiled core: the plant's model/workspace classes and what the closed loop
// (loop.cpp) needs of the plant (plant.cpp).  Two translation units compile in parallel.
#pragma once

#include "core.hpp"

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/spatial.hpp>

#include <memory>
#include <utility>
#include <vector>

namespace biofish {

namespace pin = pinocchio;
using Mat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, MAX_DOF>;

inline pin::SE3 to_se3(const Mat4& T) {
  return pin::SE3(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
}

struct LinkModel {
  pin::FrameIndex frame;
  double volume;
  Mat6 MA;
  Vec6 Dl, Dq;
  Mat6 Xl, Xq, Du;       // off-diagonal and forward-speed damping (LinkSpec)
  Vec6 decay = Vec6::Zero();  // the linear damping's fading with speed [s/m] (LinkSpec)
  bool coupled = false;  // any of them nonzero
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
  // each joint's body matrix (plant.cpp: body_matrices): rigid inertia, added mass, fin mass
  std::vector<Mat6> bodies;
  bool euler = false;       // the root is model.py's Euler composite
  bool free_flyer = false;  // the root is a free flyer
  std::shared_ptr<const ExternalForces> external;
};

class PlantWorkspace {
 public:
  explicit PlantWorkspace(const PlantModel& p)
      : data(p.model), nv(p.model.nv) {
    const std::size_t n = p.links.size();
    S = Mat6X::Zero(6, nv);
    F = Mat6X::Zero(6, nv);
    fj.assign(p.model.njoints, pin::Force::Zero());
    vel.assign(n, Vec6::Zero());
    acc.assign(n, Vec6::Zero());
    vr.assign(n, Vec6::Zero());
    dnu.assign(n, Vec6::Zero());
    R.assign(n, Eigen::Matrix3d::Identity());
    const std::size_t nf = p.fin_frames.size();
    vel_f.assign(nf, Vec6::Zero());
    acc_f.assign(nf, Vec6::Zero());
    vr_f.assign(nf, Vec6::Zero());
    dnu_f.assign(nf, Vec6::Zero());
    R_f.assign(nf, Eigen::Matrix3d::Identity());
    Q0 = Vec::Zero(nv);
    current_mean = p.water.current_mean;
    current_amp = p.water.current_amp;
    current_omega = p.water.current_omega;
  }
  pin::Data data;
  int nv;
  // the configuration pass (plant.cpp): every joint's motion subspace (LOCAL) in its columns;
  // the composite body matrices and the force columns (scratch); the wrenches per joint
  Mat6X S, F;
  std::vector<Mat6> Ic;
  std::vector<pin::Force> fj;
  std::vector<Vec6> vel, acc, vr, dnu;  // per link
  std::vector<Eigen::Matrix3d> R;
  std::vector<Vec6> vel_f, acc_f, vr_f, dnu_f;  // per fin and surface
  std::vector<Eigen::Matrix3d> R_f;
  Mat Mx;       // the external (Python) force models' mass matrix
  Vec Q0, Qx;
  bool kinematics_ready = false;  // the configuration pass done at the next q (simulate)
  Vec3 current_mean, current_amp;
  double current_omega = 0.0, disturbance_scale = 1.0;
};

// ---------------------------------------------------------------- nominal from the true plant
// A nominal plant with the true plant's kinematics (every nominal family of the package: the
// parameters change, the geometry does not) has the same joint placements and subspaces at
// the same q, and its mass matrix is linear in its body matrices.  M-bar then follows from the
// true plant's configuration pass at the same q: the composite pass over the nominal's body
// matrices (no second forward pass), or the plant's own M times r when every nominal body
// matrix is r times the true one (the uniform family: the paper's 80 %).  The general path
// (the nominal's own mass_matrix) stays for every other nominal.
struct NominalRelation {
  bool shared = false;     // same kinematics, rigid inertias proportional
  double k_rb = 1.0;
  bool proportional = false;  // M-bar = k_rb M: every nominal body matrix k_rb times the plant's
  std::vector<Mat6> bodies;   // the nominal's body matrices on the plant's frames
};


// The water's velocity in the world at t [m/s] (the workspace's current).
Vec3 current_velocity(const PlantWorkspace& ws, double t);

// The configuration-only part of a plant evaluation (placements, M = M_rb + M_f) at q.
void kinematics(const PlantModel& p, PlantWorkspace& ws, const Vec& q);
NominalRelation relate(const PlantModel& truth, const PlantModel& nom);
// M-bar(q) from the true plant's kinematics() at the same q (requires relate().shared)
void nominal_inertia(const NominalRelation& r, const PlantModel& truth, PlantWorkspace& ws,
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
