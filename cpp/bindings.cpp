// Python bindings of the compiled core (module biofish_pin._core), with nanobind.
//
// The Python side (biofish_pin/compiled.py) turns plants, controllers and actuators into
// plain dicts of numbers and arrays; everything here is conversion, and the batch loop,
// which releases the GIL and runs one member per worker thread.
#include "core.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <optional>
#include <stdexcept>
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

template <typename T>
static T get(const nb::dict& d, const char* key) {
  if (!d.contains(key)) throw std::invalid_argument(std::string("missing key ") + key);
  return nb::cast<T>(d[key]);
}

static FrameSpec frame_spec(const nb::dict& d) {
  FrameSpec f;
  f.parent = get<int>(d, "parent");
  f.placement = get<Mat4>(d, "placement");
  return f;
}

static PlantSpec plant_spec(const nb::dict& d) {
  PlantSpec s;
  for (nb::handle h : get<nb::list>(d, "joints")) {
    nb::dict j = nb::cast<nb::dict>(h);
    JointSpec js;
    js.type = get<int>(j, "type");
    js.parent = get<int>(j, "parent");
    js.placement = get<Mat4>(j, "placement");
    js.mass = get<double>(j, "mass");
    js.lever = get<Vec3>(j, "lever");
    js.inertia = get<Eigen::Matrix3d>(j, "inertia");
    s.joints.push_back(js);
  }
  s.gravity = get<Vec3>(d, "gravity");
  if (d.contains("water") && !d["water"].is_none()) {
    nb::dict w = nb::cast<nb::dict>(d["water"]);
    WaterSpec& ws = s.water;
    ws.present = true;
    ws.restoring = get<bool>(w, "restoring");
    ws.added_mass = get<bool>(w, "added_mass");
    ws.damping = get<bool>(w, "damping");
    ws.lighthill = get<bool>(w, "lighthill");
    ws.froude_krylov = get<bool>(w, "froude_krylov");
    ws.disturbance = get<bool>(w, "disturbance");
    ws.density = get<double>(w, "density");
    for (nb::handle h : get<nb::list>(w, "links")) {
      nb::dict l = nb::cast<nb::dict>(h);
      LinkSpec ls;
      ls.frame = frame_spec(get<nb::dict>(l, "frame"));
      ls.volume = get<double>(l, "volume");
      ls.added_mass = get<Mat6>(l, "added_mass");
      ls.linear_damping = get<Vec6>(l, "linear_damping");
      ls.quadratic_damping = get<Vec6>(l, "quadratic_damping");
      ws.links.push_back(ls);
    }
    ws.fin = frame_spec(get<nb::dict>(w, "fin"));
    ws.fin_m = get<double>(w, "fin_m");
    ws.fin_mL = get<double>(w, "fin_mL");
    ws.disturbance_state = get<int>(w, "disturbance_state");
    ws.k1 = get<double>(w, "k1");
    ws.k2 = get<double>(w, "k2");
    ws.k3 = get<double>(w, "k3");
    ws.omega = get<double>(w, "omega");
    ws.current_mean = get<Vec3>(w, "current_mean");
    ws.current_amp = get<Vec3>(w, "current_amp");
    ws.current_omega = get<double>(w, "current_omega");
    if (w.contains("broken_term")) ws.broken_term = get<int>(w, "broken_term");
  }
  return s;
}

static const double* ptr_or_null(const nb::dict& d, const char* key, std::vector<Array>& keep,
                                 std::size_t size) {
  if (!d.contains(key) || d[key].is_none()) return nullptr;
  Array a = nb::cast<Array>(d[key]);
  if (a.size() < size) throw std::invalid_argument(std::string(key) + " is too short");
  keep.push_back(a);
  return a.data();
}

static double* out_ptr(const nb::dict& d, const char* key, std::vector<Array>& keep,
                       std::size_t size) {
  Array a = nb::cast<Array>(d[key]);
  if (a.size() < size) throw std::invalid_argument(std::string("output ") + key + " is too small");
  keep.push_back(a);
  return a.data();
}

struct Member {
  ControllerSpec ctrl;
  ActuatorSpec act;
  RunSpec run;
  WaterOverride water;
  Vec q0, v0;
  RunOut out;
};

// The caller's preallocated output arrays (rows x width, row-major) of one run.
static void bind_outputs(const nb::dict& o, std::vector<Array>& keep, std::size_t rows, int nq,
                         int nv, RunOut& out) {
  out.Q = out_ptr(o, "q", keep, rows * nq);
  out.V = out_ptr(o, "v", keep, rows * nv);
  out.A = out_ptr(o, "a", keep, rows * nv);
  out.TAU = out_ptr(o, "tau", keep, rows * nv);
  out.TAUC = out_ptr(o, "tau_cmd", keep, rows * nv);
  out.L1 = out_ptr(o, "lemma1", keep, rows);
  if (o.contains("error")) out.E = out_ptr(o, "error", keep, rows * nv);
}

// The specs of one member from its dict; with `segment`, also its references and outputs.
static Member parse_member(const nb::dict& d, std::vector<Array>& keep, int nq, int nv,
                           bool segment) {
  Member m;
  nb::dict c = get<nb::dict>(d, "controller");
  m.ctrl.kind = get<int>(c, "kind");
  m.ctrl.kp = get<Vec>(c, "kp");
  m.ctrl.kd = get<Vec>(c, "kd");
  m.ctrl.dt = get<double>(c, "dt");
  m.ctrl.delay_steps = get<int>(c, "delay_steps");
  m.ctrl.estimator = get<int>(c, "estimator");
  m.ctrl.alpha = get<double>(c, "alpha");
  m.ctrl.inertia_mode = get<int>(c, "inertia_mode");
  if (m.ctrl.inertia_mode == 1) m.ctrl.inertia = get<Mat>(c, "inertia");
  if (c.contains("nominal") && !c["nominal"].is_none())
    m.ctrl.nominal = nb::cast<const PyPlant&>(c["nominal"]).model;
  if (c.contains("actuated") && !c["actuated"].is_none())
    m.ctrl.actuated = nb::cast<std::vector<int>>(c["actuated"]);
  for (int i : m.ctrl.actuated)
    if (i < 0 || i >= nv) throw std::invalid_argument("actuated index out of range");
  nb::dict r = get<nb::dict>(d, "run");
  m.run.integrator = get<int>(r, "integrator");
  m.run.substeps = get<int>(r, "substeps");
  m.run.dt_control = get<double>(r, "dt_control");
  m.run.n_steps = get<long>(r, "n_steps");
  m.run.log_every = get<long>(r, "log_every");
  m.run.lemma_every = get<long>(r, "lemma_every");
  m.run.divergence_bound = get<double>(r, "divergence_bound");
  m.run.t0 = get<double>(r, "t0");
  if (m.run.n_steps < 1 || m.run.log_every < 1) throw std::invalid_argument("n_steps >= 1");
  const std::size_t n = m.run.n_steps;
  const std::size_t rows = (n - 1) / m.run.log_every + 1;
  m.ctrl.noise_q = ptr_or_null(c, "noise_q", keep, n * nv);
  m.ctrl.noise_v = ptr_or_null(c, "noise_v", keep, n * nv);
  if ((m.ctrl.kind == CTC_PD || (m.ctrl.kind == TDE && m.ctrl.inertia_mode == 0)) &&
      !m.ctrl.nominal)
    throw std::invalid_argument("this controller needs a nominal plant");
  nb::dict a = get<nb::dict>(d, "actuator");
  m.act.limits = get<Vec>(a, "limits");
  m.act.rate_limit = get<Vec>(a, "rate_limit");
  m.act.time_constant = get<double>(a, "time_constant");
  if (a.contains("passive") && !a["passive"].is_none()) m.act.passive = get<Vec>(a, "passive");
  m.q0 = get<Vec>(d, "q0");
  m.v0 = get<Vec>(d, "v0");
  if (m.q0.size() != nq || m.v0.size() != nv || m.ctrl.kp.size() != nv ||
      m.ctrl.kd.size() != nv || m.act.limits.size() != nv || m.act.rate_limit.size() != nv ||
      (m.act.passive.size() != 0 && m.act.passive.size() != nv))
    throw std::invalid_argument("a member's vectors do not match the plant's sizes");
  if (d.contains("water") && !d["water"].is_none()) {
    nb::dict w = nb::cast<nb::dict>(d["water"]);
    m.water.set = true;
    m.water.current_mean = get<Vec3>(w, "current_mean");
    m.water.current_amp = get<Vec3>(w, "current_amp");
    m.water.current_omega = get<double>(w, "current_omega");
    m.water.disturbance_scale = get<double>(w, "disturbance_scale");
  }
  if (segment) {
    m.run.q_ref = ptr_or_null(r, "q_ref", keep, n * nq);
    m.run.v_ref = ptr_or_null(r, "v_ref", keep, n * nv);
    m.run.a_ref = ptr_or_null(r, "a_ref", keep, n * nv);
    if (!m.run.q_ref || !m.run.v_ref || !m.run.a_ref)
      throw std::invalid_argument("q_ref, v_ref and a_ref are required");
    bind_outputs(get<nb::dict>(d, "out"), keep, rows, nq, nv, m.out);
  }
  return m;
}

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
    for (int k = 1; k < nt; ++k) pool.emplace_back(worker);
    worker();
    for (auto& th : pool) th.join();
  }
  if (error) std::rethrow_exception(error);
}

using Status = std::tuple<long, int, long, double, std::string>;

// simulate_batch(plant, members, threads) -> [(rows, status, step, time, reason)]
static std::vector<Status> simulate_batch(const PyPlant& plant, const nb::list& members,
                                          int threads) {
  const int nq = plant_nq(*plant.model), nv = plant_nv(*plant.model);
  std::vector<Member> ms;
  std::vector<Array> keep;  // keeps every array alive (and its pointer valid) during the run
  ms.reserve(members.size());
  for (nb::handle h : members) ms.push_back(parse_member(nb::cast<nb::dict>(h), keep, nq, nv, true));
  run_pool(ms.size(), threads, [&](std::size_t i) {
    Member& m = ms[i];
    simulate(*plant.model, m.ctrl, m.act, m.run, m.q0, m.v0, m.water, m.out);
  });
  std::vector<Status> res;
  for (const Member& m : ms)
    res.emplace_back(m.out.rows, m.out.status, m.out.step, m.out.time, m.out.reason);
  return res;
}

// A closed loop advanced segment by segment (a Gymnasium environment's steps): the specs and
// the loop state (workspace, controller memory, actuator, q, v) persist between segments.
struct Session {
  std::shared_ptr<const PlantModel> plant;
  Member spec;
  std::vector<Array> keep;
  std::shared_ptr<LoopState> state = make_loop_state();
};

// advance_batch(sessions, segments, threads): segment i (q_ref, v_ref, a_ref, t0, out) advances
// session i by len(q_ref) control steps, every one integrated.
static std::vector<Status> advance_batch(const nb::list& sessions, const nb::list& segments,
                                         int threads) {
  if (sessions.size() != segments.size())
    throw std::invalid_argument("one segment per session");
  std::vector<Session*> ss;
  std::vector<RunSpec> runs;
  std::vector<RunOut> outs(sessions.size());
  std::vector<Array> keep;
  for (std::size_t i = 0; i < sessions.size(); ++i) {
    Session* s = nb::cast<Session*>(sessions[i]);
    for (Session* o : ss)
      if (o == s) throw std::invalid_argument("a session twice in one batch");
    ss.push_back(s);
    nb::dict g = nb::cast<nb::dict>(segments[i]);
    const int nq = plant_nq(*s->plant), nv = plant_nv(*s->plant);
    RunSpec r = s->spec.run;
    Array qr = nb::cast<Array>(g["q_ref"]), vr = nb::cast<Array>(g["v_ref"]),
          ar = nb::cast<Array>(g["a_ref"]);
    const long n = static_cast<long>(qr.shape(0));
    if (qr.ndim() != 2 || qr.shape(1) != (std::size_t)nq || vr.size() != n * nv ||
        ar.size() != n * nv || n < 1)
      throw std::invalid_argument("segment references of shape (n, nq), (n, nv), (n, nv)");
    keep.insert(keep.end(), {qr, vr, ar});
    r.q_ref = qr.data(), r.v_ref = vr.data(), r.a_ref = ar.data();
    r.n_steps = n;
    r.t0 = get<double>(g, "t0");
    std::size_t rows = n;
    if (g.contains("p0")) {  // a segment of one run: its logs, Lemma 1 and final sample
      r.p0 = get<long>(g, "p0");
      r.advance_only = !get<bool>(g, "last");
      if (r.p0 < 0) throw std::invalid_argument("p0 >= 0");
      const long e = r.log_every, first = (r.p0 + e - 1) / e, end = (r.p0 + n - 1) / e;
      rows = static_cast<std::size_t>(std::max(0L, end - first + 1));
    } else {  // a session's plain segment: every step integrated and logged, no Lemma 1
      r.log_every = 1, r.lemma_every = 0, r.advance_only = true, r.p0 = 0;
    }
    bind_outputs(get<nb::dict>(g, "out"), keep, rows, nq, nv, outs[i]);
    runs.push_back(r);
  }
  run_pool(ss.size(), threads, [&](std::size_t i) {
    Session& s = *ss[i];
    simulate(*s.plant, s.spec.ctrl, s.spec.act, runs[i], s.spec.q0, s.spec.v0, s.spec.water,
             outs[i], s.state.get());
  });
  std::vector<Status> res;
  for (const RunOut& o : outs) res.emplace_back(o.rows, o.status, o.step, o.time, o.reason);
  return res;
}

// A loop whose law runs in Python: the plant, actuator, sub-steps, logs and guard in C++.
struct PyStepper {
  std::vector<Array> keep;  // the output arrays it writes
  std::unique_ptr<Stepper> stepper;
  int nq = 0, nv = 0;
  // the caller's state block: after each step, (q, v, tau_mean) go to its next row, so the law
  // gets fresh rows to read (and to keep) at the cost of a NumPy row view
  Array qb, vb, tb;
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

NB_MODULE(_core, mod) {
  mod.doc() = "biofish_pin's compiled closed-loop core (see cpp/core.hpp)";
  nb::class_<PyPlant>(mod, "Plant")
      .def(
          "__init__",
          [](PyPlant* self, const nb::dict& spec, nb::object force, nb::object mass) {
            PlantSpec ps = plant_spec(spec);
            ps.external = external_forces(force, mass);
            new (self) PyPlant{make_plant(ps), force, mass};
          },
          nb::arg("spec"), nb::arg("force") = nb::none(), nb::arg("mass") = nb::none())
      .def_prop_ro("external", [](const PyPlant& p) { return !p.force_cb.is_none() || !p.mass_cb.is_none(); })
      .def_prop_ro("nq", [](const PyPlant& p) { return plant_nq(*p.model); })
      .def_prop_ro("nv", [](const PyPlant& p) { return plant_nv(*p.model); })
      .def("forward_dynamics",
           [](const PyPlant& p, const Vec& q, const Vec& v, const Vec& tau, double t) {
             auto ws = make_workspace(*p.model);
             return forward_dynamics(*p.model, *ws, q, v, tau, t);
           })
      .def("forward_dynamics_with",
           [](const PyPlant& p, const Vec& q, const Vec& v, const Vec& tau, double t,
              const Vec3& current_mean, const Vec3& current_amp, double current_omega,
              double disturbance_scale) {
             auto ws = make_workspace(*p.model);
             WaterOverride o{true, current_mean, current_amp, current_omega, disturbance_scale};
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
  mod.def("simulate_batch", &simulate_batch, nb::arg("plant"), nb::arg("members"),
          nb::arg("threads") = 1);
  nb::class_<Session>(mod, "Session")
      .def("__init__",
           [](Session* self, const PyPlant& plant, const nb::dict& spec) {
             new (self) Session();
             self->plant = plant.model;
             self->spec = parse_member(spec, self->keep, plant_nq(*plant.model),
                                       plant_nv(*plant.model), false);
           })
      .def("reset", [](Session& s) { s.state = make_loop_state(); })
      .def("state", [](const Session& s) { return loop_state_qv(*s.state); });
  mod.def("advance_batch", &advance_batch, nb::arg("sessions"), nb::arg("segments"),
          nb::arg("threads") = 1);
  nb::class_<PyStepper>(mod, "Stepper")
      .def("__init__",
           [](PyStepper* self, const PyPlant& plant, const nb::dict& spec) {
             new (self) PyStepper();
             const int nq = plant_nq(*plant.model), nv = plant_nv(*plant.model);
             self->nq = nq, self->nv = nv;
             nb::dict r = get<nb::dict>(spec, "run"), a = get<nb::dict>(spec, "actuator");
             RunSpec run;
             run.integrator = get<int>(r, "integrator");
             run.substeps = get<int>(r, "substeps");
             run.dt_control = get<double>(r, "dt_control");
             run.n_steps = get<long>(r, "n_steps");
             run.log_every = get<long>(r, "log_every");
             run.lemma_every = get<long>(r, "lemma_every");
             run.divergence_bound = get<double>(r, "divergence_bound");
             run.t0 = get<double>(r, "t0");
             if (run.n_steps < 1 || run.log_every < 1 || run.substeps < 1)
               throw std::invalid_argument("n_steps, log_every and substeps >= 1");
             ActuatorSpec act;
             act.limits = get<Vec>(a, "limits");
             act.rate_limit = get<Vec>(a, "rate_limit");
             act.time_constant = get<double>(a, "time_constant");
             if (a.contains("passive") && !a["passive"].is_none())
               act.passive = get<Vec>(a, "passive");
             const Vec q0 = get<Vec>(spec, "q0"), v0 = get<Vec>(spec, "v0");
             if (q0.size() != nq || v0.size() != nv || act.limits.size() != nv ||
                 act.rate_limit.size() != nv)
               throw std::invalid_argument("the stepper's vectors do not match the plant");
             RunOut out;
             const std::size_t rows = (run.n_steps - 1) / run.log_every + 1;
             bind_outputs(get<nb::dict>(spec, "out"), self->keep, rows, nq, nv, out);
             self->stepper = std::make_unique<Stepper>(plant.model, act, run, q0, v0,
                                                       WaterOverride{}, out);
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
              Eigen::Map<Vec>(s.qb.data() + k * s.nq, s.nq) = s.stepper->q();
              Eigen::Map<Vec>(s.vb.data() + k * s.nv, s.nv) = s.stepper->v();
              Eigen::Map<Vec>(s.tb.data() + k * s.nv, s.nv) = s.stepper->tau_mean();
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
          "tau_mean", [](const PyStepper& s) { return fresh(s.stepper->tau_mean()); }, nb::rv_policy::move)
      .def_prop_ro("ideal", [](const PyStepper& s) { return s.stepper->ideal(); })
      .def_prop_ro("steps", [](const PyStepper& s) { return s.stepper->steps_done(); })
      .def("status", [](const PyStepper& s) {
        const RunOut& o = s.stepper->out();
        return Status(o.rows, o.status, o.step, o.time, o.reason);
      });
}
