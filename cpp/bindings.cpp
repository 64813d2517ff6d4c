// Python bindings of the compiled core (module biofish_pin._core), with nanobind.
//
// The specs of core.hpp are bound as classes with typed fields and the choices as enums, so a
// wrong type is a TypeError at the assignment, not a missing string key.  The Python side
// (biofish_pin/sim/backends/compiled/translate.py) fills them from plants, controllers and actuators;
// what is here is the binding, the log arrays a run writes into, and the batch loop, which
// releases the GIL and runs one member per worker thread.
#include "core.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <system_error>
#include <thread>

namespace nb = nanobind;
using namespace biofish;

using Array = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

struct PyPlant {
  std::shared_ptr<const PlantModel> model;
  // the callables of the force models with no compiled form (kept alive here; the plant's
  // callbacks hold borrowed pointers and take the GIL to call them)
  nb::object force_cb, mass_cb;
};

static std::shared_ptr<const ExternalForces> external_forces(const nb::object& force,
                                                             const nb::object& mass) {
  if (force.is_none() && mass.is_none()) return nullptr;
  auto ext = std::make_shared<ExternalForces>();
  PyObject* f = force.ptr();
  PyObject* mm = mass.ptr();
  if (!force.is_none())
    ext->force = [f](const Vec& q, const Vec& v, double t, Vec& Q0) {
      nb::gil_scoped_acquire gil;
      Q0 = nb::cast<Vec>(nb::borrow<nb::object>(f)(q, v, t));
    };
  if (!mass.is_none())
    ext->mass = [mm](const Vec& q, Mat& M) {
      nb::gil_scoped_acquire gil;
      nb::object r = nb::borrow<nb::object>(mm)(q);
      if (!r.is_none()) M = nb::cast<Mat>(r);
    };
  return ext;
}

// The arrays a run writes its log into (rows x width, row-major, preallocated by Python).
struct Log {
  Array q, v, a, tau, tau_cmd, lemma1;
  std::optional<Array> error;  // q (-) q_ref per row (the loops that know the reference)
  std::optional<Array> q_measured, v_measured;  // what a law behind a sensing stage read

  // points `out` at the arrays after checking they hold `rows` rows of the plant's sizes
  void bind(std::size_t rows, int nq, int nv, RunOut& out) const {
    auto check = [rows](const Array& x, std::size_t width, const char* name) {
      if (x.size() < rows * width)
        throw std::invalid_argument(std::string("log array ") + name + " is too small");
    };
    check(q, nq, "q"), check(v, nv, "v"), check(a, nv, "a"), check(tau, nv, "tau");
    check(tau_cmd, nv, "tau_cmd"), check(lemma1, 1, "lemma1");
    out.Q = q.data(), out.V = v.data(), out.A = a.data(), out.TAU = tau.data();
    out.TAUC = tau_cmd.data(), out.L1 = lemma1.data();
    out.E = nullptr;
    if (error) {
      check(*error, nv, "error");
      out.E = error->data();
    }
    out.QM = out.VM = nullptr;
    if (q_measured && v_measured) {
      check(*q_measured, nq, "q_measured"), check(*v_measured, nv, "v_measured");
      out.QM = q_measured->data(), out.VM = v_measured->data();
    }
  }
};

// One closed loop: its specs, initial state, precomputed noise and reference, and its log.
struct Member {
  ControllerSpec controller;
  ActuatorSpec actuator;
  RunSpec run;
  WaterOverride water;
  Vec q0, v0;
  std::optional<Array> noise_q, noise_v;       // (n_steps, nv) per step, TDE's draws
  std::optional<Array> q_ref, v_ref, a_ref;    // (n_steps, nq | nv) per step
  std::optional<Log> log;
  RunOut out;

  // the pointers of the specs to this member's arrays, after the checks
  void prepare(const PlantModel& plant, bool needs_reference) {
    const int nq = plant_nq(plant), nv = plant_nv(plant);
    const std::size_t n = run.n_steps;
    if (run.n_steps < 1 || run.log_every < 1 || run.substeps < 1)
      throw std::invalid_argument("n_steps, log_every and substeps >= 1");
    if (q0.size() != nq || v0.size() != nv || actuator.limits.size() != nv ||
        actuator.rate_limit.size() != nv ||
        (actuator.passive.size() != 0 && actuator.passive.size() != nv))
      throw std::invalid_argument("a member's vectors do not match the plant's sizes");
    if (controller.kp.size() != 0 &&
        (controller.kp.size() != nv || controller.kd.size() != nv))
      throw std::invalid_argument("the controller's gains do not match the plant's sizes");
    for (int i : controller.actuated)
      if (i < 0 || i >= nv) throw std::invalid_argument("actuated index out of range");
    auto ptr = [n](const std::optional<Array>& a, std::size_t width,
                   const char* name) -> const double* {
      if (!a) return nullptr;
      if (a->size() < n * width) throw std::invalid_argument(std::string(name) + " too short");
      return a->data();
    };
    controller.noise_q = ptr(noise_q, nv, "noise_q");
    controller.noise_v = ptr(noise_v, nv, "noise_v");
    run.q_ref = ptr(q_ref, nq, "q_ref");
    run.v_ref = ptr(v_ref, nv, "v_ref");
    run.a_ref = ptr(a_ref, nv, "a_ref");
    if (needs_reference && (!run.q_ref || !run.v_ref || !run.a_ref))
      throw std::invalid_argument("q_ref, v_ref and a_ref are required");
    if (log) log->bind((n - 1) / run.log_every + 1, nq, nv, out);
  }
};

// Runs job(i) for i < count on `threads` threads with the GIL released; the first exception
// of any job (a Python force model's error) is rethrown here after every thread has joined.
template <typename F>
static void run_pool(std::size_t count, int threads, F&& job) {
  std::exception_ptr error;
  {
    nb::gil_scoped_release release;
    std::atomic<std::size_t> next{0};
    std::mutex lock;
    auto worker = [&]() {
      for (std::size_t i = next++; i < count; i = next++) {
        try {
          job(i);
        } catch (...) {
          const std::lock_guard<std::mutex> g(lock);
          if (!error) error = std::current_exception();
          next = count;  // stop handing out jobs
        }
      }
    };
    const int nt = std::max(1, std::min<int>(threads, (int)count));
    std::vector<std::thread> pool;
    for (int k = 1; k < nt; ++k) {
      try {
        pool.emplace_back(worker);
      } catch (const std::system_error&) {  // no thread to be had: the caller does the rest
        break;
      }
    }
    worker();
    for (auto& th : pool) th.join();
  }
  if (error) std::rethrow_exception(error);
}

using Status = std::tuple<long, int, long, double, std::string>;

static Status status_of(const RunOut& o) { return {o.rows, o.status, o.step, o.time, o.reason}; }

static void check_nominal(const ControllerSpec& c) {
  if ((c.kind == CTC_PD || (c.kind == TDE && c.inertia_mode == 0)) && !c.nominal)
    throw std::invalid_argument("this controller needs a nominal plant");
  if (c.kind != PD && c.inertia_mode == 1 && c.inertia.size() == 0)
    throw std::invalid_argument("inertia_mode 1 needs an inertia matrix");
  static const int aux_sizes[] = {0, 2, 7, 3, 5};  // control/auxiliary.py: params()
  if (c.aux < 0 || c.aux > 4 || c.aux_params.size() != aux_sizes[c.aux])
    throw std::invalid_argument("aux must be 0..4 with its numbers (auxiliary.py: params())");
  if (c.adapt < 0 || c.adapt > 1 || c.adapt_params.size() != (c.adapt ? 6 : 0))
    throw std::invalid_argument("adapt must be 0 or 1 with its numbers (adaptation.py)");
}

// simulate_batch(plant, members, threads) -> [(rows, status, step, time, reason)]
static std::vector<Status> simulate_batch(const PyPlant& plant, std::vector<Member*> members,
                                          int threads) {
  for (Member* m : members) {
    if (!m->log) throw std::invalid_argument("every member needs a log");
    check_nominal(m->controller);
    m->prepare(*plant.model, true);
  }
  run_pool(members.size(), threads, [&](std::size_t i) {
    Member& m = *members[i];
    simulate(*plant.model, m.controller, m.actuator, m.run, m.q0, m.v0, m.water, m.out);
  });
  std::vector<Status> res;
  for (const Member* m : members) res.push_back(status_of(m->out));
  return res;
}

// A closed loop advanced segment by segment (a Gymnasium environment's steps, a guided run):
// the specs and the loop state (workspace, controller memory, actuator, q, v) persist.
struct Session {
  std::shared_ptr<const PlantModel> plant;
  Member spec;
  std::shared_ptr<LoopState> state = make_loop_state();
};

// The control steps of one session's segment: its reference rows, start time, and log.
// With p0 >= 0 it is a segment of one run (its steps p0.. of the whole run: the logs at the
// run's log_every, Lemma 1, the noise rows, and `last` for the run's final sample); with
// p0 < 0 every step is integrated and logged (an environment's step).
struct Segment {
  Array q_ref, v_ref, a_ref;
  double t0 = 0.0;
  long p0 = -1;
  bool last = false;
  Log log;
};

// The runs of a batch of segments, checked, with their logs bound (advance_batch, Advance)
struct SegmentRuns {
  std::vector<RunSpec> runs;
  std::vector<RunOut> outs;
};

static SegmentRuns prepare_segments(const std::vector<Session*>& sessions,
                                    const std::vector<Segment*>& segments) {
  if (sessions.size() != segments.size())
    throw std::invalid_argument("one segment per session");
  SegmentRuns b;
  b.outs.resize(sessions.size());
  for (std::size_t i = 0; i < sessions.size(); ++i) {
    Session* s = sessions[i];
    for (std::size_t j = 0; j < i; ++j)
      if (sessions[j] == s) throw std::invalid_argument("a session twice in one batch");
    const Segment& g = *segments[i];
    const int nq = plant_nq(*s->plant), nv = plant_nv(*s->plant);
    RunSpec r = s->spec.run;
    const long n = g.q_ref.ndim() == 2 ? static_cast<long>(g.q_ref.shape(0)) : 0;
    if (g.q_ref.ndim() != 2 || g.q_ref.shape(1) != (std::size_t)nq ||
        g.v_ref.size() != static_cast<std::size_t>(n * nv) ||
        g.a_ref.size() != static_cast<std::size_t>(n * nv) || n < 1)
      throw std::invalid_argument("segment references of shape (n, nq), (n, nv), (n, nv)");
    r.q_ref = g.q_ref.data(), r.v_ref = g.v_ref.data(), r.a_ref = g.a_ref.data();
    r.n_steps = n;
    r.t0 = g.t0;
    std::size_t rows = n;
    if (g.p0 >= 0) {
      r.p0 = g.p0;
      r.advance_only = !g.last;
      const long e = r.log_every, first = (r.p0 + e - 1) / e, end = (r.p0 + n - 1) / e;
      rows = static_cast<std::size_t>(std::max(0L, end - first + 1));
    } else {
      r.log_every = 1, r.lemma_every = 0, r.advance_only = true, r.p0 = 0;
    }
    g.log.bind(rows, nq, nv, b.outs[i]);
    b.runs.push_back(r);
  }
  return b;
}

static void advance_session(Session& s, const RunSpec& run, RunOut& out) {
  simulate(*s.plant, s.spec.controller, s.spec.actuator, run, s.spec.q0, s.spec.v0,
           s.spec.water, out, s.state.get());
}

static std::vector<Status> advance_batch(std::vector<Session*> sessions,
                                         std::vector<Segment*> segments, int threads) {
  SegmentRuns b = prepare_segments(sessions, segments);
  run_pool(sessions.size(), threads,
           [&](std::size_t i) { advance_session(*sessions[i], b.runs[i], b.outs[i]); });
  std::vector<Status> res;
  for (const RunOut& o : b.outs) res.push_back(status_of(o));
  return res;
}

// advance_batch as an iterator over the members in the order they finish, so the caller's
// per-member work (in Python) overlaps the others' control steps.  The caller's thread is one
// of the `threads` workers: at each next() it first hands out a member that has finished, and
// only when there is none runs the next unclaimed member itself (with the GIL released);
// `threads - 1` worker threads (which take the GIL only for a Python force model) run the
// others.  So as many threads are runnable as there are workers, and a finished member is
// read at once: with a waiting caller beside `threads` busy workers, the scheduler let it wait
// for a core until the workers were done (measured: the first member of eight handed out at
// 1.5-2 ms of a 2.4 ms batch).  With one thread no thread is started.  The object holds the
// sessions and the references alive; leaving it before the end (or an error in one member)
// still runs every member's segment, so each session has advanced by exactly its segment,
// and joins the workers.
class Advance {
 public:
  Advance(nb::list sessions, nb::list segments, int threads)
      : keep_sessions_(sessions), keep_segments_(segments) {
    for (nb::handle h : sessions) sessions_.push_back(nb::cast<Session*>(h));
    for (nb::handle h : segments) segments_.push_back(nb::cast<Segment*>(h));
    b_ = prepare_segments(sessions_, segments_);
    count_ = sessions_.size();
    errors_.resize(count_);
    const int nt = std::max(1, std::min<int>(threads, static_cast<int>(count_)));
    for (int k = 1; k < nt; ++k) {
      try {
        pool_.emplace_back([this] { work(); });
      } catch (const std::system_error&) {  // no thread to be had: the caller runs the rest
        break;
      }
    }
  }
  Advance(const Advance&) = delete;
  Advance& operator=(const Advance&) = delete;
  ~Advance() { join(); }

  // (index, status) of the next member to finish; StopIteration after the last
  std::tuple<std::size_t, Status> next() {
    for (;;) {
      if (delivered_ == count_) {
        join();
        throw nb::stop_iteration();
      }
      std::size_t i = count_;
      {
        const std::lock_guard<std::mutex> g(lock_);
        if (!done_.empty()) {
          i = done_.front();
          done_.pop_front();
        }
      }
      if (i == count_) {  // none finished: run one here, or wait for a worker's
        nb::gil_scoped_release release;
        if (!run_one()) {
          std::unique_lock<std::mutex> g(lock_);
          ready_.wait(g, [this] { return !done_.empty(); });
        }
        continue;
      }
      ++delivered_;
      if (errors_[i]) {
        join();
        std::rethrow_exception(errors_[i]);
      }
      return {i, status_of(b_.outs[i])};
    }
  }

  // runs every member not yet claimed here, then waits for the workers (idempotent)
  void join() {
    nb::gil_scoped_release release;
    work();
    for (auto& th : pool_) th.join();
    pool_.clear();
  }

 private:
  // claims and runs the next member; false when every member has been claimed
  bool run_one() {
    const std::size_t i = next_++;
    if (i >= count_) return false;
    try {
      advance_session(*sessions_[i], b_.runs[i], b_.outs[i]);
    } catch (...) {
      errors_[i] = std::current_exception();
    }
    {
      const std::lock_guard<std::mutex> g(lock_);
      done_.push_back(i);
    }
    ready_.notify_one();
    return true;
  }
  void work() {
    while (run_one()) {
    }
  }

  nb::list keep_sessions_, keep_segments_;
  std::vector<Session*> sessions_;
  std::vector<Segment*> segments_;
  SegmentRuns b_;
  std::size_t count_ = 0, delivered_ = 0;
  std::vector<std::exception_ptr> errors_;
  std::atomic<std::size_t> next_{0};
  std::mutex lock_;
  std::condition_variable ready_;
  std::deque<std::size_t> done_;
  std::vector<std::thread> pool_;
};

// A loop whose law runs in Python: the plant, actuator, sub-steps, logs and guard in C++.
struct PyStepper {
  Member spec;  // actuator, run, q0, v0, water and the log
  std::unique_ptr<Stepper> stepper;
  int nq = 0, nv = 0;
  // the caller's state block: after each step, (q, v, tau_mean) go to its next row, so the law
  // gets fresh rows to read (and to keep) at the cost of a NumPy row view
  std::optional<Array> qb, vb, tb;
  std::size_t block_rows = 0, block_next = 0;
};

using Vector = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using ConstVector = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using ConstMatrix = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// a fresh NumPy copy of a vector (the caller may keep it: the loop's state moves on)
static Vector fresh(const Vec& x) {
  double* buf = new double[x.size()];
  std::copy(x.data(), x.data() + x.size(), buf);
  nb::capsule owner(buf, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return Vector(buf, {static_cast<std::size_t>(x.size())}, owner);
}

template <typename C, typename T>
static void rw(C& cls, const char* name, T member) {
  cls.def_rw(name, member);
}

NB_MODULE(_core, mod) {
  mod.doc() = "biofish_pin's compiled closed-loop core (see cpp/core.hpp)";

  nb::enum_<JointType>(mod, "JointType")
      .value("EULER_ROOT", EULER_ROOT)
      .value("FREE_FLYER", FREE_FLYER)
      .value("REVOLUTE_X", REVOLUTE_X)
      .value("REVOLUTE_Y", REVOLUTE_Y)
      .value("REVOLUTE_Z", REVOLUTE_Z)
      .value("PRISMATIC_X", PRISMATIC_X)
      .value("PRISMATIC_Y", PRISMATIC_Y)
      .value("PRISMATIC_Z", PRISMATIC_Z)
      .value("REVOLUTE_UNBOUNDED_X", REVOLUTE_UNBOUNDED_X)
      .value("REVOLUTE_UNBOUNDED_Y", REVOLUTE_UNBOUNDED_Y)
      .value("REVOLUTE_UNBOUNDED_Z", REVOLUTE_UNBOUNDED_Z)
      .value("REVOLUTE_UNALIGNED", REVOLUTE_UNALIGNED)
      .value("PRISMATIC_UNALIGNED", PRISMATIC_UNALIGNED)
      .value("SPHERICAL", SPHERICAL)
      .value("PLANAR", PLANAR)
      .value("TRANSLATION", TRANSLATION)
      .value("COMPOSITE", COMPOSITE);
  nb::enum_<ControllerKind>(mod, "ControllerKind")
      .value("TDE", TDE)
      .value("CTC_PD", CTC_PD)
      .value("PD", PD);
  nb::enum_<Integrator>(mod, "Integrator")
      .value("SEMI_IMPLICIT", SEMI_IMPLICIT)
      .value("RK4", RK4);
  nb::enum_<Estimator>(mod, "Estimator").value("VELOCITY", VELOCITY).value("POSITION", POSITION);
  nb::enum_<DisturbanceState>(mod, "DisturbanceState")
      .value("POSITION", DISTURBANCE_POSITION)
      .value("VELOCITY", DISTURBANCE_VELOCITY);

  nb::class_<JointSpec>(mod, "JointSpec")
      .def(nb::init<>())
      .def_rw("type", &JointSpec::type)
      .def_rw("parent", &JointSpec::parent)
      .def_rw("placement", &JointSpec::placement)
      .def_rw("mass", &JointSpec::mass)
      .def_rw("lever", &JointSpec::lever)
      .def_rw("inertia", &JointSpec::inertia)
      .def_rw("axis", &JointSpec::axis)
      .def_rw("children", &JointSpec::children);
  nb::class_<FrameSpec>(mod, "FrameSpec")
      .def(nb::init<>())
      .def_rw("parent", &FrameSpec::parent)
      .def_rw("placement", &FrameSpec::placement);
  nb::class_<FinSpec>(mod, "FinSpec")
      .def(nb::init<>())
      .def_rw("frame", &FinSpec::frame)
      .def_rw("m", &FinSpec::m)
      .def_rw("mL", &FinSpec::mL);
  nb::class_<SurfaceSpec>(mod, "SurfaceSpec")
      .def(nb::init<>())
      .def_rw("frame", &SurfaceSpec::frame)
      .def_rw("forward", &SurfaceSpec::forward)
      .def_rw("upward", &SurfaceSpec::upward)
      .def_rw("area", &SurfaceSpec::area)
      .def_rw("a0", &SurfaceSpec::a0)
      .def_rw("cla", &SurfaceSpec::cla)
      .def_rw("cda", &SurfaceSpec::cda)
      .def_rw("cma", &SurfaceSpec::cma)
      .def_rw("alpha_stall", &SurfaceSpec::alpha_stall)
      .def_rw("cla_stall", &SurfaceSpec::cla_stall)
      .def_rw("cda_stall", &SurfaceSpec::cda_stall)
      .def_rw("cma_stall", &SurfaceSpec::cma_stall)
      .def_rw("rho", &SurfaceSpec::rho)
      .def_rw("reversible", &SurfaceSpec::reversible);
  nb::class_<LinkSpec>(mod, "LinkSpec")
      .def(nb::init<>())
      .def_rw("frame", &LinkSpec::frame)
      .def_rw("volume", &LinkSpec::volume)
      .def_rw("added_mass", &LinkSpec::added_mass)
      .def_rw("linear_damping", &LinkSpec::linear_damping)
      .def_rw("quadratic_damping", &LinkSpec::quadratic_damping)
      .def_rw("linear_coupling", &LinkSpec::linear_coupling)
      .def_rw("quadratic_coupling", &LinkSpec::quadratic_coupling)
      .def_rw("speed_damping", &LinkSpec::speed_damping)
      .def_rw("linear_damping_decay", &LinkSpec::linear_damping_decay);
  auto water = nb::class_<WaterSpec>(mod, "WaterSpec").def(nb::init<>());
  rw(water, "present", &WaterSpec::present);
  rw(water, "restoring", &WaterSpec::restoring);
  rw(water, "added_mass", &WaterSpec::added_mass);
  rw(water, "damping", &WaterSpec::damping);
  rw(water, "lighthill", &WaterSpec::lighthill);
  rw(water, "froude_krylov", &WaterSpec::froude_krylov);
  rw(water, "added_mass_coriolis", &WaterSpec::added_mass_coriolis);
  rw(water, "munk_moment", &WaterSpec::munk_moment);
  rw(water, "disturbance", &WaterSpec::disturbance);
  rw(water, "density", &WaterSpec::density);
  rw(water, "links", &WaterSpec::links);
  rw(water, "fins", &WaterSpec::fins);
  rw(water, "surfaces", &WaterSpec::surfaces);
  rw(water, "disturbance_state", &WaterSpec::disturbance_state);
  rw(water, "k1", &WaterSpec::k1);
  rw(water, "k2", &WaterSpec::k2);
  rw(water, "k3", &WaterSpec::k3);
  rw(water, "omega", &WaterSpec::omega);
  rw(water, "current_mean", &WaterSpec::current_mean);
  rw(water, "current_amp", &WaterSpec::current_amp);
  rw(water, "current_omega", &WaterSpec::current_omega);
  rw(water, "hull_lift_drag", &WaterSpec::hull_lift_drag);
  rw(water, "crossflow", &WaterSpec::crossflow);
  rw(water, "crossflow_pvs", &WaterSpec::crossflow_pvs);
  rw(water, "hull_link", &WaterSpec::hull_link);
  rw(water, "hull_length", &WaterSpec::hull_length);
  rw(water, "hull_diameter", &WaterSpec::hull_diameter);
  rw(water, "hull_area", &WaterSpec::hull_area);
  rw(water, "hull_cd0", &WaterSpec::hull_cd0);
  rw(water, "hull_oswald", &WaterSpec::hull_oswald);
  rw(water, "hull_cd2d", &WaterSpec::hull_cd2d);
  rw(water, "hull_factor", &WaterSpec::hull_factor);
  rw(water, "broken_term", &WaterSpec::broken_term);
  nb::class_<PlantSpec>(mod, "PlantSpec")
      .def(nb::init<>())
      .def_rw("joints", &PlantSpec::joints)
      .def_rw("gravity", &PlantSpec::gravity)
      .def_rw("water", &PlantSpec::water);
  nb::class_<ActuatorSpec>(mod, "ActuatorSpec")
      .def(nb::init<>())
      .def_rw("limits", &ActuatorSpec::limits)
      .def_rw("rate_limit", &ActuatorSpec::rate_limit)
      .def_rw("time_constant", &ActuatorSpec::time_constant)
      .def_rw("passive", &ActuatorSpec::passive)
      .def_rw("B", &ActuatorSpec::B)
      .def_rw("B_alloc", &ActuatorSpec::B_alloc)
      .def_rw("lower", &ActuatorSpec::lower)
      .def_rw("upper", &ActuatorSpec::upper)
      .def_rw("winv", &ActuatorSpec::winv)
      .def_rw("kind", &ActuatorSpec::kind)
      .def_rw("gain", &ActuatorSpec::gain)
      .def_rw("lag", &ActuatorSpec::lag)
      .def_rw("cmd_min", &ActuatorSpec::cmd_min)
      .def_rw("cmd_max", &ActuatorSpec::cmd_max)
      .def_rw("curve_u", &ActuatorSpec::curve_u)
      .def_rw("curve_f", &ActuatorSpec::curve_f)
      .def_rw("inv_pos_f", &ActuatorSpec::inv_pos_f)
      .def_rw("inv_pos_u", &ActuatorSpec::inv_pos_u)
      .def_rw("inv_neg_f", &ActuatorSpec::inv_neg_f)
      .def_rw("inv_neg_u", &ActuatorSpec::inv_neg_u)
      .def_rw("flow_frame", &ActuatorSpec::flow_frame)
      .def_rw("flow_params", &ActuatorSpec::flow_params)
      .def_rw("broken", &ActuatorSpec::broken);
  nb::class_<WaterOverride>(mod, "WaterOverride")
      .def(nb::init<>())
      .def_rw("set", &WaterOverride::set)
      .def_rw("current_mean", &WaterOverride::current_mean)
      .def_rw("current_amp", &WaterOverride::current_amp)
      .def_rw("current_omega", &WaterOverride::current_omega)
      .def_rw("disturbance_scale", &WaterOverride::disturbance_scale);
  auto run = nb::class_<RunSpec>(mod, "RunSpec").def(nb::init<>());
  rw(run, "integrator", &RunSpec::integrator);
  rw(run, "substeps", &RunSpec::substeps);
  rw(run, "dt_control", &RunSpec::dt_control);
  rw(run, "n_steps", &RunSpec::n_steps);
  rw(run, "log_every", &RunSpec::log_every);
  rw(run, "lemma_every", &RunSpec::lemma_every);
  rw(run, "divergence_bound", &RunSpec::divergence_bound);
  rw(run, "t0", &RunSpec::t0);

  nb::class_<PyPlant>(mod, "Plant")
      .def(
          "__init__",
          [](PyPlant* self, PlantSpec spec, nb::object force, nb::object mass) {
            spec.external = external_forces(force, mass);
            new (self) PyPlant{make_plant(spec), force, mass};
          },
          nb::arg("spec"), nb::arg("force") = nb::none(), nb::arg("mass") = nb::none())
      .def_prop_ro("nq", [](const PyPlant& p) { return plant_nq(*p.model); })
      .def_prop_ro("nv", [](const PyPlant& p) { return plant_nv(*p.model); })
      .def_prop_ro("external",
                   [](const PyPlant& p) { return !p.force_cb.is_none() || !p.mass_cb.is_none(); })
      .def("forward_dynamics",
           [](const PyPlant& p, const Vec& q, const Vec& v, const Vec& tau, double t) {
             auto ws = make_workspace(*p.model);
             return forward_dynamics(*p.model, *ws, q, v, tau, t);
           })
      .def("forward_dynamics_with",
           [](const PyPlant& p, const Vec& q, const Vec& v, const Vec& tau, double t,
              const WaterOverride& o) {
             auto ws = make_workspace(*p.model);
             set_override(*ws, o);
             return forward_dynamics(*p.model, *ws, q, v, tau, t);
           })
      .def("augmented_mass_matrix",
           [](const PyPlant& p, const Vec& q) {
             auto ws = make_workspace(*p.model);
             return mass_matrix(*p.model, *ws, q);
           })
      .def("bias", [](const PyPlant& p, const Vec& q, const Vec& v, double t) {
        auto ws = make_workspace(*p.model);
        return bias(*p.model, *ws, q, v, t);
      });

  auto ctrl = nb::class_<ControllerSpec>(mod, "ControllerSpec").def(nb::init<>());
  rw(ctrl, "kind", &ControllerSpec::kind);
  rw(ctrl, "kp", &ControllerSpec::kp);
  rw(ctrl, "kd", &ControllerSpec::kd);
  rw(ctrl, "dt", &ControllerSpec::dt);
  rw(ctrl, "delay_steps", &ControllerSpec::delay_steps);
  rw(ctrl, "estimator", &ControllerSpec::estimator);
  rw(ctrl, "alpha", &ControllerSpec::alpha);
  rw(ctrl, "inertia_mode", &ControllerSpec::inertia_mode);
  rw(ctrl, "inertia", &ControllerSpec::inertia);
  rw(ctrl, "actuated", &ControllerSpec::actuated);
  rw(ctrl, "aux", &ControllerSpec::aux);
  rw(ctrl, "aux_params", &ControllerSpec::aux_params);
  rw(ctrl, "adapt", &ControllerSpec::adapt);
  rw(ctrl, "adapt_params", &ControllerSpec::adapt_params);
  rw(ctrl, "broken_term", &ControllerSpec::broken_term);
  nb::enum_<SensorKind>(mod, "SensorKind")
      .value("IMU", IMU)
      .value("DVL", DVL)
      .value("PRESSURE", PRESSURE)
      .value("AHRS", AHRS)
      .value("ENCODERS", ENCODERS)
      .value("POSITION_FIX", POSITION_FIX);
  nb::enum_<EstimatorKind>(mod, "EstimatorKind")
      .value("DIFFERENCE", DIFFERENCE)
      .value("IMU", IMU_ESTIMATOR)
      .value("EKF", EKF);
  auto sensor = nb::class_<SensorSpec>(mod, "SensorSpec").def(nb::init<>());
  rw(sensor, "kind", &SensorSpec::kind);
  rw(sensor, "period", &SensorSpec::period);
  rw(sensor, "delay", &SensorSpec::delay);
  rw(sensor, "rate", &SensorSpec::rate);
  rw(sensor, "dropout", &SensorSpec::dropout);
  rw(sensor, "frame", &SensorSpec::frame);
  rw(sensor, "channel_size", &SensorSpec::channel_size);
  rw(sensor, "sigma", &SensorSpec::sigma);
  rw(sensor, "bias0", &SensorSpec::bias0);
  rw(sensor, "walk_step", &SensorSpec::walk_step);
  rw(sensor, "quantum", &SensorSpec::quantum);
  rw(sensor, "noisy", &SensorSpec::noisy);
  rw(sensor, "walking", &SensorSpec::walking);
  rw(sensor, "params", &SensorSpec::params);
  rw(sensor, "mounted", &SensorSpec::mounted);
  rw(sensor, "placement", &SensorSpec::placement);
  rw(sensor, "meas_var", &SensorSpec::meas_var);
  sensor.def(
      "set_draws",
      [](SensorSpec& sp, const Array& uniforms, const Array& draws, long samples, int normals) {
        if (samples < 0 || normals < 0 || draws.size() != (std::size_t)(samples * normals) ||
            (uniforms.size() != 0 && uniforms.size() != (std::size_t)samples))
          throw std::invalid_argument("draws of shape (samples, normals), uniforms (samples,)");
        sp.uniforms.assign(uniforms.data(), uniforms.data() + uniforms.size());
        sp.draws.assign(draws.data(), draws.data() + draws.size());
        sp.samples = samples;
        sp.normals = normals;
      },
      nb::arg("uniforms"), nb::arg("draws"), nb::arg("samples"), nb::arg("normals"),
      "the run's draws (sensors/base.py: Sensor.draws), copied");
  auto sensing = nb::class_<SensingSpec>(mod, "SensingSpec").def(nb::init<>());
  rw(sensing, "frames", &SensingSpec::frames);
  rw(sensing, "sensors", &SensingSpec::sensors);
  rw(sensing, "estimator", &SensingSpec::estimator);
  rw(sensing, "dt", &SensingSpec::dt);
  rw(sensing, "tail_alpha", &SensingSpec::tail_alpha);
  rw(sensing, "acc_beta", &SensingSpec::acc_beta);
  rw(sensing, "lever", &SensingSpec::lever);
  rw(sensing, "current_mean", &SensingSpec::current_mean);
  rw(sensing, "current_amp", &SensingSpec::current_amp);
  rw(sensing, "current_omega", &SensingSpec::current_omega);
  rw(sensing, "ekf_q", &SensingSpec::ekf_q);
  rw(sensing, "ekf_p0", &SensingSpec::ekf_p0);
  rw(sensing, "broken", &SensingSpec::broken);
  mod.def(
      "sense_states",
      [](const PyPlant& plant, const SensingSpec& spec, const Array& Q, const Array& V,
         const Array& T) {
        const int nq = plant_nq(*plant.model), nv = plant_nv(*plant.model);
        const long n = static_cast<long>(T.size());
        if (Q.size() != (std::size_t)(n * nq) || V.size() != (std::size_t)(n * nv))
          throw std::invalid_argument("states of shape (n, nq), (n, nv) and times (n,)");
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> QH(n, nq),
            VH(n, nv), A(n, nv);
        {
          nb::gil_scoped_release release;
          sense_states(*plant.model, spec, n, Q.data(), V.data(), T.data(), QH.data(),
                       VH.data(), A.data());
        }
        return std::make_tuple(QH, VH, A);
      },
      nb::arg("plant"), nb::arg("spec"), nb::arg("q"), nb::arg("v"), nb::arg("t"),
      "the sensing stage alone over a true trajectory: (q-hat, v-hat, acceleration) per step");
  ctrl.def_prop_rw(
      "sensing", [](const ControllerSpec& c) { return c.sensing != nullptr; },
      [](ControllerSpec& c, const SensingSpec& s) {
        c.sensing = std::make_shared<const SensingSpec>(s);
      },
      "the law's sensing stage (set with a SensingSpec, copied; reads whether one is set)");
  ctrl.def_prop_rw(
      "nominal", [](const ControllerSpec& c) { return c.nominal != nullptr; },
      [](ControllerSpec& c, const PyPlant& p) { c.nominal = p.model; },
      "the nominal plant (set with a compiled Plant; reads whether one is set)");

  nb::class_<Log>(mod, "Log")
      .def(
          "__init__",
          [](Log* self, Array q, Array v, Array a, Array tau, Array tau_cmd, Array lemma1,
             std::optional<Array> error, std::optional<Array> q_measured,
             std::optional<Array> v_measured) {
            new (self) Log{q, v, a, tau, tau_cmd, lemma1, error, q_measured, v_measured};
          },
          nb::arg("q"), nb::arg("v"), nb::arg("a"), nb::arg("tau"), nb::arg("tau_cmd"),
          nb::arg("lemma1"), nb::arg("error") = nb::none(), nb::arg("q_measured") = nb::none(),
          nb::arg("v_measured") = nb::none());
  nb::class_<Member>(mod, "Member")
      .def(nb::init<>())
      .def_rw("controller", &Member::controller)
      .def_rw("actuator", &Member::actuator)
      .def_rw("run", &Member::run)
      .def_rw("water", &Member::water)
      .def_rw("q0", &Member::q0)
      .def_rw("v0", &Member::v0)
      .def_rw("noise_q", &Member::noise_q)
      .def_rw("noise_v", &Member::noise_v)
      .def_rw("q_ref", &Member::q_ref)
      .def_rw("v_ref", &Member::v_ref)
      .def_rw("a_ref", &Member::a_ref)
      .def_rw("log", &Member::log);
  mod.def("simulate_batch", &simulate_batch, nb::arg("plant"), nb::arg("members"),
          nb::arg("threads") = 1);

  nb::class_<Session>(mod, "Session")
      .def("__init__",
           [](Session* self, const PyPlant& plant, const Member& spec) {
             check_nominal(spec.controller);
             new (self) Session{plant.model, spec};
             self->spec.log.reset();
             self->spec.prepare(*plant.model, false);
           })
      .def("reset", [](Session& s) { s.state = make_loop_state(); })
      .def("state", [](const Session& s) { return loop_state_qv(*s.state); });
  nb::class_<Segment>(mod, "Segment")
      .def(
          "__init__",
          [](Segment* self, Array q_ref, Array v_ref, Array a_ref, double t0, const Log& log,
             long p0, bool last) { new (self) Segment{q_ref, v_ref, a_ref, t0, p0, last, log}; },
          nb::arg("q_ref"), nb::arg("v_ref"), nb::arg("a_ref"), nb::arg("t0"), nb::arg("log"),
          nb::arg("p0") = -1, nb::arg("last") = false);
  mod.def("advance_batch", &advance_batch, nb::arg("sessions"), nb::arg("segments"),
          nb::arg("threads") = 1);
  nb::class_<Advance>(mod, "Advance")
      .def(nb::init<nb::list, nb::list, int>(), nb::arg("sessions"), nb::arg("segments"),
           nb::arg("threads") = 1)
      .def("__iter__", [](nb::handle self) { return self; })
      .def("__next__", &Advance::next)
      .def("join", &Advance::join);

  nb::class_<PyStepper>(mod, "Stepper")
      .def("__init__",
           [](PyStepper* self, const PyPlant& plant, const Member& spec) {
             new (self) PyStepper();
             self->nq = plant_nq(*plant.model), self->nv = plant_nv(*plant.model);
             self->spec = spec;
             if (!self->spec.log) throw std::invalid_argument("the stepper needs a log");
             self->spec.prepare(*plant.model, false);
             self->stepper = std::make_unique<Stepper>(
                 plant.model, self->spec.actuator, self->spec.run, self->spec.q0,
                 self->spec.v0, self->spec.water, self->spec.out);
           })
      .def(
          "step",
          [](PyStepper& s, ConstVector tau, std::optional<ConstMatrix> mbar) {
            if (tau.shape(0) != static_cast<std::size_t>(s.nv))
              throw std::invalid_argument("tau has the wrong size");
            const Vec cmd = Eigen::Map<const Vec>(tau.data(), s.nv);
            int code;
            if (!mbar) {
              code = s.stepper->step(cmd, nullptr);
            } else {
              if (mbar->shape(0) != static_cast<std::size_t>(s.nv) ||
                  mbar->shape(1) != static_cast<std::size_t>(s.nv))
                throw std::invalid_argument("Mbar has the wrong shape");
              const Mat M = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                                           Eigen::RowMajor>>(mbar->data(), s.nv,
                                                                             s.nv);
              code = s.stepper->step(cmd, &M);
            }
            if (code == 0 && s.block_next < s.block_rows) {
              const std::size_t k = s.block_next++;
              Eigen::Map<Vec>(s.qb->data() + k * s.nq, s.nq) = s.stepper->q();
              Eigen::Map<Vec>(s.vb->data() + k * s.nv, s.nv) = s.stepper->v();
              Eigen::Map<Vec>(s.tb->data() + k * s.nv, s.nv) = s.stepper->tau_mean();
            }
            return code;
          },
          nb::arg("tau"), nb::arg("mbar") = nb::none())
      .def(
          "bind_state",
          [](PyStepper& s, Array qb, Array vb, Array tb) {
            const std::size_t rows = qb.ndim() == 2 ? qb.shape(0) : 0;
            if (qb.ndim() != 2 || qb.shape(1) != static_cast<std::size_t>(s.nq) ||
                vb.size() != rows * s.nv || tb.size() != rows * s.nv)
              throw std::invalid_argument("state blocks of shape (k, nq), (k, nv), (k, nv)");
            s.qb = qb, s.vb = vb, s.tb = tb;
            s.block_rows = rows, s.block_next = 0;
          },
          nb::arg("q"), nb::arg("v"), nb::arg("tau_mean"))
      .def_prop_ro(
          "q", [](const PyStepper& s) { return fresh(s.stepper->q()); }, nb::rv_policy::move)
      .def_prop_ro(
          "v", [](const PyStepper& s) { return fresh(s.stepper->v()); }, nb::rv_policy::move)
      .def_prop_ro(
          "tau_mean", [](const PyStepper& s) { return fresh(s.stepper->tau_mean()); },
          nb::rv_policy::move)
      .def_prop_ro("ideal", [](const PyStepper& s) { return s.stepper->ideal(); })
      .def_prop_ro("steps", [](const PyStepper& s) { return s.stepper->steps_done(); })
      .def("status", [](const PyStepper& s) { return status_of(s.stepper->out()); });
}
