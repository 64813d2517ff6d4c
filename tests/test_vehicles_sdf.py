"""SDF (gz-sim) vehicles: what is read (links, joints, inertials, collision buoyancy, the
Hydrodynamics, Thruster and LiftDrag systems), what is refused with its name, the compiled
core on them, and the round trip through Vehicle.to_sdf."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from biofish_pin import vehicles
from biofish_pin.exceptions import InvalidParameterError, ModelLoadError
from biofish_pin.sim.backends import compiled
from biofish_pin.vehicles.sdf import SDFWarning

from .conftest import assert_compiled_matches, random_state

# written for these tests from gz-sim's conventions (no third-party file)
AUV = """<sdf version="1.9">
  <model name="test_auv">
    <link name="base_link">
      <pose>0 0 0 0 0 0</pose>
      <inertial>
        <pose>0.01 0 -0.005 0 0 0</pose>
        <mass>30.0</mass>
        <inertia><ixx>0.18</ixx><iyy>3.4</iyy><izz>3.4</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <collision name="hull">
        <geometry><cylinder><radius>0.095</radius><length>1.1</length></cylinder></geometry>
        <pose>0 0 0 0 1.5707963267948966 0</pose>
      </collision>
    </link>
    <link name="propeller">
      <pose>-0.6 0.05 0 0 0 0</pose>
      <inertial><mass>0.05</mass><inertia><ixx>1e-5</ixx><iyy>1e-5</iyy><izz>1e-5</izz></inertia></inertial>
    </link>
    <joint name="propeller_joint" type="revolute">
      <parent>base_link</parent><child>propeller</child>
      <axis><xyz>1 0 0</xyz><limit><lower>-1e16</lower><upper>1e16</upper></limit></axis>
    </joint>
    <link name="rudder">
      <pose>-0.5 0 0 0 0 0</pose>
      <inertial><pose>-0.03 0 0 0 0 0</pose><mass>0.3</mass><inertia><ixx>1e-4</ixx><iyy>2e-4</iyy><izz>1e-4</izz></inertia></inertial>
      <collision name="rudder_plate"><pose>0 0 0 0 0 0</pose><geometry><box><size>0.06 0.004 0.1</size></box></geometry></collision>
    </link>
    <joint name="rudder_joint" type="revolute">
      <parent>base_link</parent><child>rudder</child>
      <axis><xyz>0 0 1</xyz><limit><lower>-0.4</lower><upper>0.4</upper><effort>5</effort><velocity>1</velocity></limit></axis>
    </joint>
    <link name="dvl"><pose>0.2 0 -0.09 0 0 0</pose></link>
    <joint name="dvl_joint" type="fixed"><parent>base_link</parent><child>dvl</child></joint>
    <plugin filename="gz-sim-hydrodynamics-system" name="gz::sim::systems::Hydrodynamics">
      <link_name>base_link</link_name>
      <water_density>1025</water_density>
      <xDotU>-1.1</xDotU><yDotV>-30.0</yDotV><zDotW>-30.0</zDotW>
      <kDotP>-0.01</kDotP><mDotQ>-3.0</mDotQ><nDotR>-3.0</nDotR>
      <mDotW>0.5</mDotW><zDotQ>0.5</zDotQ>
      <xU>-2.0</xU><yV>-20</yV><zW>-20</zW><kP>-0.1</kP><mQ>-2</mQ><nR>-2</nR>
      <xUabsU>-4</xUabsU><yVabsV>-120</yVabsV><zWabsW>-120</zWabsW><kPabsP>-0.01</kPabsP><mQabsQ>-8</mQabsQ><nRabsR>-8</nRabsR>
    </plugin>
    <plugin filename="gz-sim-thruster-system" name="gz::sim::systems::Thruster">
      <joint_name>propeller_joint</joint_name>
      <thrust_coefficient>0.004422</thrust_coefficient>
      <fluid_density>1025</fluid_density>
      <propeller_diameter>0.2</propeller_diameter>
    </plugin>
    <plugin filename="gz-sim-lift-drag-system" name="gz::sim::systems::LiftDrag">
      <link_name>rudder</link_name><a0>0</a0><cla>4.13</cla><cda>0.2</cda><alpha_stall>0.35</alpha_stall>
      <area>0.006</area><air_density>1025</air_density><cp>-0.03 0 0</cp><forward>1 0 0</forward><upward>0 1 0</upward>
    </plugin>
    <plugin filename="gz-sim-odometry-publisher-system" name="gz::sim::systems::OdometryPublisher"/>
  </model>
</sdf>
"""


def _write(tmp_path, text=AUV, name="auv.sdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def auv(tmp_path):
    with pytest.warns(SDFWarning, match="OdometryPublisher"):
        return vehicles.from_file(_write(tmp_path), fluid_density=1025.0)


def test_links_joints_and_inertials(auv):
    assert auv.name == "test_auv" and auv.base_frame == "base_link"
    assert auv.model.nv == 7  # the propeller's spin is the thruster's, not a body DOF
    assert auv.mass == pytest.approx(30.35)
    assert auv.params.link_names == ("base_link", "rudder") and auv.params.dry == ("propeller",)
    joint = auv.model.joints[auv.model.getJointId("rudder_joint")]
    assert auv.model.upperPositionLimit[joint.idx_q] == 0.4
    assert auv.model.effortLimit[joint.idx_v] == 5.0


def test_buoyancy_is_the_collision_volume_times_the_fluid_density(auv):
    hull = math.pi * 0.095**2 * 1.1
    plate = 0.06 * 0.004 * 0.1
    assert auv.params.link("base_link").volume == pytest.approx(hull)
    assert auv.params.link("rudder").volume == pytest.approx(plate)
    assert auv.displaced_mass == pytest.approx(1025.0 * (hull + plate))


def test_hydrodynamics_signs_and_cross_terms(auv):
    """gz's derivatives are Fossen's with the sign: M_A = -[xDotU ...], D = -[xU ...]."""
    hull = auv.params.link("base_link")
    np.testing.assert_allclose(np.diag(hull.added_mass), [1.1, 30, 30, 0.01, 3, 3])
    assert hull.added_mass[4, 2] == hull.added_mass[2, 4] == -0.5  # mDotW = zDotQ = 0.5
    np.testing.assert_allclose(hull.linear_damping, [2, 20, 20, 0.1, 2, 2])
    np.testing.assert_allclose(hull.quadratic_damping, [4, 120, 120, 0.01, 8, 8])
    rudder = auv.params.link("rudder")  # buoyancy only (no Hydrodynamics system)
    assert not rudder.added_mass.any() and not rudder.linear_damping.any()


def test_thrusters_and_surfaces_are_listed_with_their_poses(auv):
    motor, thruster = auv.actuators
    assert motor.joint == "rudder_joint"
    assert thruster.joint == "propeller_joint" and thruster.link == "base_link"
    np.testing.assert_allclose(thruster.position, [-0.6, 0.05, 0.0])
    np.testing.assert_allclose(thruster.direction, [1.0, 0.0, 0.0])
    assert thruster.thrust_coefficient == 0.004422 and thruster.propeller_diameter == 0.2
    (surface,) = auv.surfaces
    assert surface.link == "rudder" and surface.cla == 4.13 and surface.area == 0.006
    np.testing.assert_allclose(surface.upward, [0, 1, 0])


def test_a_thrusters_column_is_its_wrench_on_the_base(auv):
    """At the neutral pose a unit thrust along x at (-0.6, 0.05, 0) is the wrench
    [d; p × d] = [1, 0, 0; 0, 0, -0.05] on the base, nothing on the rudder."""
    B = auv.actuator_matrix()
    np.testing.assert_allclose(B[:, 1], [1, 0, 0, 0, 0, -0.05, 0], atol=1e-15)
    np.testing.assert_array_equal(B[:, 0], [0, 0, 0, 0, 0, 0, 1])


@pytest.mark.skipif(not compiled.available(), reason="compiled core not built")
@pytest.mark.parametrize("root", ["freeflyer", "euler"])
def test_compiled_equals_python_on_the_sdf_vehicle(tmp_path, root, rng):
    with pytest.warns(SDFWarning):
        auv = vehicles.from_file(_write(tmp_path), root=root, fluid_density=1025.0)
    assert_compiled_matches(auv.plant(), rng)


def _gz_lift_drag(s, R, vel, omega, cp_world):
    """gz-sim's LiftDrag::Update written out in the world frame (force, torque about the link
    origin), for the surface ``s`` on a link of rotation ``R``."""
    import math

    v = vel + np.cross(omega, cp_world)
    if np.linalg.norm(v) <= 0.01:
        return np.zeros(3), np.zeros(3)
    vhat = v / np.linalg.norm(v)
    fwd = R @ s.forward
    if fwd @ v <= 0.0:
        return np.zeros(3), np.zeros(3)
    up = R @ s.upward
    span = np.cross(fwd, up)
    span /= np.linalg.norm(span)
    sin_sweep = np.clip(span @ vhat, -1, 1)
    cos2 = 1.0 - sin_sweep**2
    vld = v - (v @ span) * span
    drag_dir = -vld / np.linalg.norm(vld)
    lift = np.cross(span, vld)
    lift /= np.linalg.norm(lift)
    ca = np.clip(lift @ up, -1, 1)
    alpha = s.a0 + math.acos(ca) if lift @ fwd >= 0 else s.a0 - math.acos(ca)
    while abs(alpha) > 0.5 * math.pi:
        alpha = alpha - math.pi if alpha > 0 else alpha + math.pi
    q = 0.5 * s.fluid_density * (vld @ vld)
    if alpha > s.alpha_stall:
        cl = max(0.0, (s.cla * s.alpha_stall + s.cla_stall * (alpha - s.alpha_stall)) * cos2)
        cd = (s.cda * s.alpha_stall + s.cda_stall * (alpha - s.alpha_stall)) * cos2
    elif alpha < -s.alpha_stall:
        cl = min(0.0, (-s.cla * s.alpha_stall + s.cla_stall * (alpha + s.alpha_stall)) * cos2)
        cd = (-s.cda * s.alpha_stall + s.cda_stall * (alpha + s.alpha_stall)) * cos2
    else:
        cl, cd = s.cla * alpha * cos2, s.cda * alpha * cos2
    force = cl * q * s.area * lift + abs(cd) * q * s.area * drag_dir
    return force, np.cross(cp_world, force)  # cm = 0 here


def test_a_lift_drag_surface_is_gzs_formula(auv, rng):
    """The plant's LiftDrag force equals gz-sim's Update written out in the world frame, at
    random poses and twists on both sides of the stall (1e-12 relative)."""
    import pinocchio as pin

    from biofish_pin.hydro.lift_drag import LiftDrag

    plant = auv.plant()
    model = plant.model
    data = model.createData()
    (s,) = auv.surfaces
    law = plant.water[LiftDrag]
    link = model.getFrameId(s.link, pin.BODY)
    seen = set()
    for _ in range(200):
        q, v = random_state(model, rng, v_scale=1.0)
        v[0] += 1.5  # mostly from ahead (a non-reversible surface)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        oMl = data.oMf[link]
        twist = pin.getFrameVelocity(model, data, link, pin.LOCAL_WORLD_ALIGNED)
        cp_world = oMl.rotation @ s.cp
        f, tq = _gz_lift_drag(s, oMl.rotation, twist.linear, twist.angular, cp_world)
        J = pin.computeFrameJacobian(model, data, q, link, pin.LOCAL_WORLD_ALIGNED)
        want = J[:3].T @ f + J[3:].T @ tq
        plant.fluid.update(q, v, 0.0)
        got = law.force(plant.fluid, 0.0)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * max(1.0, abs(want).max()))
        u = plant.fluid.frame_vr[law.frames[0]][:3]
        if np.linalg.norm(u) > 0.01 and u @ s.forward > 0:
            alpha = abs(np.arctan2(u @ s.upward, u @ s.forward))
            seen.add(bool(alpha > s.alpha_stall))
    assert seen == {True, False}  # below and past the stall


@pytest.mark.skipif(not compiled.available(), reason="compiled core not built")
def test_a_broken_compiled_stall_fails_the_sdf_vehicles_twin(auv, rng):
    plant = auv.plant()
    broken = compiled.compiled_plant(plant, broken_term=21)
    worst = 0.0
    for _ in range(30):
        q, v = random_state(auv.model, rng, v_scale=1.0)
        v[0] += 1.5
        a = plant.forward_dynamics(q, v, np.zeros(auv.model.nv), 0.0)
        gap = np.abs(broken.forward_dynamics(q, v, np.zeros(auv.model.nv), 0.0) - a).max()
        worst = max(worst, gap / np.abs(a).max())
    assert worst > 1e-6


@pytest.mark.parametrize("name", ["sdf", "fish", "fish3", "paper_scale"])
def test_to_sdf_round_trips_the_dynamics(tmp_path, name, rng):
    """read(write(v)) has the same ν̇ to 1e-12 relative (the fish with its Lighthill fin)."""
    if name == "sdf":
        with pytest.warns(SDFWarning):
            vehicle = vehicles.from_file(_write(tmp_path), fluid_density=1025.0)
    else:
        vehicle = vehicles.build(name)
    out = vehicle.to_sdf(tmp_path / "out.sdf")
    again = vehicles.from_file(out, fluid_density=float(vehicle.params.density))
    assert set(again.params.link_names) == set(vehicle.params.link_names)
    assert len(again.thrusters) == len(vehicle.thrusters)
    assert (again.params.fin is None) == (vehicle.params.fin is None)
    for _ in range(10):
        q, v = random_state(vehicle.model, rng)
        tau, t = rng.normal(size=vehicle.model.nv), float(rng.uniform(0, 5))
        a = vehicle.plant().forward_dynamics(q, v, tau, t)
        b = again.plant().forward_dynamics(q, v, tau, t)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.abs(a).max())
    np.testing.assert_allclose(again.actuator_matrix(), vehicle.actuator_matrix(), atol=1e-14)


@pytest.mark.parametrize(
    ("old", "new", "error", "message"),
    [
        (
            "<xU>-2.0</xU>",
            "<xU>-2.0</xU><xUabsV>-1.0</xUabsV>",
            ModelLoadError,
            r"quadratic damping \['xUabsV'\]",
        ),
        (
            "<box><size>0.06 0.004 0.1</size></box>",
            "<mesh><uri>fin.dae</uri></mesh>",
            ModelLoadError,
            "collision <mesh> has no volume",
        ),
        (
            "<pose>0 0 0 0 1.5707963267948966 0</pose>",
            "<pose>0.1 0 0 0 1.5707963267948966 0</pose>",
            ModelLoadError,
            "buoyancy centroid",
        ),
        (
            "<parent>base_link</parent><child>rudder</child>",
            "<parent>hull</parent><child>rudder</child>",
            ModelLoadError,
            "names link 'hull'",
        ),
        ("<mDotW>0.5</mDotW>", "<mDotW>0.9</mDotW>", InvalidParameterError, "symmetric"),
        (
            "<joint_name>propeller_joint</joint_name>",
            "<joint_name>prop</joint_name>",
            ModelLoadError,
            r"joints \['prop'\]",
        ),
        ("<mass>30.0</mass>", "<mass>heavy</mass>", ModelLoadError, "line"),
    ],
)
def test_what_is_not_read_is_refused_by_name(tmp_path, old, new, error, message):
    assert old in AUV
    path = _write(tmp_path, AUV.replace(old, new, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SDFWarning)  # the odometry plugin, when it gets there
        with pytest.raises(error, match=message):
            vehicles.from_file(path)


def test_an_sdf_takes_no_sidecar_and_no_length(tmp_path):
    path = _write(tmp_path)
    with pytest.raises(InvalidParameterError, match="none for an SDF"):
        vehicles.from_file(path, length=2.0)
    with pytest.raises(ModelLoadError, match="one <model>"):
        vehicles.from_file(_write(tmp_path, "<sdf version='1.9'></sdf>", "empty.sdf"))
    with pytest.raises(ModelLoadError, match="malformed XML"):
        vehicles.from_file(_write(tmp_path, "<sdf", "broken.sdf"))


@pytest.mark.filterwarnings("ignore::biofish_pin.vehicles.sdf.SDFWarning")
def test_gz_cross_terms_and_disable_coriolis_are_read_and_round_trip(tmp_path, rng):
    """gz's off-diagonal linear (yR) and N_{v|v|}-type quadratic (nVabsV) terms become the
    couplings, disable_coriolis the vehicle's switch; to_sdf writes them back (same ν̇)."""
    text = AUV.replace("<xU>-2.0</xU>", "<xU>-2.0</xU><yR>-1.0</yR><nVabsV>-0.7</nVabsV>", 1)
    text = text.replace(
        "<water_density>1025</water_density>",
        "<water_density>1025</water_density><disable_coriolis>true</disable_coriolis>",
        1,
    )
    vehicle = vehicles.from_file(_write(tmp_path, text), fluid_density=1025.0)
    hull = next(p for p in vehicle.params.links if p.linear_coupling.any())
    assert hull.linear_coupling[1, 5] == 1.0 and hull.quadratic_coupling[5, 1] == 0.7
    assert vehicle.params.added_mass_coriolis is False
    again = vehicles.from_file(vehicle.to_sdf(tmp_path / "out.sdf"), fluid_density=1025.0)
    assert again.params.added_mass_coriolis is False
    for _ in range(10):
        q, v = random_state(vehicle.model, rng)
        tau = rng.normal(size=vehicle.model.nv)
        a = vehicle.plant().forward_dynamics(q, v, tau, 0.0)
        b = again.plant().forward_dynamics(q, v, tau, 0.0)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.abs(a).max())
