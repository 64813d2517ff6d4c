// The compiled closed loop (see core.hpp): actuator, controllers (TDE, CTC-PD, PD), the
// Lemma-1 margin and the loop with its sub-steps, integrators and divergence guard.  Each
// block names the Python code it mirrors (tests/test_compiled.py holds them together).
#include "core_internal.hpp"

#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/SVD>

namespace biofish {

// ---------------------------------------------------------------- actuator (actuator.py)

// np.interp: x clamped to [xp_0, xp_n], linear between the points
static double interp(double x, const Vec& xp, const Vec& fp) {
  const int n = static_cast<int>(xp.size());
  if (x <= xp[0]) return fp[0];
  if (x >= xp[n - 1]) return fp[n - 1];
  int j = static_cast<int>(std::upper_bound(xp.data(), xp.data() + n, x) - xp.data()) - 1;
  const double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
  return slope * (x - xp[j]) + fp[j];
}

static double first_order(double value, double target, double h, double T) {
  return T <= 0.0 ? target : target + std::exp(-h / T) * (value - target);
}

// actuators/allocation.py: the weighted least-norm outputs of the free actuators
static const Mat& allocation_matrix(const ActuatorSpec& a) {
  return a.B_alloc.size() ? a.B_alloc : a.B;
}

static Vec solve_free(const ActuatorSpec& a, const Vec& tau, const std::vector<int>& free) {
  const Mat& B = allocation_matrix(a);
  const int nv = static_cast<int>(B.rows()), k = static_cast<int>(free.size());
  Mat Bf(nv, k), BW(nv, k);
  for (int c = 0; c < k; ++c) {
    Bf.col(c) = B.col(free[c]);
    BW.col(c) = B.col(free[c]) * a.winv[free[c]];
  }
  const Mat A = BW * Bf.transpose();
  Eigen::JacobiSVD<Mat> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec& sv = svd.singularValues();
  const double cut = 1e-15 * (sv.size() ? sv[0] : 0.0);  // numpy.linalg.pinv's rcond
  Vec inv = Vec::Zero(sv.size());
  for (int i = 0; i < sv.size(); ++i)
    if (sv[i] > cut) inv[i] = 1.0 / sv[i];
  const Vec y = svd.matrixV() * (inv.asDiagonal() * (svd.matrixU().transpose() * tau));
  Vec f = Bf.transpose() * y;
  for (int c = 0; c < k; ++c) f[c] *= a.winv[free[c]];
  return f;
}

static Vec allocate(const ActuatorSpec& a, const Vec& lower, const Vec& upper, const Vec& tau) {
  const int m = static_cast<int>(a.B.cols());
  Vec f = Vec::Zero(m);
  std::vector<char> is_free(m, 1);
  Vec rest = tau;
  for (int it = 0; it < m; ++it) {
    std::vector<int> free;
    for (int i = 0; i < m; ++i)
      if (is_free[i]) free.push_back(i);
    const Vec ff = solve_free(a, rest, free);
    for (size_t c = 0; c < free.size(); ++c) f[free[c]] = ff[c];
    if (a.broken == 2) break;
    bool any = false;
    for (int i : free) {
      if (f[i] < lower[i]) { f[i] = lower[i]; is_free[i] = 0; any = true; }
      else if (f[i] > upper[i]) { f[i] = upper[i]; is_free[i] = 0; any = true; }
    }
    if (!any) break;
    rest = tau;
    bool left = false;
    for (int i = 0; i < m; ++i) {
      if (!is_free[i]) rest -= allocation_matrix(a).col(i) * f[i];
      else left = true;
    }
    if (!left) break;
  }
  if (a.broken == 2) return f.cwiseMax(lower).cwiseMin(upper);
  return f;
}

// actuators/thrusters.py: ThrustModel.command_for (kinds 0-2; fins and propellers read the
// flow: ActuatorState::flow_command)
static double command_for(const ActuatorSpec& a, int i, double f) {
  switch (a.kind[i]) {
    case 0:
      return std::min(std::max(f, a.lower[i]), a.upper[i]);
    case 1:
      return std::min(std::max(f, a.cmd_min[i]), a.cmd_max[i]);
    default: {
      const double x = std::min(std::max(f, a.lower[i]), a.upper[i]);
      if (x == 0.0) return 0.0;
      if (a.broken == 3) return x / std::max(a.upper[i], -a.lower[i]);
      return x > 0.0 ? interp(x, a.inv_pos_f[i], a.inv_pos_u[i])
                     : interp(x, a.inv_neg_f[i], a.inv_neg_u[i]);
    }
  }
}

struct ActuatorState {
  const ActuatorSpec* spec;
  Vec state;
  bool dynamic, ideal;
  // allocation and actuator dynamics: each actuator's output, command and internal state
  // (rotor speed, lagged command, a fin's deflection, a propeller's rpm), sized at the first
  // step
  Vec outputs, commands, inner, last_cmd;
  bool have_last = false;
  // fins and propellers (flow.py): the base's twist and its twist relative to the water last
  // observed, and the output ranges they give
  bool flow = false;
  Vec6 nu = Vec6::Zero(), nu_r = Vec6::Zero();
  Vec lo, hi;

  void size_outputs() {
    const ActuatorSpec& a = *spec;
    const int m = static_cast<int>(a.B.cols());
    if (outputs.size() == m) return;
    outputs = Vec::Zero(m);
    commands = Vec::Zero(m);
    inner = Vec::Zero(m);
    lo = a.lower;
    hi = a.upper;
    fgain = Vec::Zero(m);
    finc = Vec::Zero(m);
  }
  Vec fgain, finc;  // each fin's 1/2 rho U_f^2 A C_L,delta [N/rad] and the flow's incidence
  // fins.py: ControlFin.update_range
  void fin_flow(int i) {
    const Mat& fr = spec->flow_frame;
    Vec3 u = nu_r.segment<3>(0);
    const bool local = spec->flow_params(i, 2) != 0.0;
    if (local) u = u + Vec3(nu_r.tail<3>()).cross(Vec3(fr(i, 0), fr(i, 1), fr(i, 2)));
    const double along = u.dot(Vec3(fr(i, 6), fr(i, 7), fr(i, 8)));
    const double across = u.dot(Vec3(fr(i, 3), fr(i, 4), fr(i, 5)));
    fgain[i] = (along * along + across * across) * spec->flow_params(i, 0);
    finc[i] = local && fgain[i] != 0.0 ? std::atan2(across, along) : 0.0;
  }
  // propeller.py: Propeller.advance_speed and _coefficients
  double advance_speed(int i) const {
    const Mat& pp = spec->flow_params;
    const Mat& fr = spec->flow_frame;
    const double speed = pp(i, 11) != 0.0 ? nu.segment<3>(0).norm()
                                           : nu_r.segment<3>(0).dot(Vec3(fr(i, 3), fr(i, 4), fr(i, 5)));
    return (1.0 - pp(i, 8)) * speed;
  }
  double propeller(int i, int power, double c0, double cmax, double rpm) const {
    const Mat& pp = spec->flow_params;
    const double n = rpm / 60.0, D = pp(i, 0);
    const double scale = pp(i, 10) * std::pow(D, power);
    if (n > 0.0) {
      const double slope = (cmax - c0) / pp(i, 5) * advance_speed(i) / D;
      return scale * (c0 * std::abs(n) * n + slope * std::abs(n));
    }
    return scale * c0 * std::abs(n) * n;
  }
  double thrust(int i, double rpm) const {
    return propeller(i, 4, spec->flow_params(i, 1), spec->flow_params(i, 3), rpm);
  }
  double torque(int i, double rpm) const {
    return propeller(i, 5, spec->flow_params(i, 2), spec->flow_params(i, 4), rpm);
  }
  // thrust_actuator.py: ThrustActuator.observe (a free-flyer root: v[:6] is the base's twist)
  void observe(const Vec& q, const Vec& v, const Vec3& uw) {
    size_outputs();
    nu = v.segment<6>(0);
    nu_r = nu;
    if (uw.any()) {
      const Eigen::Quaterniond quat(q[6], q[3], q[4], q[5]);
      nu_r.segment<3>(0) -= quat.toRotationMatrix().transpose() * uw;
    }
    const ActuatorSpec& a = *spec;
    for (int i = 0; i < static_cast<int>(a.kind.size()); ++i) {
      if (a.kind[i] == 3) {
        fin_flow(i);
        lo[i] = fgain[i] * (-a.flow_params(i, 1) - finc[i]);
        hi[i] = fgain[i] * (a.flow_params(i, 1) - finc[i]);
      } else if (a.kind[i] == 4) {
        const double net = 1.0 - a.flow_params(i, 7), nmax = a.flow_params(i, 6);
        lo[i] = net * thrust(i, -nmax);
        hi[i] = std::max(net * thrust(i, nmax), 0.0);
      }
    }
  }
  // fins.py / propeller.py: command_for in the flow now
  double flow_command(int i, double f) const {
    const Mat& pp = spec->flow_params;
    if (spec->kind[i] == 3) {
      const double k = fgain[i], dmax = pp(i, 1);
      if (k <= 0.0) return 0.0;
      return std::min(std::max(f / k + finc[i], -dmax), dmax);
    }
    const double D = pp(i, 0), rho = pp(i, 10), nmax = pp(i, 6);
    const double x = std::min(std::max(f, lo[i]), hi[i]) / (1.0 - pp(i, 7));
    const double a = rho * std::pow(D, 4) * pp(i, 1);
    double n;
    if (x < 0.0) {
      n = -std::sqrt(-x / a);
    } else {
      const double b = rho * std::pow(D, 4) * (pp(i, 3) - pp(i, 1)) / pp(i, 5) *
                       advance_speed(i) / D;
      n = (-b + std::sqrt(b * b + 4.0 * a * x)) / (2.0 * a);
    }
    return std::min(std::max(60.0 * n, -nmax), nmax);
  }
  // flow.py: FlowModel.wrench, [F; p x F] (+ a propeller's shaft torque about its axis)
  Vec6 flow_wrench(int i) const {
    const Mat& fr = spec->flow_frame;
    const Vec3 p(fr(i, 0), fr(i, 1), fr(i, 2)), ax(fr(i, 3), fr(i, 4), fr(i, 5));
    Vec6 w;
    if (spec->kind[i] == 3) {
      const double d = inner[i] - finc[i], k = fgain[i];
      const Vec3 c(fr(i, 6), fr(i, 7), fr(i, 8));
      const Vec3 F = spec->broken == 4 ? Vec3(k * d * ax) : Vec3(k * d * ax - k * d * d * c);
      w << F, p.cross(F);
      return w;
    }
    const Vec3 F = (1.0 - spec->flow_params(i, 7)) * thrust(i, inner[i]) * ax;
    w << F, p.cross(F);
    if (spec->broken != 5) w.tail<3>() += spec->flow_params(i, 9) * torque(i, inner[i]) * ax;
    return w;
  }
  Vec step(const Vec& cmd, double h) {
    const ActuatorSpec& a = *spec;
    if (a.B.size() > 0) return thrust_step(cmd, h);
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
  // actuators/thrust_actuator.py: ThrustActuator.step
  Vec thrust_step(const Vec& cmd, double h) {
    const ActuatorSpec& a = *spec;
    const int m = static_cast<int>(a.B.cols());
    size_outputs();
    if (!have_last || last_cmd.size() != cmd.size() || (last_cmd.array() != cmd.array()).any()) {
      const Vec f = allocate(a, lo, hi, cmd);
      for (int i = 0; i < m; ++i)
        commands[i] = a.kind[i] >= 3 ? flow_command(i, f[i]) : command_for(a, i, f[i]);
      last_cmd = cmd;
      have_last = true;
    }
    for (int i = 0; i < m; ++i) {
      const double T = a.broken == 1 ? 0.0 : a.lag[i];
      const double u = commands[i];
      switch (a.kind[i]) {
        case 0:
          outputs[i] = std::min(std::max(u, a.lower[i]), a.upper[i]);
          break;
        case 1: {
          const double c = std::min(std::max(u, a.cmd_min[i]), a.cmd_max[i]);
          const double target = std::copysign(std::sqrt(std::abs(c) / a.gain[i]), c);
          inner[i] = first_order(inner[i], target, h, T);
          outputs[i] = a.gain[i] * inner[i] * std::abs(inner[i]);
          break;
        }
        case 2:
          inner[i] = first_order(inner[i], std::min(std::max(u, -1.0), 1.0), h, T);
          outputs[i] = interp(inner[i], a.curve_u[i], a.curve_f[i]);
          break;
        case 3: {  // fins.py: ControlFin.step
          const double dmax = a.flow_params(i, 1);
          inner[i] = first_order(inner[i], std::min(std::max(u, -dmax), dmax), h, T);
          outputs[i] = fgain[i] * (inner[i] - finc[i]);
          break;
        }
        default: {  // propeller.py: Propeller.step
          const double nmax = a.flow_params(i, 6);
          inner[i] = first_order(inner[i], std::min(std::max(u, -nmax), nmax), h, T);
          outputs[i] = (1.0 - a.flow_params(i, 7)) * thrust(i, inner[i]);
        }
      }
    }
    if (!flow) {
      state = a.B * outputs;
      return state;
    }
    state = Vec::Zero(a.B.rows());
    for (int i = 0; i < m; ++i)
      if (a.kind[i] < 3) state += a.B.col(i) * outputs[i];
    for (int i = 0; i < m; ++i)
      if (a.kind[i] >= 3) state.segment<6>(0) += flow_wrench(i);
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
  PlantWorkspace* plant_ws = nullptr;
  bool shared = false;
  int nv, nq;
  // TDE (tde.py)
  Mat tau_buf, macc_buf;
  long count = 0;
  bool has_prev = false, has_prev2 = false, has_filt = false;
  Vec prev_q, prev_v, prev_aref, prev_tau, prev2_q, acc_filt;
  Mat prev_Mbar, Mbar;
  Vec e, de;
  // the auxiliary law's state (auxiliary.py): integral of e, s0, adaptive gain, STA integral
  Vec z, s0, gain, nu, beta;
  bool has_s0 = false, has_beta = false;
  // the M-bar scale (adaptation.py) and the last L + 1 acceleration estimates
  Vec scale, prev_w;
  Mat acc_ring;
  long acc_count = 0;
  // behind a sensing stage: the estimator's acceleration of the step just finished
  // (stage.py: ProvidedAcceleration; nullptr: none yet)
  const Vec* provided = nullptr;

  // joint space (tde.py: actuated): S the actuated, H the other coordinates
  std::vector<int> S, H;
  int m = 0;  // size of the law's coordinates (nv, or |S|)
  // the q index of each coordinate of S when every one is on a vector-space joint (nq = nv:
  // revolute, prismatic, ...), whose difference is q - q_ref; empty otherwise
  std::vector<int> qS;
  Mat MSS, MSH, MHH, X;  // effective()'s blocks (preallocated: a step makes no allocation)

  void reset() {
    const ControllerSpec& c = *spec;
    S = c.actuated;
    H.clear();
    for (int i = 0; i < nv; ++i)
      if (std::find(S.begin(), S.end(), i) == S.end()) H.push_back(i);
    m = S.empty() ? nv : static_cast<int>(S.size());
    qS.clear();
    const pin::Model& md = model->model;
    for (const int i : S)
      for (pin::JointIndex j = 1; j < static_cast<pin::JointIndex>(md.njoints); ++j)
        if (md.idx_vs[j] <= i && i < md.idx_vs[j] + md.nvs[j] && md.nqs[j] == md.nvs[j])
          qS.push_back(md.idx_qs[j] + (i - md.idx_vs[j]));
    if (qS.size() != S.size()) qS.clear();
    tau_buf = Mat::Zero(c.delay_steps, m);
    macc_buf = Mat::Zero(c.delay_steps, m);
    count = 0;
    has_prev = has_prev2 = has_filt = false;
    z = Vec::Zero(m);
    has_s0 = has_beta = false;
    if (c.aux == 2) gain = Vec::Constant(m, c.aux_params[0]);
    nu = Vec::Zero(m);
    if (c.adapt == 1) scale = Vec::Constant(m, c.adapt_params[5]);
    acc_ring = Mat::Zero(c.delay_steps + 1, m);
    acc_count = 0;
    ratio_k = proportional_ratio();
  }

  static double sat(double x) { return std::min(1.0, std::max(-1.0, x)); }
  static double sgn(double x) { return static_cast<double>((x > 0.0) - (x < 0.0)); }
  static double sig(double x, double a) { return std::pow(std::abs(x), a) * sgn(x); }

  // The integral sliding variable s = de + Kd e + Kp int(e) - s0 (auxiliary.py: sliding)
  Vec sliding(const Vec& kp, const Vec& kd) {
    const Vec sigma = de + (kd.array() * e.array()).matrix() + (kp.array() * z.array()).matrix();
    if (!has_s0) {
      s0 = sigma;
      has_s0 = true;
    }
    z = z + spec->dt * e;
    return sigma - s0;
  }

  // The auxiliary law u of one step (auxiliary.py), on the law's coordinates
  Vec auxiliary(const Vec& kp, const Vec& kd) {
    const ControllerSpec& c = *spec;
    const double dt = c.dt;
    const Vec& P = c.aux_params;
    Vec u = -(kd.array() * de.array() + kp.array() * e.array()).matrix();
    if (c.aux == 0) return u;
    if (c.aux == 4) {  // terminal sliding mode
      const double g = P[0], K = P[1], Kr = P[2], phi = P[3], es = P[4];
      if (!has_beta) {
        beta.resize(m);
        for (int i = 0; i < m; ++i) beta[i] = std::pow(kp[i] / kd[i] * es, g) / es;
        has_beta = true;
      }
      const double g2 = c.broken_term == 12 ? g : 2.0 - g;
      for (int i = 0; i < m; ++i) {
        const double s = e[i] + sig(de[i], g) / beta[i];
        u[i] = -(beta[i] / g) * sig(de[i], g2) - Kr * s - K * sat(s / (phi / kd[i]));
      }
      return u;
    }
    const Vec s = sliding(kp, kd);
    if (c.aux == 1) {  // sliding mode
      const double K = P[0], phi = P[1], sign = c.broken_term == 9 ? -1.0 : 1.0;
      for (int i = 0; i < m; ++i) u[i] -= sign * K * sat(s[i] / phi);
    } else if (c.aux == 2) {  // adaptive sliding mode
      const double phi = P[1], eps = P[2], up = P[3], down = P[4], kmin = P[5], kmax = P[6];
      for (int i = 0; i < m; ++i) {
        u[i] -= gain[i] * sat(s[i] / phi);
        const double a = std::abs(s[i]);
        double rate = a > eps ? up * a : -down / std::max(a, 0.01 * eps);
        if (c.broken_term == 10 && a <= eps) rate = -rate;
        gain[i] = std::min(kmax, std::max(kmin, gain[i] + dt * rate));
      }
    } else if (c.aux == 3) {  // super-twisting
      const double k1 = P[0], k2 = P[1], phi = P[2];
      for (int i = 0; i < m; ++i) {
        const double w = sat(s[i] / phi);
        u[i] -= k1 * std::sqrt(std::abs(s[i])) * w + (c.broken_term == 11 ? 0.0 : nu[i]);
        nu[i] += dt * k2 * w;
      }
    }
    return u;
  }

  // One normalised-gradient step of the M-bar scale (adaptation.py: update): `acc` the
  // estimate of qdd(p), `w` the commanded acceleration of step p
  void adapt_update(const Vec& acc, const Vec& w) {
    const Vec& P = spec->adapt_params;
    const double mu = P[0], delta = P[1], d0 = P[2], cmin = P[3], cmax = P[4];
    const long L1 = spec->delay_steps + 1;
    acc_ring.row(acc_count % L1) = acc.transpose();
    ++acc_count;
    if (acc_count < L1) return;
    const Vec x = w - acc_ring.row(acc_count % L1).transpose();  // the oldest: qdd(p - L)
    const Vec err = acc - w;
    const double xx = x.dot(x);
    if (std::sqrt(xx) <= d0) return;
    const double norm = delta + (spec->broken_term == 13 ? 0.0 : xx);
    double c = scale[0];
    c = c - mu * c * x.dot(err) / norm;
    scale.setConstant(std::min(cmax, std::max(cmin, c)));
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

  // r with M-bar = r M exactly, M the true plant's at the same q: the nominal from the plant's
  // own pass with the rigid and the fluid parts scaled alike (the uniform nominal family),
  // times the adaptation's scale (set by step()); NaN otherwise.  ratio_k, the nominal's
  // part, is fixed for a run (set by reset())
  double ratio = std::numeric_limits<double>::quiet_NaN();
  double ratio_k = std::numeric_limits<double>::quiet_NaN();
  double proportional_ratio() const {
    const ControllerSpec& c = *spec;
    // (a force model in Python with a mass part adds to the plant's M, not to M-bar)
    if (c.kind != TDE || !shared || !relation.proportional || !c.actuated.empty() ||
        c.inertia_mode == 1 || (model->external && model->external->mass))
      return std::numeric_limits<double>::quiet_NaN();
    return relation.k_rb;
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
      return Mbar.lazyProduct(cmd) + b;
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
      if (c.sensing) {  // the estimator's, unfiltered (the law's own estimator is not used)
        if (provided)
          acc = *provided;
        else
          have = false;
      } else if (c.estimator == 0) {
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
        if (c.alpha < 1.0 && !c.sensing) {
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
        macc_buf.row(slot) = prev_Mbar.lazyProduct(acc - prev_aref).transpose();
        ++count;
        if (c.adapt == 1) adapt_update(acc, prev_w);
      }
    }
    Vec kp = c.kp, kd = c.kd, aref = Eigen::Map<const Vec>(ar, nv);
    if (S.empty()) {
      errors(q, v, qr, vr);
      Mbar = inertia(q);
    } else {  // the law on S only: its errors, gains, reference and effective inertia
      Vec es(m), des(m), kps(m), kds(m), as(m);
      if (qS.empty()) {
        errors(q, v, qr, vr);
        for (int i = 0; i < m; ++i) es[i] = e[S[i]], des[i] = de[S[i]];
      } else {  // vector-space joints: q - q_ref, no difference over the whole configuration
        for (int i = 0; i < m; ++i) es[i] = q[qS[i]] - qr[qS[i]], des[i] = v[S[i]] - vr[S[i]];
      }
      for (int i = 0; i < m; ++i) kps[i] = kp[S[i]], kds[i] = kd[S[i]], as[i] = aref[S[i]];
      e = es, de = des, kp = kps, kd = kds, aref = as;
      effective(inertia(q), Mbar);
    }
    if (c.adapt == 1) Mbar = scale.asDiagonal() * Mbar;
    ratio = c.adapt == 1 && c.broken_term != 14 ? scale[0] * ratio_k : ratio_k;  // 14: forgotten
    const Vec u = auxiliary(kp, kd);
    // coefficient-based products: Eigen's GEMM kernel costs more than the arithmetic at
    // these sizes (it showed in a perf profile of the step)
    Vec tau = Mbar.lazyProduct(u);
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
    prev_w = aref + u;
    prev_tau = tau;
    has_prev = true;
    if (S.empty()) return tau;
    Vec full = Vec::Zero(nv);
    for (int i = 0; i < m; ++i) full[S[i]] = tau[i];
    return full;
  }

  // M seen at the actuated coordinates: M_SS - M_SH M_HH^-1 M_HS (tde.py: effective_inertia),
  // with M_HH's Cholesky factor (a mass matrix block is symmetric positive definite)
  void effective(const Mat& M, Mat& out) {
    const int h = static_cast<int>(H.size());
    MSS.resize(m, m), MSH.resize(m, h), MHH.resize(h, h);
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < m; ++j) MSS(i, j) = M(S[i], S[j]);
      for (int j = 0; j < h; ++j) MSH(i, j) = M(S[i], H[j]);
    }
    for (int i = 0; i < h; ++i)
      for (int j = 0; j < h; ++j) MHH(i, j) = M(H[i], H[j]);
    X = MSH.transpose();
    const Eigen::LLT<Mat> llt(MHH);
    if (llt.info() == Eigen::Success) {
      for (int j = 0; j < m; ++j) {  // column by column: the matrix solve's blocked kernels
        auto col = X.col(j);          // cost more than the arithmetic at these sizes
        llt.solveInPlace(col);
      }
    } else  // not positive definite (a degenerate nominal): the pivoted LU, as NumPy's solve
      X = MHH.partialPivLu().solve(X);
    out = MSS;
    out.noalias() -= MSH.lazyProduct(X);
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

template <int N>
static double lemma1_fixed(const Mat& Minv, const Mat& Mbar) {
  Eigen::Matrix<double, N, N> X = Minv * Mbar;
  X.diagonal().array() -= 1.0;
  return spectral_norm(X);
}

// Lemma 1's margin ||M^-1 Mbar - I||_2 (control/lemma.py); fixed-size arithmetic (unrolled by
// Eigen) for a rigid vehicle (nv = 6) and for six base DOF with one or two joints
static double lemma1(const Mat& Minv, const Mat& Mbar) {
  switch (Minv.rows()) {
    case 6: return lemma1_fixed<6>(Minv, Mbar);
    case 7: return lemma1_fixed<7>(Minv, Mbar);
    case 8: return lemma1_fixed<8>(Minv, Mbar);
    default: break;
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
  std::shared_ptr<SensingState> sensing;  // the law's sensing stage (none: the exact state)
};

std::shared_ptr<LoopState> make_loop_state() { return std::make_shared<LoopState>(); }
std::tuple<Vec, Vec> loop_state_qv(const LoopState& s) { return {s.q, s.v}; }

static void set_actuator_flags(ActuatorState& act, const ActuatorSpec& aspec) {
  act.spec = &aspec;
  const bool limited =
      aspec.limits.array().isFinite().any() || (aspec.passive.array() != 0.0).any();
  act.dynamic = aspec.time_constant > 0.0 || aspec.rate_limit.array().isFinite().any() ||
                aspec.B.size() > 0;
  act.ideal = !(limited || act.dynamic);
  act.flow = std::any_of(aspec.kind.begin(), aspec.kind.end(), [](int k) { return k >= 3; });
}

// The plant side of one control step (simulation.py): the actuator, the plant sub-steps with
// the integrator, the log of the step and the divergence guard.  simulate() drives it with a
// compiled controller, Stepper with a command computed in Python.
struct PlantLoop {
  const PlantModel& plant;
  PlantWorkspace& ws;
  ActuatorState& act;
  const RunSpec& run;
  Vec& q;
  Vec& v;
  const pin::Model& m;
  const int nq, nv, sub;
  const double dtc, dtp, bound2;
  Vec tau, tau_sum, tau_mean, a, qn;
  Mat Minv, Jd;
  // M-bar = r M exactly at this step (the controller says so: ControllerState::ratio), so
  // Lemma 1's margin is |r - 1| with no M^-1 and no norm; NaN: unknown, computed in full
  double mbar_ratio = std::numeric_limits<double>::quiet_NaN();

  PlantLoop(const PlantModel& p, PlantWorkspace& w, ActuatorState& ac, const RunSpec& r, Vec& qq,
            Vec& vv)
      : plant(p), ws(w), act(ac), run(r), q(qq), v(vv), m(p.model), nq(m.nq), nv(m.nv),
        sub(r.substeps), dtc(r.dt_control), dtp(r.dt_control / r.substeps),
        bound2(r.divergence_bound * r.divergence_bound), tau(nv), tau_sum(nv), tau_mean(nv),
        a(nv), qn(nq), Minv(nv, nv), Jd(nv, nv) {}

  Vec dyn(const Vec& qq, const Vec& vv, const Vec& tt, double ts) {
    return forward_dynamics(plant, ws, qq, vv, tt, ts);
  }
  Vec dexp_inv(const Vec& theta, const Vec& w) {
    if (nq == nv) return w;
    Jd.setZero();
    pin::dIntegrate(m, q, theta, Jd, pin::ARG1);
    return Jd.partialPivLu().solve(w);
  }
  // one plant step from (q, v); `log_minv` takes M^-1 at (q_p, v_p) after the first evaluation
  void plant_step(const Vec& tq, double ts, bool log_minv) {
    if (run.integrator == 0) {
      a = dyn(q, v, tq, ts);
      if (log_minv) pin::cholesky::computeMinv(m, ws.data, Minv);
      v = v + dtp * a;
      pin::integrate(m, q, dtp * v, qn);
      q = qn;
      return;
    }
    const double h = 0.5 * dtp;
    const Vec a1 = dyn(q, v, tq, ts);
    if (log_minv) pin::cholesky::computeMinv(m, ws.data, Minv);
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
  }

  // Control step at time t under command `cmd`: logs (q, v, cmd) into row `row` when `logged`,
  // then applies it (the last step of a run is logged, not integrated).  `Mbar`: the
  // controller's inertia for the Lemma-1 margin of this step (nullptr: none).  Returns the
  // status (0: go on, 1: non-finite command, 2: above the bound, 3: non-finite state) and
  // sets out.step/time/reason; `row` counts the rows written.
  int advance(const Vec& cmd, double t, long p, bool logged, bool last, const Mat* Mbar,
              RunOut& out, long& row) {
    if (!std::isfinite(cmd.squaredNorm())) {
      out.step = p;
      out.time = t;
      out.reason = "non-finite tau";
      return 1;
    }
    if (logged) {
      Eigen::Map<Vec>(out.Q + row * nq, nq) = q;
      Eigen::Map<Vec>(out.V + row * nv, nv) = v;
      Eigen::Map<Vec>(out.TAUC + row * nv, nv) = cmd;
    }
    const bool known = logged && Mbar != nullptr && !std::isnan(mbar_ratio);
    if (known) out.L1[row] = std::abs(mbar_ratio - 1.0);  // ||(r - 1) I||_2
    const bool want_l1 = logged && Mbar != nullptr && !known;
    if (last) {
      if (act.flow) act.observe(q, v, current_velocity(ws, t));
      const Vec tl = act.ideal ? cmd : act.step(cmd, dtp);
      tau_mean = tl;
      if (logged) {
        Eigen::Map<Vec>(out.TAU + row * nv, nv) = tl;
        if (want_l1) {
          const Mat M = mass_matrix(plant, ws, q);
          out.L1[row] = lemma1(M.inverse(), *Mbar);
        }
        ++row;
      }
      return 0;
    }
    const Vec v_before = v;
    if (act.ideal || !act.dynamic) {
      tau = act.ideal ? cmd : act.step(cmd, dtp);
      for (int j = 0; j < sub; ++j) {
        plant_step(tau, t + j * dtp, j == 0 && want_l1);
        if (j == 0 && want_l1) out.L1[row] = lemma1(Minv, *Mbar);
      }
      tau_mean = tau;
    } else {
      tau_sum.setZero();
      for (int j = 0; j < sub; ++j) {
        if (act.flow) act.observe(q, v, current_velocity(ws, t + j * dtp));
        tau = act.step(cmd, dtp);
        tau_sum += tau;
        plant_step(tau, t + j * dtp, j == 0 && want_l1);
        if (j == 0 && want_l1) out.L1[row] = lemma1(Minv, *Mbar);
      }
      tau_mean = tau_sum / sub;
    }
    if (logged) {
      Eigen::Map<Vec>(out.TAU + row * nv, nv) = tau_mean;
      Eigen::Map<Vec>(out.A + row * nv, nv) = (v - v_before) / dtc;
      ++row;
    }
    const double vv = v.squaredNorm(), qq = q.squaredNorm();
    if (!(vv <= bound2 && qq <= bound2)) {
      const bool finite = q.allFinite() && v.allFinite();
      out.step = p + 1;
      out.time = t + dtc;
      out.reason = finite ? "above divergence_bound" : "non-finite state";
      return finite ? 2 : 3;
    }
    return 0;
  }
};

void simulate(const PlantModel& plant, const ControllerSpec& cspec, const ActuatorSpec& aspec,
              const RunSpec& run, const Vec& q0, const Vec& v0, const WaterOverride& water,
              RunOut& out, LoopState* state) {
  LoopState local;
  LoopState& st = state ? *state : local;
  const bool resume = st.started;
  const int nq = plant.model.nq, nv = plant.model.nv;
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
    // M-bar from the plant's own pass needs the law to read the true q
    if (cspec.kind == TDE && cspec.inertia_mode == 0 && !cspec.noise_q && !cspec.sensing) {
      ctrl.relation = relate(plant, *cspec.nominal);
      ctrl.shared = ctrl.relation.shared;
      ctrl.plant_ws = ws.get();
    }
    if (cspec.kind == CTC_PD || (cspec.kind == TDE && cspec.inertia_mode == 0 && !ctrl.shared))
      ctrl.nominal_ws = make_workspace(*cspec.nominal);
    ctrl.reset();
    if (cspec.sensing) st.sensing = make_sensing(*cspec.sensing, plant);
    st.act = ActuatorState{&aspec, Vec::Zero(nv), false, false};
    st.q = q0;
    st.v = v0;
  }
  set_actuator_flags(st.act, aspec);
  st.started = true;

  PlantLoop loop(plant, *ws, st.act, run, st.q, st.v);
  const long every = run.log_every;
  // as the Python simulator: logged for every law that reports an inertia (TDE, CTC-PD)
  const bool l1_law = run.lemma_every > 0 && cspec.kind != PD && cspec.actuated.empty();
  long row = 0;
  out.status = 0;
  const long n = run.n_steps;
  for (long p = 0; p < n; ++p) {
    const long pg = run.p0 + p;  // the step's index in the whole run (logs, noise)
    const double t = run.t0 + p * run.dt_control;
    const bool logged = pg % every == 0;
    const double* qr = run.q_ref + p * nq;
    const double* vr = run.v_ref + p * nv;
    const double* ar = run.a_ref + p * nv;
    if (ctrl.shared) {  // the plant's configuration pass at q, used by M-bar and the first step
      kinematics(plant, *ws, st.q);
      ws->kinematics_ready = true;
    }
    Vec cmd;
    if (st.sensing) {  // stage.py: SensedController.step
      SensingState& sn = *st.sensing;
      const SensingSpec& ss = *cspec.sensing;
      const Vec3 uw = ss.current_mean + ss.current_amp * std::sin(ss.current_omega * t);
      sense(sn, st.q, st.v, t, uw);
      ctrl.provided = sensed_acceleration(sn);
      cmd = ctrl.step(sensed_q(sn), sensed_v(sn), qr, vr, ar, t, pg);
      if (logged && out.QM) {
        Eigen::Map<Vec>(out.QM + row * nq, nq) = sensed_q(sn);
        Eigen::Map<Vec>(out.VM + row * nv, nv) = sensed_v(sn);
      }
    } else {
      cmd = ctrl.step(st.q, st.v, qr, vr, ar, t, pg);
    }
    const bool want_l1 = l1_law && pg % run.lemma_every == 0;
    const bool last = p == n - 1 && !run.advance_only;
    if (logged && out.E) {  // the tracking error q (-) q_ref of the logged row
      Eigen::Map<Vec> e(out.E + row * nv, nv);
      const Eigen::Map<const Vec> qref(qr, nq);
      if (nq == nv)
        e = st.q - qref;
      else
        pin::difference(plant.model, qref, st.q, e);
    }
    loop.mbar_ratio = ctrl.ratio;  // NaN but for TDE on a proportional nominal
    out.status =
        loop.advance(cmd, t, pg, logged, last, want_l1 ? &ctrl.Mbar : nullptr, out, row);
    if (out.status != 0 || last) break;
    if (!st.act.ideal) ctrl.applied(loop.tau_mean);
  }
  out.rows = row;
}

// ---------------------------------------------------------------- a loop with a Python law

struct Stepper::Impl {
  std::shared_ptr<const PlantModel> plant;
  ActuatorSpec aspec;
  RunSpec run;
  std::shared_ptr<PlantWorkspace> ws;
  ActuatorState act;
  Vec q, v;
  RunOut out;
  long p = 0, row = 0;
  std::unique_ptr<PlantLoop> loop;
};

Stepper::Stepper(std::shared_ptr<const PlantModel> plant, const ActuatorSpec& act,
                 const RunSpec& run, const Vec& q0, const Vec& v0, const WaterOverride& water,
                 const RunOut& out)
    : impl(std::make_unique<Impl>()) {
  Impl& s = *impl;
  s.plant = std::move(plant);
  s.aspec = act;
  s.run = run;
  s.ws = make_workspace(*s.plant);
  set_override(*s.ws, water);
  s.act = ActuatorState{&s.aspec, Vec::Zero(s.plant->model.nv), false, false};
  set_actuator_flags(s.act, s.aspec);
  s.q = q0;
  s.v = v0;
  s.out = out;
  s.loop = std::make_unique<PlantLoop>(*s.plant, *s.ws, s.act, s.run, s.q, s.v);
}

Stepper::~Stepper() = default;

int Stepper::step(const Vec& cmd, const Mat* Mbar) {
  Impl& s = *impl;
  if (s.out.status != 0 || s.p >= s.run.n_steps) return -1;
  const long p = s.p;
  const double t = s.run.t0 + p * s.run.dt_control;
  const bool logged = p % s.run.log_every == 0;
  const bool want_l1 = Mbar && s.run.lemma_every > 0 && p % s.run.lemma_every == 0;
  const bool last = p == s.run.n_steps - 1;
  s.out.status = s.loop->advance(cmd, t, p, logged, last, want_l1 ? Mbar : nullptr, s.out, s.row);
  s.out.rows = s.row;
  ++s.p;
  return s.out.status;
}

const Vec& Stepper::q() const { return impl->q; }
const Vec& Stepper::v() const { return impl->v; }
const Vec& Stepper::tau_mean() const { return impl->loop->tau_mean; }
bool Stepper::ideal() const { return impl->act.ideal; }
const RunOut& Stepper::out() const { return impl->out; }
long Stepper::steps_done() const { return impl->p; }

}  // namespace biofish
