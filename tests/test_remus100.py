"""REMUS 100 (rudder, stern planes, propeller) against Fossen's Python Vehicle Simulator: its
equations written out here from PVS's own parameters (``remus100.py``, Fossen 2021 §8.4.2),
in PVS's NED/FRD axes, and compared with our z-up plant through T = diag(1, −1, −1)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf

RHO, G = 1026.0, 9.81
L, DIAM = 1.6, 0.19
T6 = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
T3 = np.diag([1.0, -1.0, -1.0])


def _S(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _m2c(M, nu):
    M = 0.5 * (M + M.T)
    p1 = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
    p2 = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    C[:3, 3:], C[3:, :3], C[3:, 3:] = -_S(p1), -_S(p1), -_S(p2)
    return C


class PVS:
    """PVS's REMUS 100, ``dynamics`` of remus100.py at one state, in its own order."""

    def __init__(self, munk: bool = False, strips: bool = True, local_fins: bool = False):
        self.munk, self.strips, self.local_fins = munk, strips, local_fins
        a, b = L / 2, DIAM / 2
        self.a = a
        self.S = 0.7 * L * DIAM
        self.r_bg = np.array([0.0, 0.0, 0.02])
        self.CD_0 = 0.42 * math.pi * b**2 / self.S
        m = 4 / 3 * math.pi * RHO * a * b**2
        Ix, Iy = (2 / 5) * m * b**2, (1 / 5) * m * (a**2 + b**2)
        H = np.eye(6)
        H[:3, 3:] = _S(self.r_bg).T
        self.MRB = H.T @ np.diag([m, m, m, Ix, Iy, Iy]) @ H
        self.W = self.B = m * G
        e = math.sqrt(1 - (b / a) ** 2)
        alpha_0 = (2 * (1 - e**2) / e**3) * (0.5 * math.log((1 + e) / (1 - e)) - e)
        beta_0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * math.log((1 + e) / (1 - e))
        k1, k2 = alpha_0 / (2 - alpha_0), beta_0 / (2 - beta_0)
        kp = e**4 * (beta_0 - alpha_0) / ((2 - e**2) * (2 * e**2 - (2 - e**2) * (beta_0 - alpha_0)))
        self.MA = np.diag([m * k1, m * k2, m * k2, 0.3 * Ix, kp * Iy, kp * Iy])
        self.M = self.MRB + self.MA
        self.w_roll = math.sqrt(self.W * 0.02 / self.M[3][3])
        self.w_pitch = math.sqrt(self.W * 0.02 / self.M[4][4])
        self.A_fin = 2 * 0.00665
        # Hoerner's curve at B/2T = 0.5, between its digitised points 0.4933 and 0.5585
        self.Cd_2D = np.interp(0.5, [0.4933, 0.5585], [1.2108, 1.0836])

    def nu_dot(self, eta, nu, delta_r, delta_s, n):
        U = math.sqrt(nu[0] ** 2 + nu[1] ** 2 + nu[2] ** 2)
        nu_r = nu  # still water
        alpha = math.atan2(nu_r[2], nu_r[0])
        U_r = U
        D_prop, t_prop, n_rps, Va = 0.14, 0.1, n / 60, 0.944 * U
        Ja_max, KT_0, KQ_0, KT_max, KQ_max = 0.6632, 0.4566, 0.0700, 0.1798, 0.0312
        if n_rps > 0:
            X_prop = (
                RHO
                * D_prop**4
                * (
                    KT_0 * abs(n_rps) * n_rps
                    + (KT_max - KT_0) / Ja_max * (Va / D_prop) * abs(n_rps)
                )
            )
            K_prop = (
                RHO
                * D_prop**5
                * (
                    KQ_0 * abs(n_rps) * n_rps
                    + (KQ_max - KQ_0) / Ja_max * (Va / D_prop) * abs(n_rps)
                )
            )
        else:
            X_prop = RHO * D_prop**4 * KT_0 * abs(n_rps) * n_rps
            K_prop = RHO * D_prop**5 * KQ_0 * abs(n_rps) * n_rps
        CRB, CA = _m2c(self.MRB, nu_r), _m2c(self.MA, nu_r)
        if not self.munk:
            for i, j in ((4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5)):
                CA[i][j] = 0
        D = np.diag([self.M[0][0] / 20, self.M[1][1] / 20, self.M[2][2] / 20,
                     self.M[3][3] * 2 * 0.3 * self.w_roll, self.M[4][4] * 2 * 0.8 * self.w_pitch,
                     self.M[5][5] / 1])  # fmt: skip
        D[0][0] *= math.exp(-3 * U_r)
        D[1][1] *= math.exp(-3 * U_r)
        # forceLiftDrag(b = diam, S, CD_0, alpha, U_r), Oswald e = 0.7
        AR = DIAM**2 / self.S
        CL = math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2)) * alpha
        CD = self.CD_0 + CL**2 / (math.pi * 0.7 * AR)
        F_drag, F_lift = 0.5 * RHO * U_r**2 * self.S * CD, 0.5 * RHO * U_r**2 * self.S * CL
        tau_liftdrag = np.array([
            math.cos(alpha) * (-F_drag) - math.sin(alpha) * (-F_lift), 0,
            math.sin(alpha) * (-F_drag) + math.cos(alpha) * (-F_lift), 0, 0, 0])  # fmt: skip
        # crossFlowDrag(L, diam, diam, nu_r): 21 stations L/20 apart (or the exact integral)
        Yh = Nh = 0.0
        if self.strips:
            dx, xL = L / 20, -L / 2
            for _ in range(21):
                Ucf = abs(nu_r[1] + xL * nu_r[5]) * (nu_r[1] + xL * nu_r[5])
                Yh -= 0.5 * RHO * DIAM * self.Cd_2D * Ucf * dx
                Nh -= 0.5 * RHO * DIAM * self.Cd_2D * xL * Ucf * dx
                xL += dx
        else:  # fine quadrature of the same integral
            x = np.linspace(-L / 2, L / 2, 200_001)
            s = nu_r[1] + x * nu_r[5]
            Yh = -0.5 * RHO * DIAM * self.Cd_2D * np.trapezoid(np.abs(s) * s, x)
            Nh = -0.5 * RHO * DIAM * self.Cd_2D * np.trapezoid(x * np.abs(s) * s, x)
        tau_crossflow = np.array([0, Yh, 0, 0, 0, Nh])
        th, ph = eta[4], eta[3]
        zg = self.r_bg[2] * self.W
        g = np.array([0, 0, 0, zg * math.cos(th) * math.sin(ph), zg * math.sin(th), 0])
        U_rh = math.sqrt(nu_r[0] ** 2 + nu_r[1] ** 2)
        U_rv = math.sqrt(nu_r[0] ** 2 + nu_r[2] ** 2)
        if self.local_fins:  # the water at the fins (x = -a), and its incidence on them
            side, up = nu_r[1] - self.a * nu_r[5], nu_r[2] + self.a * nu_r[4]
            U_rh, U_rv = math.hypot(nu_r[0], side), math.hypot(nu_r[0], up)
            delta_r = delta_r - math.atan2(-side, nu_r[0])
            delta_s = delta_s - math.atan2(-up, nu_r[0])
        X_r = -0.5 * RHO * U_rh**2 * self.A_fin * 0.5 * delta_r**2
        X_s = -0.5 * RHO * U_rv**2 * self.A_fin * 0.7 * delta_s**2
        Y_r = -0.5 * RHO * U_rh**2 * self.A_fin * 0.5 * delta_r
        Z_s = -0.5 * RHO * U_rv**2 * self.A_fin * 0.7 * delta_s
        tau = np.array([(1 - t_prop) * X_prop + X_r + X_s, Y_r, Z_s, K_prop / 10,
                        self.a * Z_s, -self.a * Y_r])  # fmt: skip
        tau_sum = tau + tau_liftdrag + tau_crossflow - (CRB + CA + D) @ nu_r - g
        return np.linalg.solve(self.M, tau_sum)


def _state(vehicle, rng):
    """A random attitude and twist (ours and PVS's), and actuator states."""
    phi, theta, psi = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)
    R_ned = pin.rpy.rpyToMatrix(phi, theta, psi)  # Rzyx(φ, θ, ψ): body FRD -> NED
    q = pin.neutral(vehicle.model)
    q[:3] = rng.normal(size=3)
    q[3:7] = pin.Quaternion(T3 @ R_ned @ T3).coeffs()
    nu_ned = np.r_[rng.uniform(0.3, 2.5), rng.normal(scale=0.3, size=5)]
    return q, T6 @ nu_ned, np.array([phi, theta, psi]), nu_ned


def _nu_dot(vehicle, q, v, delta_r, delta_s, rpm):
    plant = vehicle.plant()
    act = vehicle.actuation()
    act.observe(plant, q, v, 0.0)
    rudder, stern, prop = act.models
    rudder.deflection, stern.deflection, prop.rpm = delta_r, delta_s, rpm
    return plant.forward_dynamics(q, v, act.force(), 0.0)


@pytest.mark.parametrize("actuators", ["at rest", "deflected"])
def test_remus100_pvs_is_pvs(actuators, rng):
    """variant="pvs": ν̇ of our plant equals PVS's equations, ≤ 1e-9 relative."""
    vehicle = bf.vehicles.build("remus100", variant="pvs")
    pvs = PVS(munk=False, strips=True)
    for _ in range(20):
        q, v, euler, nu_ned = _state(vehicle, rng)
        if actuators == "at rest":
            dr = ds = rpm = 0.0
        else:
            dr, ds = rng.uniform(-0.26, 0.26, size=2)
            rpm = rng.uniform(-1525.0, 1525.0)
        got = _nu_dot(vehicle, q, v, dr, ds, rpm)
        want = T6 @ pvs.nu_dot(np.r_[0, 0, 0, euler], nu_ned, dr, ds, rpm)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_remus100_textbook_keeps_the_munk_moment_and_the_exact_integral(rng):
    """The default (textbook) variant: the Munk moment kept, the cross-flow integrated, the
    fins in the water at the fins (with its incidence); at states moving straight along the
    shaft (the advance speeds agree) it is PVS's equations with those choices undone, and its
    yaw acceleration differs from PVS's by over 1 %."""
    vehicle = bf.vehicles.build("remus100")
    pvs_textbook, pvs = PVS(munk=True, strips=False, local_fins=True), PVS()
    for _ in range(5):
        q, _, euler, nu_ned = _state(vehicle, rng)
        nu_ned[1:3] = 0.0  # v = w = 0: the shaft's advance speed is the whole speed
        v = T6 @ nu_ned
        dr, ds, rpm = 0.1, -0.05, 1200.0
        got = _nu_dot(vehicle, q, v, dr, ds, rpm)
        want = T6 @ pvs_textbook.nu_dot(np.r_[0, 0, 0, euler], nu_ned, dr, ds, rpm)
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-7 * np.abs(want).max())
        other = T6 @ pvs.nu_dot(np.r_[0, 0, 0, euler], nu_ned, dr, ds, rpm)
        assert abs(got[5] - other[5]) > 0.01 * abs(other[5])  # yaw: the Munk moment


# ---------------------------------------------------------------- the compiled twin

needs_core = pytest.mark.skipif(
    not __import__("biofish_pin.sim.backends.compiled", fromlist=["available"]).available(),
    reason="compiled core not built",
)


def _remus_state(model, rng):
    q = pin.randomConfiguration(model, -np.ones(7), np.ones(7))
    v = np.r_[rng.uniform(0.3, 2.5), rng.normal(scale=0.3, size=5)]
    return q, v


@needs_core
@pytest.mark.parametrize("variant", ["textbook", "pvs"])
def test_the_compiled_hull_is_the_python_one(variant, rng):
    """Hull lift and drag, cross-flow drag (exact and PVS's sum), the fading linear damping:
    compiled = Python to 1e-10 at random states, in still water and in a current."""
    from biofish_pin.sim.backends import compiled

    vehicle = bf.vehicles.build("remus100", variant=variant)
    for current in (None, bf.hydro.UniformCurrent([0.3, -0.2, 0.1])):
        plant = vehicle.plant(current=current)
        cp = compiled.compiled_plant(plant)
        for _ in range(20):
            q, v = _remus_state(plant.model, rng)
            tau = rng.normal(size=6)
            a = plant.forward_dynamics(q, v, tau, 0.0)
            np.testing.assert_allclose(
                cp.forward_dynamics(q, v, tau, 0.0), a, rtol=1e-10, atol=1e-10 * np.abs(a).max()
            )


@needs_core
@pytest.mark.parametrize("term", [18, 19, 20])
def test_a_broken_compiled_hull_term_fails_its_twin(term, rng):
    from biofish_pin.sim.backends import compiled

    plant = bf.vehicles.build("remus100").plant()
    broken = compiled.compiled_plant(plant, broken_term=term)
    worst = 0.0
    for _ in range(20):
        q, v = _remus_state(plant.model, rng)
        a = plant.forward_dynamics(q, v, np.zeros(6), 0.0)
        gap = np.abs(broken.forward_dynamics(q, v, np.zeros(6), 0.0) - a).max()
        worst = max(worst, gap / np.abs(a).max())
    assert worst > 1e-4


def _autopilot_loops(variant, broken=0, duration=5.0):
    """TDE on surge, pitch and yaw (the directions the fins and the propeller serve) behind the
    depth-and-heading guidance, on both backends."""
    from biofish_pin.guidance import StraightLine
    from biofish_pin.guidance.autopilot import DepthHeadingGuidance

    vehicle = bf.vehicles.build("remus100", variant=variant)
    plant, nominal = vehicle.plant(), vehicle.nominal(0.8).plant()
    out = {}
    for backend in ("python", "compiled"):
        act = vehicle.actuation(directions=[0, 4, 5])
        if backend == "compiled":
            act.broken_term = broken  # tests only: a broken compiled actuator term
        ctrl = bf.TDEController(
            plant.model, kp=[0, 0, 0, 0, 2.0, 2.0], kd=[2.0, 0, 0, 0, 3.0, 3.0], dt=0.01,
            inertia=nominal, actuated=[0, 4, 5],
        )  # fmt: skip
        guide = DepthHeadingGuidance(
            plant.model, StraightLine((0.0, 5.0), 0.0), depth=-5.0, speed=1.5
        )
        sim = bf.Simulator(
            plant, ctrl, guide, dt_control=0.01, actuator=act, guidance_period=0.1,
            backend=backend,
        )  # fmt: skip
        v0 = np.zeros(6)
        v0[0] = 1.0
        out[backend] = sim.run(pin.neutral(plant.model), v0, duration)
        assert out[backend].info["backend"] == backend
    return out


@needs_core
@pytest.mark.parametrize("variant", ["textbook", "pvs"])
def test_the_compiled_fins_and_propeller_are_the_python_ones(variant):
    """The closed loop through allocation, fins (both flows) and the propeller (both advance
    speeds): the compiled run is the Python one to 1e-10."""
    out = _autopilot_loops(variant)
    py, cc = out["python"], out["compiled"]
    for name in ("q", "v", "tau", "tau_cmd"):
        a, b = getattr(py, name), getattr(cc, name)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-10 * np.abs(a).max(), err_msg=name)


@needs_core
@pytest.mark.parametrize("broken", [4, 5])
def test_a_broken_compiled_fin_or_propeller_term_fails_its_twin(broken):
    """A fin's induced drag (4) or the propeller's shaft torque (5) left out of the core."""
    out = _autopilot_loops("pvs", broken=broken, duration=2.0)
    assert np.abs(out["compiled"].v - out["python"].v).max() > 1e-6


# ---------------------------------------------------------------- manoeuvres and the models


def _euler_kinematics(eta, nu):
    """PVS's attitudeEuler: η̇ = [R_zyx ν₁; T_zyx ν₂] (NED, FRD)."""
    phi, theta, psi = eta[3:]
    R = pin.rpy.rpyToMatrix(phi, theta, psi)
    T = np.array([
        [1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
        [0, math.cos(phi), -math.sin(phi)],
        [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)],
    ])  # fmt: skip
    return np.r_[R @ nu[:3], T @ nu[3:]]


def test_the_turning_circle_is_pvss():
    """A fixed 10° rudder at 1200 rpm for 60 s from 1 m/s: the steady turning circle's diameter
    is the one PVS's equations give when integrated here by PVS's own Euler scheme (1 %; the two
    integrate the attitude differently, on the Lie group and by Euler angles)."""
    vehicle = bf.vehicles.build("remus100", variant="pvs")
    plant, act = vehicle.plant(), vehicle.actuation()
    rudder, stern, prop = act.models
    pvs = PVS()
    h, n = 0.01, 6000
    q, v = pin.neutral(plant.model), np.r_[1.0, np.zeros(5)]
    eta, nu = np.zeros(6), np.r_[1.0, np.zeros(5)]
    ours, theirs = [], []
    for _ in range(n):
        act.observe(plant, q, v, 0.0)
        rudder.deflection, stern.deflection, prop.rpm = math.radians(10.0), 0.0, 1200.0
        a = plant.forward_dynamics(q, v, act.force(), 0.0)
        q = pin.integrate(plant.model, q, h * v)
        v = v + h * a
        ours.append(q[:2].copy())
        nu_dot = pvs.nu_dot(eta, nu, math.radians(10.0), 0.0, 1200.0)
        eta = eta + h * _euler_kinematics(eta, nu)
        nu = nu + h * nu_dot
        theirs.append(eta[:2].copy())
    ours, theirs = np.array(ours)[n // 2 :], np.array(theirs)[n // 2 :]
    d_ours = np.ptp(ours, axis=0).max()
    d_pvs = np.ptp(theirs, axis=0).max()
    assert 2.0 < d_pvs < 200.0  # a real turn, not a straight line or a spin
    assert abs(d_ours - d_pvs) < 0.01 * d_pvs
    # a positive rudder (the tail pushed to port) turns to starboard: our -y, PVS's +y (east)
    assert ours[:, 1].mean() < 0.0 < theirs[:, 1].mean()


def test_a_fin_makes_the_lift_it_is_asked_for():
    """command_for inverts the fin's lift in any flow (local, with the flow's incidence); the
    range follows the dynamic pressure; in still water at rest it makes nothing."""
    fin = bf.actuators.build("fin", [-0.8, 0.0, 0.0], [0.0, 1.0, 0.0], area=0.0133,
                             lift_slope=0.5, fluid_density=1026.0)  # fmt: skip
    assert fin.max_output == fin.min_output == 0.0 and fin.command_for(3.0) == 0.0
    nu = np.array([1.5, 0.1, -0.05, 0.0, 0.02, 0.1])
    fin.set_flow(nu, nu)
    for lift in np.linspace(0.9 * fin.min_output, 0.9 * fin.max_output, 7):
        fin.deflection = fin.command_for(lift)
        assert fin.step(fin.deflection, 0.01) == pytest.approx(lift, rel=1e-12, abs=1e-12)
        assert fin.wrench()[1] == pytest.approx(lift, rel=1e-12, abs=1e-12)  # along +y
    u = nu[:3] + np.cross(nu[3:], fin.position)
    assert fin.gain == pytest.approx(0.5 * 1026.0 * (u[0] ** 2 + u[1] ** 2) * 0.0133 * 0.5)


def test_a_propeller_gives_the_thrust_it_is_asked_for():
    prop = bf.vehicles.build("remus100").actuation().models[2]
    nu = np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    prop.set_flow(nu, nu)
    assert prop.min_output < 0.0 < prop.max_output
    for thrust in np.linspace(0.95 * prop.min_output, 0.95 * prop.max_output, 9):
        rpm = prop.command_for(thrust)
        assert prop.step(rpm, 1e3) == pytest.approx(thrust, rel=1e-9, abs=1e-9)
    assert prop.command_for(10 * prop.max_output) == pytest.approx(prop.max_rpm, rel=1e-12)


@pytest.mark.parametrize(
    ("table", "said"),
    [
        ('name = "r"\nlink = "base_link"\nposition = [0, 0, 0]\narea = 0.01\nlift_slope = 0.5',
         "missing \\['lift_axis'\\]"),
        ('name = "r"\nlink = "hull"\nposition = [0, 0, 0]\nlift_axis = [0, 1, 0]\narea = 0.01\n'
         'lift_slope = 0.5', "link 'hull' is not a link"),
        ('name = "r"\nlink = "base_link"\nposition = [0, 0]\nlift_axis = [0, 1, 0]\narea = 0.01\n'
         'lift_slope = 0.5', "position"),
        ('name = "r"\nlink = "base_link"\nposition = [0, 0, 0]\nlift_axis = [0, 1, 0]\n'
         'area = -0.01\nlift_slope = 0.5', "area"),
        ('name = "r"\nlink = "base_link"\nposition = [0, 0, 0]\nlift_axis = [0, 1, 0]\n'
         'area = 0.01\nlift_slope = 0.5\nspan = 2', "unknown keys \\['span'\\]"),
        ('name = "propeller"\nlink = "base_link"\nposition = [0, 0, 0]\nlift_axis = [0, 1, 0]\n'
         'area = 0.01\nlift_slope = 0.5', "not a new identifier"),
    ],
)  # fmt: skip
def test_a_bad_fin_table_names_what_is_wrong(table, said, tmp_path):
    from biofish_pin.exceptions import ModelLoadError
    from biofish_pin.model import URDF_DIR

    (tmp_path / "auv.urdf").write_text((URDF_DIR / "remus100.urdf").read_text())
    text = (URDF_DIR / "remus100_hydro.toml").read_text()
    (tmp_path / "auv_hydro.toml").write_text(text + "\n[[fins]]\n" + table + "\n")
    with pytest.raises(ModelLoadError, match=said):
        bf.vehicles.from_file(tmp_path / "auv.urdf")


def test_usage_of_fins_needs_the_states():
    from biofish_pin.exceptions import InvalidParameterError

    act = bf.vehicles.build("remus100").actuation()
    with pytest.raises(InvalidParameterError, match="logged states"):
        act.usage(np.zeros((3, 6)), 0.01)


# ---------------------------------------------------------------- the paper's method on it


def test_tde_holds_depth_heading_and_speed_better_than_pd():
    """The autopilot (pvs variant, 80 % nominal): TDE reaches the line and the depth and holds
    the speed (its estimate takes the hull's drag), the PD without the estimate falls short of
    the speed and lags in depth; Lemma 1's margin is 0.2, the uniform 80 % nominal's."""
    from biofish_pin.tasks.autopilot import AutopilotScenario, run

    tde = run(AutopilotScenario(law="tde", duration=40.0))[1]
    pd = run(AutopilotScenario(law="pd", duration=40.0))[1]
    assert not tde["diverged"] and not pd["diverged"]
    assert tde["speed_rms_m_s"] < 0.02 < 0.1 < pd["speed_rms_m_s"]
    assert tde["depth_rms_m"] < 0.5 * pd["depth_rms_m"]
    assert tde["cross_track_rms_m"] < pd["cross_track_rms_m"]
    assert tde["lemma1_max"] == pytest.approx(0.2, abs=1e-9)


def test_a_sweep_runs_each_vehicle_with_what_it_needs():
    """A vehicle axis: the BlueROV2 Heavy's runs take the free-flyer root and a locked tail
    (it has thrusters and no gait), the fish's the paper's; a root given in [sweep] wins."""
    from biofish_pin.study.spec import SweepSpec, scenario_of

    spec = SweepSpec.from_dict(
        {"sweep": {"duration": 1.0}, "axes": {"vehicle": ["paper-scale", "bluerov2_heavy"]}}
    )
    heavy = scenario_of(spec.settings, vehicle="bluerov2_heavy")
    fish = scenario_of(spec.settings, vehicle="paper-scale")
    assert (heavy.root, heavy.tail) == ("freeflyer", "locked")
    assert (fish.root, fish.tail) == ("euler", "beating")
    given = SweepSpec.from_dict({"sweep": {"duration": 1.0, "root": "freeflyer"}})
    assert scenario_of(given.settings, vehicle="paper-scale").root == "freeflyer"
