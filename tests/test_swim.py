"""Free swimming: the CPG, an unactuated head, guidance along paths, joint-level TDE against
PD, the momentum balance of steady swimming, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin.actuator import Actuator
from biofish_pin.control import TDEController
from biofish_pin.guidance.planar import LOSGuidance
from biofish_pin.references.gait import TailGait
from biofish_pin.tasks.swim import (
    MIN_TURN_RADIUS,
    Circle,
    GaitCommand,
    Lemniscate,
    StraightLine,
    SwimScenario,
    TailCPG,
    build_swim,
    run_swim,
    steady_swim,
)


@pytest.fixture
def cpg():
    gait = TailGait(np.array([0.15, 0.35]), np.array([0.0, -1.2]), 2 * np.pi * 1.5)
    return TailCPG(gait, 0.05, [0.6, 0.9])


def test_cpg_is_the_fitted_gait_at_zero_bias(cpg):
    """At rest on its command the CPG reproduces the fitted gait exactly (phase from 0)."""
    gait = TailGait(np.array([0.15, 0.35]), np.array([0.0, -1.2]), 2 * np.pi * 1.5)
    for p in range(500):
        th, dth, ddth = cpg.sample()
        g = gait.sample(p * 1e-3)
        np.testing.assert_allclose(th, g[0], atol=1e-9)
        np.testing.assert_allclose(dth, g[1], atol=1e-8)
        np.testing.assert_allclose(ddth, g[2], atol=1e-6)
        cpg.step(1e-3)


@pytest.mark.parametrize(
    "new",
    [GaitCommand(2.5, 0.05, 0.0), GaitCommand(1.5, 0.08, 0.0), GaitCommand(1.5, 0.05, 0.4)],
    ids=["frequency", "amplitude", "bias"],
)
def test_a_command_step_keeps_angle_rate_and_acceleration_continuous(cpg, new):
    h = 2e-4
    rows = []
    for p in range(20000):
        if p == 3000:
            cpg.command(new)
        rows.append(np.concatenate(cpg.sample()))
        cpg.step(h)
    x = np.array(rows)
    jumps = np.abs(np.diff(x, axis=0))
    at = jumps[2999]  # across the command step
    typical = jumps[2900:2999].max(axis=0)  # the largest increments just before it
    assert np.all(at <= 1.5 * typical + 1e-12), (at, typical)
    # the derivatives are those of the angle (finite differences, away from the step too)
    np.testing.assert_allclose(np.gradient(x[:, 0:2], h, axis=0)[5:-5], x[5:-5, 2:4], atol=1e-3)
    np.testing.assert_allclose(np.gradient(x[:, 2:4], h, axis=0)[5:-5], x[5:-5, 4:6], atol=2e-2)
    np.testing.assert_allclose(cpg.current.as_array(), new.as_array(), rtol=0.02, atol=1e-3)


@pytest.mark.parametrize(
    "command, name",
    [
        (GaitCommand(-1.0, 0.05, 0.0), "frequency"),
        (GaitCommand(0.0, 0.05, 0.0), "frequency"),
        (GaitCommand(9.0, 0.05, 0.0), "frequency"),
        (GaitCommand(1.5, -0.01, 0.0), "amplitude"),
        (GaitCommand(1.5, 0.5, 0.0), "amplitude"),
        (GaitCommand(1.5, 0.05, 1.5), "bias"),
        (GaitCommand(math.nan, 0.05, 0.0), "frequency"),
    ],
)
def test_bad_gait_commands_are_typed_errors(cpg, command, name):
    with pytest.raises(bf.InvalidParameterError, match=name):
        cpg.command(command)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(path="spiral"), "path"),
        (dict(controller="mpc"), "controller"),
        (dict(path="circle", radius=1.0), "radius"),
        (dict(path="lemniscate", lemniscate_scale=5.0), "lemniscate_scale"),
        (dict(speed=-0.1), "speed"),
        (dict(frequency_range=(2.0, 1.0)), "frequency_range"),
        (dict(guidance_period=1e-4), "guidance_period"),
        (dict(amplitude=0.5), "amplitude"),
    ],
)
def test_bad_swim_scenarios_are_typed_errors(kwargs, name):
    with pytest.raises(bf.InvalidParameterError, match=name):
        build_swim(SwimScenario(**kwargs))


def test_paths_geometry():
    line = StraightLine((0.0, 1.0), 0.0)
    pp = line.closest(np.array([3.0, 0.2]), 0.0)
    assert pp.e == pytest.approx(-0.8) and pp.chi == 0.0
    circle = Circle((0.0, 2.0), 2.0)
    pp = circle.closest(np.array([0.0, -0.5]), 0.0)
    assert pp.e == pytest.approx(-0.5) and circle.curvature(0.0) == pytest.approx(0.5)
    lem = Lemniscate.for_turn_radius(1.25)
    assert lem.min_radius() == pytest.approx(1.25, rel=1e-3)
    # LOS: on the path, the course is the path's; off it, it points back
    los = LOSGuidance(line, 1.0)
    chi, _ = los.update(np.array([0.0, 0.0]))
    assert chi == pytest.approx(math.atan(1.0))


def test_passive_actuator_gives_exact_zeros():
    act = Actuator(8, limits=5.0, passive=np.arange(6))
    tau = act.step(np.arange(1.0, 9.0), 1e-3)
    assert np.all(tau[:6] == 0.0) and np.all(tau[6:] == 5.0)
    with pytest.raises(bf.InvalidParameterError, match="passive"):
        Actuator(8, passive=[9])


def test_joint_space_tde_outputs_only_tail_torques():
    setup = build_swim(SwimScenario(duration=1.0))
    ctrl = setup.controller("tde")
    assert isinstance(ctrl, TDEController) and list(ctrl.actuated) == [6, 7]
    M = setup.plant.augmented_mass_matrix(setup.q0)
    Meff = ctrl.effective_inertia(M)
    H = [0, 1, 2, 3, 4, 5]
    expect = M[6:, 6:] - M[6:, H] @ np.linalg.solve(M[np.ix_(H, H)], M[H, 6:])
    np.testing.assert_allclose(Meff, expect, rtol=1e-12)
    with pytest.raises(bf.InvalidParameterError, match="actuated"):
        TDEController(setup.robot.model, kp=1, kd=1, dt=1e-3, inertia=M, actuated=[6, 6])


@pytest.fixture(scope="module")
def line_runs():
    return {
        c: run_swim(
            SwimScenario(path="line", controller=c, duration=bf.paths.default_duration("line"))
        )
        for c in ("tde", "pd")
    }


def test_head_is_unactuated_and_tail_within_limits(line_runs):
    for o in line_runs.values():
        assert not o.diverged
        assert np.all(o.result.tau[:, :6] == 0.0), "τ on the head must be exactly zero"
        lim = o.setup.actuator.limits[6:]
        assert np.all(np.abs(o.result.tau[:, 6:]) <= lim)
        assert o.metrics["base_tau_max_abs"] == 0.0


def test_line_following_converges(line_runs):
    """From half a body length off the line, integral LOS brings the fish onto it: over the
    steady window the cross-track RMS is at most 0.1 body length (0.029 measured)."""
    for o in line_runs.values():
        e = np.abs(np.asarray(o.log["e"]))
        t = np.asarray(o.log["t"])
        L = o.setup.scenario.length
        assert e[0] == pytest.approx(0.5 * L, rel=1e-6)
        assert o.metrics["cross_track_rms_m"] <= 0.1 * L
        assert e[t > 30].mean() < e[(t > 10) & (t < 15)].mean()


def test_tde_tracks_the_gait_better_than_pd(line_runs):
    """With the same torque limit, the joint tracking error of TDE is smaller."""
    tde, pd = (line_runs[c].metrics["joint_tracking_rms_rad"] for c in ("tde", "pd"))
    assert tde < 0.5 * pd, (tde, pd)


def test_swimming_figures_are_physical(line_runs):
    m = line_runs["tde"].metrics
    assert 0.2 <= m["strouhal"] <= 0.45  # cruising fish: 0.2–0.4
    assert m["mean_speed_body_lengths_s"] > 0.2
    assert m["depth_excursion_m"] < 0.1 and m["max_roll_rad"] < 0.1


def test_steady_straight_swimming_balances_thrust_and_drag():
    """Over whole beats of steady swimming, mean Lighthill thrust = mean drag within 5 %."""
    r = steady_swim(2.0, 0.05, duration=25.0)
    # from rest to a steady speed: the last two 3-s windows move at the same mean speed
    res = r.result
    xy, t = res.q[:, :2], res.t

    def speed(a, b):
        w = (t >= a) & (t <= b)
        return np.linalg.norm(xy[w][-1] - xy[w][0]) / (t[w][-1] - t[w][0])

    assert speed(0.0, 3.0) < 0.8 * speed(22.0, 25.0)  # it accelerated from rest
    assert speed(19.0, 22.0) == pytest.approx(speed(22.0, 25.0), rel=0.02)  # and settled
    assert r.thrust_n > 0 and r.drag_n < 0
    assert r.balance_error < 0.05, r.as_dict()
    assert r.wake_width_m < r.body_frame_excursion_m  # the head's recoil narrows the wake


@pytest.mark.slow
def test_circle_reaches_its_radius():
    """The default circle (4 body lengths): integral LOS removes the steady offset that the
    sideslip of the turn left under plain LOS (0.31 body lengths): RMS ≤ 0.1 L."""
    o = run_swim(SwimScenario(path="circle", duration=bf.paths.default_duration("circle")))
    R, L = o.setup.path.radius, o.setup.scenario.length
    xy = o.result.q[o.result.t > 40, :2]
    r = np.linalg.norm(xy - o.setup.path.center, axis=1)
    assert abs(r.mean() - R) < 0.1 * L, (r.mean(), R)
    assert o.metrics["cross_track_rms_m"] <= 0.1 * L
    assert o.metrics["completed_laps"] >= 1


def test_default_lemniscate_is_scaled_from_the_fishs_turn():
    """The paper's shape, with loop tips twice as wide as the fish's tightest turn."""
    from biofish_pin.tasks.swim.scenario import LEMNISCATE_TURN_FACTOR, build_swim

    s = SwimScenario(path="lemniscate")
    path = build_swim(s.replace(duration=1.0)).path
    tip = path.min_radius() / s.length
    assert tip == pytest.approx(LEMNISCATE_TURN_FACTOR * MIN_TURN_RADIUS, rel=1e-3)
    ratio = path.point(math.pi / 4)[1] / path.point(math.pi / 4)[0]  # the Table I shape
    assert ratio == pytest.approx(0.6 * math.sin(math.pi / 2) / (0.4 * math.sin(math.pi / 4)))


@pytest.mark.slow
def test_lemniscate_first_loop_is_followed():
    """Over the first loop tip of the default lemniscate (the run's first 500 s: the
    tightest turn comes at a quarter lap, about 420 s) the cross-track error stays within
    0.1 body length RMS after the approach (the whole lap: ``biofish swim --path
    lemniscate``, README)."""
    o = run_swim(SwimScenario(path="lemniscate", duration=500.0))
    L = o.setup.scenario.length
    e = np.asarray(o.log["e"])
    t = np.asarray(o.log["t"])
    assert not o.diverged
    assert np.sqrt(np.mean(e[t > 100] ** 2)) <= 0.1 * L


def test_min_turn_radius_is_what_the_fish_turns():
    """A constant bias at the limit turns the fish on a circle of about MIN_TURN_RADIUS."""
    from biofish_pin.tasks.swim.analysis import OpenLoopGait

    setup = build_swim(SwimScenario(duration=30.0))
    f = setup.gait.frequency
    setup.reference = OpenLoopGait(setup.cpg, GaitCommand(f, 0.05, 0.5), 1e-3)
    r = setup.simulator(log_every=10).run(setup.q0, setup.v0, 30.0)
    xy = r.q[r.t > 15, :2]
    A = np.c_[2 * xy, np.ones(len(xy))]
    c = np.linalg.lstsq(A, (xy**2).sum(1), rcond=None)[0]
    radius = math.sqrt(c[2] + c[0] ** 2 + c[1] ** 2) / setup.scenario.length
    assert radius == pytest.approx(MIN_TURN_RADIUS, rel=0.1)
    assert c[1] < 0, "a positive bias turns this fish to −ψ (clockwise)"


def test_swim_cli_writes_a_replay_the_viewer_reads(tmp_path):
    from biofish_pin import cli
    from biofish_pin.viewer import load_replay

    out = tmp_path / "swim"
    assert cli.main(["swim", "--duration", "6", "--out", str(out), "--json"]) == 0
    for name in ("top_view.png", "time_histories.png", "tail.png", "summary.json"):
        assert (out / name).stat().st_size > 0
    rep = load_replay(out / "swim.npz")
    assert rep.root == "freeflyer" and rep.vehicle == "fish" and len(rep.t) > 10
    assert rep.q_ref is not None and rep.q_ref.shape == rep.q.shape


def test_cpg_segment_equals_step_by_step(cpg):
    import copy

    other = copy.deepcopy(cpg)
    for command in (GaitCommand(2.0, 0.07, 0.2), GaitCommand(1.0, 0.03, -0.3)):
        cpg.command(command)
        other.command(command)
        th, dth, ddth = cpg.segment(150, 1e-3)
        for j in range(150):
            a, b, c = other.sample()
            other.step(1e-3)
            np.testing.assert_allclose(th[j], a, atol=1e-12)
            np.testing.assert_allclose(dth[j], b, atol=1e-11)
            np.testing.assert_allclose(ddth[j], c, atol=1e-9)
    np.testing.assert_allclose(cpg.x, other.x, atol=1e-12)


def test_heading_is_the_yaw_of_the_rotation():
    """The closed-form heading of the observation and the guidance is atan2(R10, R00) of the
    quaternion's rotation, for any attitude."""
    import pinocchio as pin

    from biofish_pin.tasks.swim.scenario import heading

    rng = np.random.default_rng(5)
    q = np.zeros(9)
    for _ in range(200):
        quat = pin.Quaternion(*rng.normal(size=4)).normalized()
        q[3:7] = quat.coeffs()
        R = quat.toRotationMatrix()
        assert heading(q) == pytest.approx(np.arctan2(R[1, 0], R[0, 0]), abs=1e-12)


def test_cpg_segments_of_many_equal_each_alone(cpg):
    """The vector environment's one product over many CPGs gives each CPG's own segment and
    leaves each in its own state; a CPG of another oscillator is computed on its own."""
    import copy

    from biofish_pin.tasks.swim.cpg import segments

    other = TailCPG(TailGait(np.array([0.1, 0.3]), np.array([0.0, -1.0]), 9.0), 0.05, [0.6, 0.9])
    states = [copy.deepcopy(cpg) for _ in range(3)]
    commands = (GaitCommand(2.0, 0.07, 0.2), GaitCommand(1.0, 0.03, -0.3), GaitCommand(3.0, 0.0))
    for c, command in zip(states, commands, strict=True):
        c.command(command)
        c.step(0.37)  # different filter states and phases
    for last in (states[2], other):
        group = copy.deepcopy([*states[:2], last])
        solo = copy.deepcopy(group)
        th, dth, ddth = segments(group, 80, 1e-3)
        assert th.shape == (3, 80, 2)
        for i, c in enumerate(solo):
            a, b, d = c.segment(80, 1e-3)
            np.testing.assert_allclose(th[i], a, rtol=0, atol=1e-14)
            np.testing.assert_allclose(dth[i], b, rtol=0, atol=1e-13)
            np.testing.assert_allclose(ddth[i], d, rtol=0, atol=1e-11)
            np.testing.assert_allclose(group[i].x, c.x, rtol=0, atol=1e-14)
            assert group[i].phase == pytest.approx(c.phase, abs=1e-14)


def test_compiled_cpg_kernel_equals_its_numpy_twin(cpg):
    """tail_segments' compiled kernel writes what the NumPy segments() computes, into the
    tail columns only (the head columns keep the measured head state), and moves the CPGs
    the same; a CPG of another oscillator falls back to the NumPy path."""
    import copy

    from biofish_pin.tasks.swim.cpg import segments
    from biofish_pin.tasks.swim.scenario import tail_segments

    other = TailCPG(TailGait(np.array([0.1, 0.3]), np.array([0.0, -1.0]), 9.0), 0.05, [0.6, 0.9])
    rng = np.random.default_rng(3)
    states = [copy.deepcopy(cpg) for _ in range(4)]
    for c, f in zip(states, (0.7, 1.9, 2.6, 4.2), strict=True):
        c.command(GaitCommand(f, 0.9 * c.max_amplitude(0.1) * rng.uniform(), 0.1))
        c.step(rng.uniform(0.05, 2.0))  # filters mid-way, phases apart
    for group in (states, [*states[:3], other]):
        fast, ref = copy.deepcopy(group), copy.deepcopy(group)
        q, v = rng.normal(size=(len(group), 9)), rng.normal(size=(len(group), 8))
        qr, vr, ar = tail_segments(fast, q, v, 120, 1e-3)
        th, dth, ddth = segments(ref, 120, 1e-3)
        np.testing.assert_allclose(qr[:, :, 7:9], th, rtol=0, atol=1e-14)
        np.testing.assert_allclose(vr[:, :, 6:8], dth, rtol=0, atol=1e-13)
        np.testing.assert_allclose(ar[:, :, 6:8], ddth, rtol=0, atol=1e-11)
        assert np.abs(ddth).max() > 1.0  # a real test: the tails accelerate
        np.testing.assert_array_equal(qr[:, :, :7], np.repeat(q[:, None, :7], 120, axis=1))
        np.testing.assert_array_equal(vr[:, :, :6], np.repeat(v[:, None, :6], 120, axis=1))
        assert not ar[:, :, :6].any()
        for a, b in zip(fast, ref, strict=True):
            np.testing.assert_array_equal(a.x, b.x)
            assert a.phase == b.phase


@pytest.mark.parametrize("offset", [0.0, 0.1, 0.2, 0.3, 0.4])
def test_wake_width_is_the_true_peak_to_peak_at_any_beat_grid(offset):
    """A synthetic straight swim (heading 0.3 rad, with a lateral drift) of known
    peak-to-peak 0.0365 m at 1.5 Hz: the excursion is within 0.5 % whatever the phase at which
    the beat grid starts (a per-beat line fit gave 0.0335–0.0414 m)."""
    from biofish_pin.tasks.swim.scenario import excursion_pp

    f, A, U, th = 1.5, 0.0365, 0.17, 0.3
    t = np.arange(0.0, 12.0, 0.01) + offset / f
    local = np.column_stack([U * t, A / 2 * np.sin(2 * np.pi * f * t) + 0.01 * t])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    assert excursion_pp(t, local @ R.T, f) == pytest.approx(A, rel=5e-3)


def test_wake_width_follows_a_curved_track():
    """On a circle of radius 2 m the lateral excursion is still the oscillation's."""
    from biofish_pin.tasks.swim.scenario import excursion_pp

    f, A, r, U = 2.0, 0.03, 2.0, 0.2
    t = np.arange(0.0, 20.0, 0.005)
    phi = U * t / r
    rad = r + A / 2 * np.sin(2 * np.pi * f * t)
    P = np.column_stack([rad * np.cos(phi), rad * np.sin(phi)])
    assert excursion_pp(t, P, f) == pytest.approx(A, rel=1e-2)


@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_integral_los_removes_the_steady_offset_of_a_cross_current(sigma):
    """A vehicle that steers its heading to the LOS course but drifts with a cross current
    c: plain LOS settles at e = Δ·c/√(U² − c²) off the line; integral LOS settles on it."""
    from biofish_pin.guidance.planar import StraightLine

    U, c, delta, dt = 1.0, 0.2, 2.0, 0.01
    g = LOSGuidance(StraightLine((0.0, 0.0), 0.0), delta, integral_gain=sigma)
    xy = np.array([0.0, 1.0])
    for _ in range(int(400 / dt)):
        chi, _ = g.update(xy, dt)
        xy = xy + dt * (U * np.array([math.cos(chi), math.sin(chi)]) + np.array([0.0, c]))
    e = g.path.closest(xy, g.s).e
    if sigma == 0.0:
        assert e == pytest.approx(delta * c / math.sqrt(U * U - c * c), rel=1e-3)
    else:
        assert abs(e) < 1e-3
