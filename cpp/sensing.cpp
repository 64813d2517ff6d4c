// The compiled sensing stage (see core.hpp: SensingSpec): the truth the sensors sample, the
// six sensors with their error models, the readings moved to the base, the three estimators
// and the estimate in the model's coordinates.  Each block names the Python it mirrors
// (biofish_pin/sensing/), which stays the readable reference; tests/test_sensing_compiled.py
// holds the two together with every error source on.
#include "core_internal.hpp"

#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/math.hpp>

#include <Eigen/LU>

#include <cmath>
#include <deque>
#include <limits>
#include <stdexcept>

namespace biofish {

namespace {

using Mat3 = Eigen::Matrix3d;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat12 = Eigen::Matrix<double, 12, 12>;
using MatH = Eigen::Matrix<double, Eigen::Dynamic, 12, 0, 3, 12>;
using VecH = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1>;

constexpr double STANDARD_GRAVITY = 9.80665;  // models.py [m/s^2]
const Vec3 NAV_GRAVITY(0.0, 0.0, -9.81);      // dead_reckoning.py: GRAVITY [m/s^2]

Mat3 rotation(const Vec3& rpy) { return pin::rpy::rpyToMatrix(rpy[0], rpy[1], rpy[2]); }

// estimation/base.py: rpy_rates, the Euler-angle rates of a base-frame rate [rad/s]
Vec3 rpy_rates(const Vec3& rpy, const Vec3& omega) {
  const Mat3 J = pin::rpy::computeRpyJacobian(rpy, pin::LOCAL);
  return J.partialPivLu().solve(omega);
}

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }

// sensors/base.py: Truth, of one frame
struct FrameTruth {
  Vec3 position = Vec3::Zero();
  Mat3 R = Mat3::Identity();
  Vec6 twist = Vec6::Zero(), accel = Vec6::Zero();
};

struct Reading {
  bool have = false;
  Vec value;
  double t_sample = 0.0;
  bool fresh = false;
};

struct Pending {
  long due;
  double t;
  Vec value;
};

struct SensorRun {
  std::deque<Pending> queue;
  Reading latest;
  Vec walk;
  long samples = 0;
  std::vector<int> noise_at, walk_at;  // each channel's columns in a row of draws
};

}  // namespace

struct SensingState {
  const SensingSpec* spec = nullptr;
  const PlantModel* plant = nullptr;
  pin::Data data;
  std::vector<SensorRun> runs;
  std::vector<int> tail_iq, tail_iv;
  pin::JointIndex root = 1;
  int base_dof = 6;
  long p = 0;
  Vec v_prev;
  bool has_v_prev = false;
  // the estimate of the last step (estimation/base.py: StateEstimate)
  Vec6 pose = Vec6::Zero(), pose_dot = Vec6::Zero();
  Vec joint_q, joint_v;
  // dead_reckoning.py's memory
  Vec tail_prev, tail_prev2, acc_filt;
  bool has_filt = false, has_omega_prev = false;
  Vec3 omega_prev = Vec3::Zero();
  // ekf.py
  Vec12 x = Vec12::Zero();
  Mat12 P = Mat12::Zero(), Q = Mat12::Zero();
  // the stage's output
  Vec q_hat, v_hat, acc;
  bool acc_ready = false;

  explicit SensingState(const PlantModel& pm) : data(pm.model) {}
};

namespace {

// ---------------------------------------------------------------- truth (sensors/base.py)

FrameTruth frame_truth(const SensingState& s, const FrameSpec& f) {
  const pin::SE3 jMf = to_se3(f.placement);
  const pin::SE3 oMf = s.data.oMi[f.parent] * jMf;
  const pin::Motion vel = jMf.actInv(s.data.v[f.parent]);
  const pin::Motion acc = jMf.actInv(s.data.a[f.parent]);
  FrameTruth out;
  out.position = oMf.translation();
  out.R = oMf.rotation();
  out.twist << vel.linear(), vel.angular();
  out.accel << acc.linear() + vel.angular().cross(vel.linear()), acc.angular();
  return out;
}

// model.py: base_pose, in the paper's order (x, y, z, roll, pitch, yaw)
Vec6 base_pose(const PlantModel& pm, const Vec& q) {
  Vec6 pose;
  if (pm.euler) {
    pose << q[0], q[1], q[2], q[5], q[4], q[3];
    return pose;
  }
  const Eigen::Quaterniond quat(q[6], q[3], q[4], q[5]);
  pose << q[0], q[1], q[2], pin::rpy::matrixToRpy(quat.toRotationMatrix());
  return pose;
}

// ---------------------------------------------------------------- sensors (models.py)

Vec ideal_reading(const SensorSpec& sp, const FrameTruth& tr, const Vec6& pose, bool base,
                  const Vec& joint_q, const Vec3& gravity, const Vec3& current, int broken) {
  Vec y;
  switch (sp.kind) {
    case IMU: {
      const Vec3 w = tr.twist.segment<3>(3), dw = tr.accel.segment<3>(3);
      const Vec3 r = sp.params.segment<3>(0);
      Vec3 f = tr.accel.segment<3>(0) + dw.cross(r);
      if (broken != 1) f += w.cross(w.cross(r));
      f -= tr.R.transpose() * gravity;
      y.resize(6);
      y << w, f;
      return y;
    }
    case DVL: {
      Vec3 v = tr.twist.segment<3>(0);
      if (sp.params[1] != 0.0) v = v - tr.R.transpose() * current;
      y = (broken == 2 ? 1.0 : 1.0 + sp.params[0]) * v;
      return y;
    }
    case PRESSURE: {
      const double depth = base ? -pose[2] : -tr.position[2];
      const double gauge = sp.params[0] * STANDARD_GRAVITY * depth - sp.params[2];
      y.resize(1);
      y[0] = gauge / (sp.params[1] * STANDARD_GRAVITY);
      return y;
    }
    case AHRS:
      y = base ? Vec3(pose.segment<3>(3)) : Vec3(pin::rpy::matrixToRpy(tr.R));
      return y;
    case ENCODERS:
      return joint_q;
    default:
      y = base ? Vec3(pose.segment<3>(0)) : tr.position;
      return y;
  }
}

// sensors/base.py: ErrorModel.apply of each channel, with the sample's row of draws
Vec corrupt(const SensorSpec& sp, SensorRun& run, const Vec& x, const double* z) {
  Vec y(x.size());
  if (sp.kind == ENCODERS) {  // one channel broadcast over every joint (quantisation only)
    const double qu = sp.quantum[0];
    for (int i = 0; i < x.size(); ++i) {
      double yi = x[i] + sp.bias0[0] + run.walk[0];
      if (qu != 0.0) yi = qu * std::nearbyint(yi / qu);
      y[i] = yi;
    }
    return y;
  }
  int k = 0;
  for (std::size_t c = 0; c < sp.channel_size.size(); ++c) {
    const int n = sp.channel_size[c];
    for (int i = 0; i < n; ++i) {
      const int j = k + i;
      double yi = x[j] + sp.bias0[j] + run.walk[j];
      if (sp.noisy[c]) yi = yi + sp.sigma[j] * z[run.noise_at[c] + i];
      if (sp.walking[c]) run.walk[j] = run.walk[j] + sp.walk_step[j] * z[run.walk_at[c] + i];
      const double qu = sp.quantum[static_cast<int>(c)];
      if (qu != 0.0) yi = qu * std::nearbyint(yi / qu);
      y[j] = yi;
    }
    k += n;
  }
  return y;
}

// sensors/base.py: Sensor.step
void sensor_step(const SensorSpec& sp, SensorRun& run, long p, double t, const Vec& ideal,
                 int broken) {
  if (p % sp.period == 0) {
    const long s = run.samples++;
    if (s >= sp.samples) throw std::runtime_error("a sensor ran past the draws of its run");
    const bool lost = sp.dropout > 0.0 && sp.uniforms[s] < sp.dropout;
    if (!lost) {
      const long delay = broken == 3 && sp.delay > 0 ? sp.delay - 1 : sp.delay;
      run.queue.push_back({p + delay, t, corrupt(sp, run, ideal, sp.draws.data() + s * sp.normals)});
    }
  }
  bool got = false;
  while (!run.queue.empty() && run.queue.front().due <= p) {
    run.latest.value = run.queue.front().value;
    run.latest.t_sample = run.queue.front().t;
    run.queue.pop_front();
    got = true;
  }
  if (got) {
    run.latest.have = true;
    run.latest.fresh = true;
  } else if (run.latest.have) {
    run.latest.fresh = false;
  }
}

// ---------------------------------------------------------------- mounts (mounting.py)

void to_base(const SensingState& s, std::vector<Reading>& out) {
  const SensingSpec& spec = *s.spec;
  const std::size_t n = spec.sensors.size();
  bool any = false;
  for (const SensorSpec& sp : spec.sensors) any = any || sp.mounted;
  if (!any) return;
  const std::vector<Reading> readings = out;
  for (std::size_t i = 0; i < n; ++i) {  // the rate and the attitude first
    const SensorSpec& sp = spec.sensors[i];
    if (!sp.mounted || !readings[i].have) continue;
    const Mat3 Rbs = sp.placement.topLeftCorner<3, 3>();
    if (sp.kind == IMU) {
      Vec value(6);
      value << Rbs * readings[i].value.segment<3>(0), Rbs * readings[i].value.segment<3>(3);
      out[i].value = value;
    } else if (sp.kind == AHRS) {
      const Mat3 R = rotation(readings[i].value.segment<3>(0)) * Rbs.transpose();
      out[i].value = Vec3(pin::rpy::matrixToRpy(R));
    }
  }
  Vec3 omega = Vec3::Zero();
  Vec3 rpy = s.pose.segment<3>(3);
  for (std::size_t i = 0; i < n; ++i) {
    if (!out[i].have) continue;
    if (spec.sensors[i].kind == IMU) omega = out[i].value.segment<3>(0);
    if (spec.sensors[i].kind == AHRS) rpy = out[i].value.segment<3>(0);
  }
  const Mat3 R = rotation(rpy);
  for (std::size_t i = 0; i < n; ++i) {
    const SensorSpec& sp = spec.sensors[i];
    if (!sp.mounted || !readings[i].have) continue;
    const Vec3 r = sp.placement.topRightCorner<3, 1>();
    const Mat3 Rbs = sp.placement.topLeftCorner<3, 3>();
    if (sp.kind == DVL) {
      out[i].value = Vec3(Rbs * readings[i].value.segment<3>(0) - omega.cross(r));
    } else if (sp.kind == PRESSURE) {
      const double dz = (R * r)[2];
      out[i].value[0] = spec.broken == 5 ? readings[i].value[0] - dz : readings[i].value[0] + dz;
    } else if (sp.kind == POSITION_FIX) {
      out[i].value = Vec3(readings[i].value.segment<3>(0) - R * r);
    }
  }
}

// ---------------------------------------------------------------- estimators (estimation/)

const Reading* find(const SensingSpec& spec, const std::vector<Reading>& rd, SensorKind kind) {
  for (std::size_t i = 0; i < spec.sensors.size(); ++i)
    if (spec.sensors[i].kind == kind) return rd[i].have ? &rd[i] : nullptr;
  return nullptr;
}

struct Estimate {
  Vec6 pose, pose_dot;
  Vec joint_q, joint_v;
};

// dead_reckoning.py: DirectEstimator._state
Estimate dead_reckoned(SensingState& s, const std::vector<Reading>& rd) {
  const SensingSpec& spec = *s.spec;
  const double dt = spec.dt;
  const Reading* ahrs = find(spec, rd, AHRS);
  const Reading* depth = find(spec, rd, PRESSURE);
  const Reading* dvl = find(spec, rd, DVL);
  const Reading* fix = find(spec, rd, POSITION_FIX);
  const Reading* imu = find(spec, rd, IMU);
  const Reading* enc = find(spec, rd, ENCODERS);
  const Vec3 rpy = ahrs ? Vec3(ahrs->value.segment<3>(0)) : Vec3(s.pose.segment<3>(3));
  const Mat3 R = rotation(rpy);
  const Vec3 pdot = dvl ? Vec3(R * dvl->value.segment<3>(0)) : Vec3(s.pose_dot.segment<3>(0));
  Vec3 pos = s.pose.segment<3>(0);
  pos[0] += pdot[0] * dt;
  pos[1] += pdot[1] * dt;
  if (fix && fix->fresh) pos[0] = fix->value[0], pos[1] = fix->value[1];
  pos[2] = depth ? -depth->value[0] : pos[2] + pdot[2] * dt;
  Vec3 rpy_d;
  if (imu)
    rpy_d = rpy_rates(rpy, imu->value.segment<3>(0));
  else
    rpy_d = (rpy - s.pose.segment<3>(3)) / dt;
  Estimate est;
  est.joint_q = enc ? enc->value : s.joint_q;
  Vec raw;
  if (spec.broken == 7)
    raw = (est.joint_q - s.tail_prev) / dt;
  else
    raw = (3.0 * est.joint_q - 4.0 * s.tail_prev + s.tail_prev2) / (2.0 * dt);
  s.tail_prev2 = s.tail_prev;
  s.tail_prev = est.joint_q;
  est.joint_v = s.joint_v + spec.tail_alpha * (raw - s.joint_v);
  est.pose << pos, rpy;
  est.pose_dot << pdot, rpy_d;
  return est;
}

// dead_reckoning.py: DirectEstimator._differenced (the pose's, then the tail's)
Vec differenced(SensingState& s, const Estimate& est) {
  const int nt = static_cast<int>(est.joint_v.size());
  Vec acc(6 + nt);
  acc.segment<6>(0) = est.pose_dot - s.pose_dot;
  acc.segment(6, nt) = est.joint_v - s.joint_v;
  acc /= s.spec->dt;
  if (!s.has_filt) {
    s.acc_filt = acc;
    s.has_filt = true;
  } else {
    s.acc_filt = s.acc_filt + s.spec->acc_beta * (acc - s.acc_filt);
  }
  return s.acc_filt;
}

Vec3 specific_force_at_origin(const Vec3& f, const Vec3& w, const Vec3& dw, const Vec3& r) {
  return f - dw.cross(r) - w.cross(w.cross(r));
}

// ekf.py: NavigationEKF._f
Vec12 ekf_f(const Vec12& x, const Vec3& f, const Vec3& w, double dt) {
  Vec12 out = x;
  const Mat3 R = rotation(x.segment<3>(6));
  out.segment<3>(0) = x.segment<3>(0) + x.segment<3>(3) * dt;
  out.segment<3>(3) = x.segment<3>(3) + (R * (f - x.segment<3>(9)) + NAV_GRAVITY) * dt;
  out.segment<3>(6) = x.segment<3>(6) + rpy_rates(x.segment<3>(6), w) * dt;
  return out;
}

Mat12 ekf_jacobian(const Vec12& x, const Vec3& f, const Vec3& w, double dt) {
  Mat12 F = Mat12::Identity();
  F.block<3, 3>(0, 3) = Mat3::Identity() * dt;
  F.block<3, 3>(3, 9) = -rotation(x.segment<3>(6)) * dt;
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k) {
    Vec12 xp = x, xm = x;
    xp[6 + k] += h;
    xm[6 + k] -= h;
    F.block<6, 1>(3, 6 + k) =
        (ekf_f(xp, f, w, dt).segment<6>(3) - ekf_f(xm, f, w, dt).segment<6>(3)) / (2 * h);
  }
  return F;
}

void ekf_update(SensingState& s, const VecH& innovation, const MatH& H, const Vec& var) {
  const Mat12& P = s.P;
  const int k = static_cast<int>(H.rows());
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3> S = H * P * H.transpose();
  for (int i = 0; i < k; ++i) S(i, i) += var[i];
  const Eigen::Matrix<double, Eigen::Dynamic, 12, 0, 3, 12> HP = H * P;
  const Eigen::Matrix<double, 12, Eigen::Dynamic, 0, 12, 3> K =
      S.partialPivLu().solve(HP).transpose();
  s.x = s.x + K * innovation;
  const Mat12 A = Mat12::Identity() - K * H;
  s.P = A * P * A.transpose() + K * var.segment(0, k).asDiagonal() * K.transpose();
}

const SensorSpec* spec_of(const SensingSpec& spec, SensorKind kind) {
  for (const SensorSpec& sp : spec.sensors)
    if (sp.kind == kind) return &sp;
  return nullptr;
}

// ekf.py: NavigationEKF.update (the measurement updates; the propagation before them)
void ekf_measure(SensingState& s, const std::vector<Reading>& rd) {
  const SensingSpec& spec = *s.spec;
  const Reading* dvl = find(spec, rd, DVL);
  if (dvl && dvl->fresh) {
    const Mat3 R = rotation(s.x.segment<3>(6));
    MatH H = MatH::Zero(3, 12);
    H.block<3, 3>(0, 3) = R.transpose();
    const double h = 1e-6;
    const Vec3 vel = s.x.segment<3>(3);
    for (int k = 0; k < 3 && spec.broken != 4; ++k) {
      Vec3 dp = s.x.segment<3>(6), dm = s.x.segment<3>(6);
      dp[k] += h;
      dm[k] -= h;
      H.col(6 + k) = (rotation(dp).transpose() * vel - rotation(dm).transpose() * vel) / (2 * h);
    }
    const VecH innov = dvl->value.segment<3>(0) - R.transpose() * vel;
    ekf_update(s, innov, H, spec_of(spec, DVL)->meas_var);
  }
  const Reading* depth = find(spec, rd, PRESSURE);
  if (depth && depth->fresh) {
    MatH H = MatH::Zero(1, 12);
    H(0, 2) = -1.0;
    VecH innov(1);
    innov[0] = depth->value[0] - (-s.x[2]);
    ekf_update(s, innov, H, spec_of(spec, PRESSURE)->meas_var);
  }
  const Reading* ahrs = find(spec, rd, AHRS);
  if (ahrs && ahrs->fresh) {
    MatH H = MatH::Zero(3, 12);
    H.block<3, 3>(0, 6) = Mat3::Identity();
    VecH innov(3);
    for (int k = 0; k < 3; ++k) innov[k] = wrap(ahrs->value[k] - s.x[6 + k]);
    ekf_update(s, innov, H, spec_of(spec, AHRS)->meas_var);
  }
  const Reading* fix = find(spec, rd, POSITION_FIX);
  if (fix && fix->fresh) {
    MatH H = MatH::Zero(3, 12);
    H.block<3, 3>(0, 0) = Mat3::Identity();
    const VecH innov = fix->value.segment<3>(0) - s.x.segment<3>(0);
    ekf_update(s, innov, H, spec_of(spec, POSITION_FIX)->meas_var);
  }
}

// the estimator's update of one step: the estimate and the acceleration it measures
Estimate estimate(SensingState& s, const std::vector<Reading>& rd, Vec& acc) {
  const SensingSpec& spec = *s.spec;
  const double dt = spec.dt;
  const Reading* imu = find(spec, rd, IMU);
  if (spec.estimator == DIFFERENCE) {
    Estimate est = dead_reckoned(s, rd);
    acc = differenced(s, est);
    return est;
  }
  if (spec.estimator == IMU_ESTIMATOR) {
    Estimate est = dead_reckoned(s, rd);
    acc = differenced(s, est);
    if (imu) {
      const Vec3 w = imu->value.segment<3>(0);
      const Vec3 dw = s.has_omega_prev ? Vec3((w - s.omega_prev) / dt) : Vec3::Zero();
      s.omega_prev = w;
      s.has_omega_prev = true;
      const Vec3 r = spec.broken == 6 ? Vec3::Zero() : spec.lever;
      acc.segment<3>(0) = rotation(est.pose.segment<3>(3)) *
                              specific_force_at_origin(imu->value.segment<3>(3), w, dw, r) +
                          NAV_GRAVITY;
    }
    return est;
  }
  // the EKF
  const Vec3 f = imu ? Vec3(imu->value.segment<3>(3)) : Vec3::Zero();
  const Vec3 w = imu ? Vec3(imu->value.segment<3>(0)) : Vec3::Zero();
  const Vec3 dw = s.has_omega_prev ? Vec3((w - s.omega_prev) / dt) : Vec3::Zero();
  s.omega_prev = w;
  s.has_omega_prev = true;
  const Vec3 f_o = specific_force_at_origin(f, w, dw, spec.lever);
  if (s.p > 0) {
    const Mat12 F = ekf_jacobian(s.x, f_o, w, dt);
    s.x = ekf_f(s.x, f_o, w, dt);
    s.P = F * s.P * F.transpose() + s.Q;
  }
  ekf_measure(s, rd);
  const Estimate tail = dead_reckoned(s, rd);  // the encoders (the rest unused)
  Estimate est;
  const Vec3 rpy = s.x.segment<3>(6);
  est.pose << s.x.segment<3>(0), rpy;
  est.pose_dot << s.x.segment<3>(3), rpy_rates(rpy, w);
  est.joint_q = tail.joint_q;
  est.joint_v = tail.joint_v;
  acc = differenced(s, est);
  acc.segment<3>(0) = rotation(rpy) * (f_o - s.x.segment<3>(9)) + NAV_GRAVITY;
  return est;
}

// ---------------------------------------------------------------- the stage (stage.py)

void start(SensingState& s, const FrameTruth& base, const Vec6& pose, const Vec& joint_q,
           const Vec& joint_v) {
  const SensingSpec& spec = *s.spec;
  s.pose = pose;
  s.pose_dot << base.R * base.twist.segment<3>(0),
      rpy_rates(pose.segment<3>(3), base.twist.segment<3>(3));
  s.joint_q = joint_q;
  s.joint_v = joint_v;
  s.tail_prev = joint_q;
  s.tail_prev2 = joint_q;
  s.has_filt = false;
  s.has_omega_prev = false;
  if (spec.estimator == EKF) {
    s.x.setZero();
    s.x.segment<3>(0) = pose.segment<3>(0);
    s.x.segment<3>(3) = s.pose_dot.segment<3>(0);
    s.x.segment<3>(6) = pose.segment<3>(3);
    s.P = spec.ekf_p0.asDiagonal();
    s.Q = spec.ekf_q.asDiagonal();
  }
}

// model.py: base_configuration, base_velocity and base_acceleration of the estimate
void coordinates(SensingState& s, const Estimate& est, const Vec& acc, bool with_acc) {
  const PlantModel& pm = *s.plant;
  const int nq = pm.model.nq, nv = pm.model.nv, nt = static_cast<int>(est.joint_q.size());
  s.q_hat.resize(nq);
  s.v_hat.resize(nv);
  const Vec3 rpy = est.pose.segment<3>(3), rpy_d = est.pose_dot.segment<3>(3);
  const Vec6 pdd = with_acc ? Vec6(acc.segment<6>(0)) : Vec6::Zero();
  Vec6 a_base;
  if (pm.euler) {
    s.q_hat.segment<6>(0) << est.pose.segment<3>(0), rpy[2], rpy[1], rpy[0];
    s.v_hat.segment<6>(0) << est.pose_dot.segment<3>(0), rpy_d[2], rpy_d[1], rpy_d[0];
    a_base << pdd.segment<3>(0), pdd[5], pdd[4], pdd[3];
  } else {
    const Mat3 R = rotation(rpy);
    const Mat3 J = pin::rpy::computeRpyJacobian(rpy, pin::LOCAL);
    const Eigen::Quaterniond quat(R);
    s.q_hat.segment<3>(0) = est.pose.segment<3>(0);
    s.q_hat.segment<4>(3) = quat.coeffs();
    const Vec3 v_lin = R.transpose() * est.pose_dot.segment<3>(0);
    s.v_hat.segment<6>(0) << v_lin, J * rpy_d;
    if (with_acc) {
      const Mat3 Jd = pin::rpy::computeRpyJacobianTimeDerivative(rpy, rpy_d, pin::LOCAL);
      const Vec3 omega = J * rpy_d;
      a_base << R.transpose() * pdd.segment<3>(0) - omega.cross(v_lin),
          J * pdd.segment<3>(3) + Jd * rpy_d;
    }
  }
  const int nb = nq - nt;
  s.q_hat.segment(nb, nt) = est.joint_q;
  s.v_hat.segment(nv - nt, nt) = est.joint_v;
  s.acc_ready = with_acc;
  if (with_acc) {
    s.acc.resize(nv);
    s.acc.segment<6>(0) = a_base;
    s.acc.segment(nv - nt, nt) = acc.segment(6, nt);
  }
}

}  // namespace

std::shared_ptr<SensingState> make_sensing(const SensingSpec& spec, const PlantModel& plant) {
  auto s = std::make_shared<SensingState>(plant);
  s->spec = &spec;
  s->plant = &plant;
  const pin::Model& m = plant.model;
  s->root = spec.frames.at(0).parent;
  for (pin::JointIndex j = 1; j < static_cast<pin::JointIndex>(m.njoints); ++j) {
    if (j == s->root) continue;
    for (int k = 0; k < m.nqs[j]; ++k) s->tail_iq.push_back(m.idx_qs[j] + k);
    for (int k = 0; k < m.nvs[j]; ++k) s->tail_iv.push_back(m.idx_vs[j] + k);
  }
  for (const SensorSpec& sp : spec.sensors) {
    SensorRun run;
    int size = 0, at = 0;
    for (std::size_t c = 0; c < sp.channel_size.size(); ++c) {
      run.noise_at.push_back(at);
      if (sp.noisy[c]) at += sp.channel_size[c];
      size += sp.channel_size[c];
    }
    for (std::size_t c = 0; c < sp.channel_size.size(); ++c) {
      run.walk_at.push_back(at);
      if (sp.walking[c]) at += sp.channel_size[c];
    }
    if (at != sp.normals) throw std::invalid_argument("a sensor's draws do not fit its channels");
    if (sp.bias0.size() != size || sp.sigma.size() != size || sp.walk_step.size() != size)
      throw std::invalid_argument("a sensor's error model does not fit its channels");
    run.walk = Vec::Zero(size);
    s->runs.push_back(run);
  }
  return s;
}

void sense(SensingState& s, const Vec& q, const Vec& v, double t, const Vec3& current) {
  const SensingSpec& spec = *s.spec;
  const PlantModel& pm = *s.plant;
  const int nv = pm.model.nv;
  const Vec a = s.has_v_prev ? Vec((v - s.v_prev) / spec.dt) : Vec(Vec::Zero(nv));
  pin::forwardKinematics(pm.model, s.data, q, v, a);
  const FrameTruth base = frame_truth(s, spec.frames[0]);
  const Vec6 pose = base_pose(pm, q);
  const int nt = static_cast<int>(s.tail_iq.size());
  Vec joint_q(nt), joint_v(nt);
  for (int i = 0; i < nt; ++i) joint_q[i] = q[s.tail_iq[i]], joint_v[i] = v[s.tail_iv[i]];
  if (s.p == 0) start(s, base, pose, joint_q, joint_v);
  const Vec3 gravity = pm.model.gravity.linear();
  std::vector<Reading> readings(spec.sensors.size());
  for (std::size_t i = 0; i < spec.sensors.size(); ++i) {
    const SensorSpec& sp = spec.sensors[i];
    const bool at_base = sp.frame == 0;
    Vec ideal;  // the truth of a sample due at this step (a mount's frame computed then only)
    if (s.p % sp.period == 0)
      ideal = ideal_reading(sp, at_base ? base : frame_truth(s, spec.frames[sp.frame]), pose,
                            at_base, joint_q, gravity, current, spec.broken);
    sensor_step(sp, s.runs[i], s.p, t, ideal, spec.broken);
    readings[i] = s.runs[i].latest;
  }
  to_base(s, readings);
  Vec acc;
  const Estimate est = estimate(s, readings, acc);
  coordinates(s, est, acc, s.p > 0);
  s.pose = est.pose;
  s.pose_dot = est.pose_dot;
  s.joint_q = est.joint_q;
  s.joint_v = est.joint_v;
  ++s.p;
  s.v_prev = v;
  s.has_v_prev = true;
}

void sense_states(const PlantModel& plant, const SensingSpec& spec, long n, const double* Q,
                  const double* V, const double* T, double* QH, double* VH, double* A) {
  const int nq = plant.model.nq, nv = plant.model.nv;
  auto s = make_sensing(spec, plant);
  for (long p = 0; p < n; ++p) {
    const double t = T[p];
    const Vec3 uw = spec.current_mean + spec.current_amp * std::sin(spec.current_omega * t);
    sense(*s, Eigen::Map<const Vec>(Q + p * nq, nq), Eigen::Map<const Vec>(V + p * nv, nv), t, uw);
    Eigen::Map<Vec>(QH + p * nq, nq) = s->q_hat;
    Eigen::Map<Vec>(VH + p * nv, nv) = s->v_hat;
    const Vec* acc = sensed_acceleration(*s);
    if (acc)
      Eigen::Map<Vec>(A + p * nv, nv) = *acc;
    else
      Eigen::Map<Vec>(A + p * nv, nv).setConstant(std::numeric_limits<double>::quiet_NaN());
  }
}

const Vec& sensed_q(const SensingState& s) { return s.q_hat; }
const Vec& sensed_v(const SensingState& s) { return s.v_hat; }
const Vec* sensed_acceleration(const SensingState& s) { return s.acc_ready ? &s.acc : nullptr; }

}  // namespace biofish
