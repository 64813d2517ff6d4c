// The compiled closed-loop core of biofish_pin: the interface seen by the bindings.
//
// Only Eigen appears here; Pinocchio stays inside plant.cpp and loop.cpp, so the binding unit compiles
// fast and the heavy headers are parsed once.  Every quantity mirrors a Python class of the
// package, which stays the readable reference (biofish_pin/plant.py, hydro/, control/,
// simulation.py, integrators.py, actuator.py); the tests compare the two.
#pragma once

#include <Eigen/Core>

#include <functional>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

namespace biofish {

// Vectors and matrices of at most MAX_DOF entries per side live on the stack: a closed-loop
// step makes no heap allocation (measured: they were a quarter of the step).
constexpr int MAX_DOF = 32;
using Vec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, MAX_DOF, 1>;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, MAX_DOF, MAX_DOF>;
using Mat4 = Eigen::Matrix4d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec3 = Eigen::Vector3d;

// The joints of Pinocchio the core builds (EULER_ROOT: model.py's composite PX PY PZ RZ RY RX;
// COMPOSITE: any other composite, of the `children` joints)
enum JointType {
  EULER_ROOT = 0,
  FREE_FLYER = 1,
  REVOLUTE_X = 2,
  REVOLUTE_Y = 3,
  REVOLUTE_Z = 4,
  PRISMATIC_X = 5,
  PRISMATIC_Y = 6,
  PRISMATIC_Z = 7,
  REVOLUTE_UNBOUNDED_X = 8,
  REVOLUTE_UNBOUNDED_Y = 9,
  REVOLUTE_UNBOUNDED_Z = 10,
  REVOLUTE_UNALIGNED = 11,
  PRISMATIC_UNALIGNED = 12,
  SPHERICAL = 13,
  PLANAR = 14,
  TRANSLATION = 15,
  COMPOSITE = 16,
};
enum DisturbanceState { DISTURBANCE_POSITION = 0, DISTURBANCE_VELOCITY = 1 };
enum Integrator { SEMI_IMPLICIT = 0, RK4 = 1 };
enum Estimator { VELOCITY = 0, POSITION = 1 };

struct JointSpec {
  JointType type = REVOLUTE_Z;
  int parent = 0;
  Mat4 placement = Mat4::Identity();  // parent joint -> this joint [m]
  double mass = 0.0;                  // [kg]
  Vec3 lever = Vec3::Zero();          // centre of mass in the joint frame [m]
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();  // about the centre of mass [kg m^2]
  Vec3 axis = Vec3::UnitZ();            // REVOLUTE_UNALIGNED, PRISMATIC_UNALIGNED (unit)
  std::vector<JointSpec> children;      // COMPOSITE: its joints, each with its placement
};

struct FrameSpec {
  int parent = 0;                     // joint
  Mat4 placement = Mat4::Identity();  // joint -> frame
};

struct LinkSpec {
  FrameSpec frame;  // the link's centre-of-buoyancy frame
  double volume = 0.0;
  Mat6 added_mass = Mat6::Zero();
  Vec6 linear_damping = Vec6::Zero();     // already multiplied by the model's on/off flags
  Vec6 quadratic_damping = Vec6::Zero();
  // off-diagonal linear and quadratic damping and forward-speed damping (damping.py):
  // f -= Xl nu + Xq (|nu| o nu) + |u| Du nu
  Mat6 linear_coupling = Mat6::Zero(), quadratic_coupling = Mat6::Zero();
  Mat6 speed_damping = Mat6::Zero();
  // the linear damping fades with the speed through the water: Dl_i exp(-c_i U_r) (damping.py)
  Vec6 linear_damping_decay = Vec6::Zero();
};

// A fin of Lighthill's thrust: its trailing-edge frame and virtual mass.
struct FinSpec {
  FrameSpec frame;
  double m = 0.0;   // virtual mass per length [kg/m]
  double mL = 0.0;  // times the chord L_f [kg]
};

// A gz LiftDrag surface (hydro/lift_drag.py): its frame at the centre of pressure, its axes in
// that frame and its coefficients.
struct SurfaceSpec {
  FrameSpec frame;
  Vec3 forward = Vec3::UnitX(), upward = Vec3::UnitZ();
  double area = 0.0, a0 = 0.0, cla = 0.0, cda = 0.0, cma = 0.0, alpha_stall = 0.0;
  double cla_stall = 0.0, cda_stall = 0.0, cma_stall = 0.0, rho = 1000.0;
  bool reversible = false;
};

// The built-in force models of biofish_pin.hydro, as numbers.
struct WaterSpec {
  bool present = false;
  bool restoring = false, added_mass = false, damping = false, lighthill = false;
  bool froude_krylov = false, disturbance = false;
  // added_mass.py: the Coriolis wrench of the added mass, and PVS's Munk-moment choice
  bool added_mass_coriolis = true, munk_moment = true;
  double density = 1000.0;
  std::vector<LinkSpec> links;
  std::vector<FinSpec> fins;  // Lighthill thrust at each (any number, none without lighthill)
  std::vector<SurfaceSpec> surfaces;  // gz LiftDrag surfaces (any number)
  DisturbanceState disturbance_state = DISTURBANCE_POSITION;
  double k1 = 0.3, k2 = 0.3, k3 = 0.3, omega = 0.3;
  // current: mean + amp sin(current_omega t), world frame [m/s]
  Vec3 current_mean = Vec3::Zero(), current_amp = Vec3::Zero();
  double current_omega = 0.0;
  // hull.py: a slender hull's lift and drag, and its cross-flow drag, on link hull_link
  bool hull_lift_drag = false, crossflow = false, crossflow_pvs = false;
  int hull_link = 0;
  double hull_length = 0.0, hull_diameter = 0.0, hull_area = 0.0, hull_cd0 = 0.0;
  double hull_oswald = 0.7, hull_cd2d = 0.0, hull_factor = 1.0;
  // test hook: a deliberately broken term (0: none), so the tests can show they catch it
  // 1 added-mass Coriolis sign, 2 quadratic damping, 3 Lighthill w omega x n, 4 buoyancy,
  // 5 Froude-Krylov frame, 6 disturbance sign(x), 7 fin virtual mass, 16 the quadratic
  // coupling of damping, 17 the Munk entries PVS zeroes (left in), 18 the hull's lift sign,
  // 19 the cross-flow drag's yaw moment, 20 the damping's decay with speed, 21 a LiftDrag
  // surface's stall (linear past it)
  // 8 (controller) the fluid part of a TDE nominal M-bar taken from the plant's own pass
  // 14 the gravity term of the frame accelerations taken from the nonLinearEffects pass,
  // 15 the joint placements' translation in the composite pass's move to the parent joint,
  // 22 the frames' offsets when their added and virtual mass move to their joints
  int broken_term = 0;
};

// Force models with no compiled form, evaluated by the caller (Python) once per plant
// evaluation: `mass(q, Mf)` adds their fluid mass matrix [kg, kg m, kg m^2] (may be empty),
// `force(q, v, t, Q0)` their generalized force [N, N m].  Such a plant runs on one thread.
struct ExternalForces {
  std::function<void(const Vec& q, Mat& Mf)> mass;
  std::function<void(const Vec& q, const Vec& v, double t, Vec& Q0)> force;
};

struct PlantSpec {
  std::vector<JointSpec> joints;  // joints 1..njoints-1
  Vec3 gravity = Vec3(0.0, 0.0, -9.81);
  WaterSpec water;
  std::shared_ptr<const ExternalForces> external;  // null: every force model is compiled
};

// Immutable model (Pinocchio model + force-model coefficients) and a per-thread workspace.
class PlantModel;
class PlantWorkspace;

std::shared_ptr<const PlantModel> make_plant(const PlantSpec& spec);
std::shared_ptr<PlantWorkspace> make_workspace(const PlantModel& plant);
int plant_nq(const PlantModel& plant);
int plant_nv(const PlantModel& plant);

// Per-member changes of the water (batch axis): current and disturbance scale.
struct WaterOverride {
  bool set = false;
  Vec3 current_mean = Vec3::Zero(), current_amp = Vec3::Zero();
  double current_omega = 0.0;
  double disturbance_scale = 1.0;
};
void set_override(PlantWorkspace& ws, const WaterOverride& o);

Vec forward_dynamics(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v,
                     const Vec& tau, double t);
Mat mass_matrix(const PlantModel& p, PlantWorkspace& ws, const Vec& q);
Vec bias(const PlantModel& p, PlantWorkspace& ws, const Vec& q, const Vec& v, double t);

struct ActuatorSpec {
  Vec limits;              // inf: none
  Vec rate_limit;          // inf: none
  double time_constant = 0.0;  // <= 0: no lag
  Vec passive;                 // 1: unactuated coordinate, torque exactly 0 (empty: none)
  // allocation and actuator dynamics (actuators/thrust_actuator.py); B empty: none of it
  Mat B;                        // (nv, m): each actuator's unit output as a generalized force
  Mat B_alloc;                  // B with the rows the allocation ignores zeroed (empty: B)
  Vec lower, upper, winv;       // (m,): output ranges, inverse allocation weights
  std::vector<int> kind;        // per actuator: 0 joint motor, 1 gz thruster, 2 thrust curve,
                                // 3 control fin, 4 propeller (fins.py, propeller.py)
  Vec gain, lag, cmd_min, cmd_max;  // (m,): C_T rho D^4, time constant [s], command limits
  std::vector<Vec> curve_u, curve_f;          // kind 2: the curve F(u)
  std::vector<Vec> inv_pos_f, inv_pos_u, inv_neg_f, inv_neg_u;  // kind 2: its inverse
  // kinds 3, 4 (flow.py): per actuator a row of its point, axis and chord in the base frame
  // (9 numbers) and of its parameters: a fin (1/2 rho A C_L,delta, delta_max, 1 if
  // flow="local"); a propeller
  // (D, kt0, kq0, kt_max, kq_max, j_max, n_max [rpm], t, w, c_Q, rho, 1 if advance="speed")
  Mat flow_frame, flow_params;
  // tests only: 1 no lag, 2 no redistribution, 3 curve not inverted, 4 a fin's induced drag
  // left out, 5 a propeller's shaft torque left out
  int broken = 0;
};

enum ControllerKind { TDE = 0, CTC_PD = 1, PD = 2 };

// ---------------------------------------------------------------- the sensing stage (sensing/)
// One sensor of a suite (sensing/sensors/models.py), its error model per channel
// (sensors/base.py: ErrorModel) and the draws of the whole run (Sensor.draws), handed in by
// Python so both backends read the same numbers.
enum SensorKind { IMU = 0, DVL = 1, PRESSURE = 2, AHRS = 3, ENCODERS = 4, POSITION_FIX = 5 };

struct SensorSpec {
  SensorKind kind = IMU;
  long period = 1, delay = 0;  // control steps between samples, from sample to delivery
  double rate = 1.0, dropout = 0.0;  // [Hz], probability
  int frame = 0;  // the tracked frame it reads (SensingSpec::frames; 0 the base)
  // channels, in order: sizes, and per component the white noise N sqrt(f_s), constant bias,
  // bias-walk step sigma_b sqrt(1/f_s) and per channel the quantum (0: none) and whether it
  // draws its white noise and its walk
  std::vector<int> channel_size;
  Vec sigma, bias0, walk_step, quantum;
  std::vector<int> noisy, walking;
  // kind parameters: IMU lever arm (3); DVL (scale, 1 if over the water); pressure (rho,
  // rho-hat, atmosphere error [Pa])
  Vec params;
  bool mounted = false;  // moved to the base (mounting.py), from its placement in the base
  Mat4 placement = Mat4::Identity();
  Vec meas_var;  // the EKF's measurement variance (ekf.py: _measurement_variance)
  // draws: `samples` rows; uniforms (empty without dropouts) and `normals` per row
  std::vector<double> uniforms, draws;
  long samples = 0;
  int normals = 0;
};

enum EstimatorKind { DIFFERENCE = 0, IMU_ESTIMATOR = 1, EKF = 2 };

struct SensingSpec {
  std::vector<FrameSpec> frames;  // the base's frame, then each mount's
  std::vector<SensorSpec> sensors;  // the suite's order (its sensors' names, sorted)
  EstimatorKind estimator = DIFFERENCE;
  double dt = 1e-3;
  double tail_alpha = 1.0, acc_beta = 1.0;  // dead_reckoning.py: the low-pass coefficients
  Vec3 lever = Vec3::Zero();  // the IMU's measuring point in the base frame (suite.lever_arm)
  // the water a DVL over the water reads against: mean + amp sin(omega t), world frame [m/s]
  Vec3 current_mean = Vec3::Zero(), current_amp = Vec3::Zero();
  double current_omega = 0.0;
  Vec ekf_q, ekf_p0;     // ekf.py: diagonals of Q and of P at the start (12 each)
  // tests only: a deliberately broken term (0: none): 1 the IMU's centripetal term, 2 the
  // DVL's scale factor, 3 the latency one step short, 4 the attitude columns of the
  // EKF's DVL Jacobian, 5 the depth moved to the base with the wrong sign, 6 the IMU estimator's
  // lever arm, 7 the tail's backward difference first order
  int broken = 0;
};

struct ControllerSpec {
  ControllerKind kind = TDE;
  Vec kp, kd;  // TDE: K_P, K_D; CTC-PD: K_p, K_v; PD: K_p, K_d
  double dt = 1e-3;
  int delay_steps = 1;
  Estimator estimator = VELOCITY;
  double alpha = 1.0;   // low-pass coefficient (1: none)
  int inertia_mode = 0; // 0: nominal plant, 1: constant matrix
  Mat inertia;          // constant M-bar
  std::shared_ptr<const PlantModel> nominal;
  // precomputed measurement noise, one row per control step (or empty)
  const double* noise_q = nullptr;
  const double* noise_v = nullptr;
  // TDE in joint space on these coordinates (empty: all); M-bar is then the Schur complement
  // of the others (control/tde.py: effective_inertia)
  std::vector<int> actuated;
  // TDE's auxiliary law u (control/auxiliary.py: the part's `code`) and its numbers in the
  // order of the part's params(): 0 PD; 1 sliding mode (K, phi); 2 adaptive sliding mode
  // (K0, phi, eps, alpha, beta, Kmin, Kmax); 3 super-twisting (k1, k2, phi); 4 terminal
  // sliding mode (gamma, K, Kr, phi, e*)
  int aux = 0;
  Vec aux_params;
  // online scale of M-bar (control/adaptation.py): 0 none; 1 NLMS (mu, delta, d0, cmin,
  // cmax, c0)
  int adapt = 0;
  Vec adapt_params;
  // test hook: a key of compiled.BROKEN_CONTROL_TERMS breaks one term of the family (0: none)
  int broken_term = 0;
  // the law behind a sensing stage: it reads the stage's estimate of q, v and (TDE) the
  // estimator's acceleration (sensing/stage.py); null: the exact state
  std::shared_ptr<const SensingSpec> sensing;
};

struct RunSpec {
  Integrator integrator = SEMI_IMPLICIT;
  int substeps = 1;
  double dt_control = 1e-3;
  long n_steps = 1;
  long log_every = 1;
  long lemma_every = 0;  // 0: no Lemma-1 log
  double divergence_bound = 1e3;
  double t0 = 0.0;
  const double* q_ref = nullptr;  // (n_steps, nq) row-major
  const double* v_ref = nullptr;  // (n_steps, nv)
  const double* a_ref = nullptr;  // (n_steps, nv)
  bool advance_only = false;  // every step integrates (a session's segment; no final sample)
  long p0 = 0;  // index of the first step in the whole run (a segment's offset: logs, noise)
};

struct RunOut {
  double *Q = nullptr, *V = nullptr, *A = nullptr, *TAU = nullptr, *TAUC = nullptr;
  double* L1 = nullptr;
  double* E = nullptr;  // q (-) q_ref of each logged row (optional; the loops with a reference)
  double *QM = nullptr, *VM = nullptr;  // what a law behind a sensing stage read (optional)
  long rows = 0;       // rows written
  int status = 0;      // 0: finished, 1: non-finite tau, 2: above the bound, 3: non-finite state
  long step = 0;       // control step of the divergence
  double time = 0.0;   // its time [s]
  std::string reason;
};

// The state a closed loop carries from one call to the next (workspace, controller memory,
// actuator state, q, v): a session advances segment by segment (a Gymnasium step).
struct LoopState;
std::shared_ptr<LoopState> make_loop_state();
// (q, v) where the last segment left the loop (the initial state before the first)
std::tuple<Vec, Vec> loop_state_qv(const LoopState& state);

// The sensing stage alone over a given true trajectory of n control steps (Q (n, nq), V (n,
// nv), T (n,), row-major): what a law behind it reads at each step, QH (n, nq), VH (n, nv),
// and the estimator's acceleration A (n, nv; NaN at the first step).  The tests hold it to
// the Python stage step by step, free of the closed loop's amplification.
void sense_states(const PlantModel& plant, const SensingSpec& spec, long n, const double* Q,
                  const double* V, const double* T, double* QH, double* VH, double* A);

// One closed loop; the output arrays are preallocated by the caller (rows x width, row-major).
// With `state`, the loop starts from it (after its first call) and leaves its end there; the
// specs must then outlive the state.
void simulate(const PlantModel& plant, const ControllerSpec& ctrl, const ActuatorSpec& act,
              const RunSpec& run, const Vec& q0, const Vec& v0, const WaterOverride& water,
              RunOut& out, LoopState* state = nullptr);

// A closed loop whose law runs in Python (MuJoCo's mj_step model): each step() takes the
// command of one control step, shapes it by the actuator, integrates the plant over the
// sub-steps, logs the step into the caller's arrays and checks divergence, in C++.
class Stepper {
 public:
  Stepper(std::shared_ptr<const PlantModel> plant, const ActuatorSpec& act, const RunSpec& run,
          const Vec& q0, const Vec& v0, const WaterOverride& water, const RunOut& out);
  ~Stepper();
  // one control step under `cmd`; `Mbar` the law's inertia for Lemma 1 (nullptr: none).
  // Returns the status (0: go on; 1, 2, 3 as RunOut; -1: the run is over already)
  int step(const Vec& cmd, const Mat* Mbar);
  const Vec& q() const;
  const Vec& v() const;
  const Vec& tau_mean() const;  // the applied torque of the last step, mean over its sub-steps
  bool ideal() const;           // the actuator passes every command unchanged
  const RunOut& out() const;
  long steps_done() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl;
};

}  // namespace biofish
