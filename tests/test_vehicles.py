"""Vehicles: the registry, a user's own description with its own link names, the sidecar's
rules (nothing silently ignored), scaling to a length in metres, and the compiled core on
every vehicle."""

from __future__ import annotations

import dataclasses
import textwrap

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro, vehicles
from biofish_pin.exceptions import InvalidParameterError, ModelLoadError
from biofish_pin.sim.backends import compiled

from .conftest import assert_compiled_matches, random_state

# A torpedo-like vehicle of a user's own: a hull, a rudder on a hinge, a massless sensor frame
USER_URDF = """<?xml version="1.0"?>
<robot name="torpedo">
  <link name="hull">
    <inertial><origin xyz="0.01 0 -0.004"/><mass value="9.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.6" iyz="0" izz="0.6"/></inertial>
    <collision><geometry><cylinder radius="0.06" length="0.9"/></geometry></collision>
  </link>
  <joint name="rudder_hinge" type="revolute">
    <parent link="hull"/><child link="rudder"/><origin xyz="-0.48 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" velocity="2.0" effort="3.0"/>
  </joint>
  <link name="rudder">
    <inertial><origin xyz="-0.03 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="dvl_joint" type="fixed">
    <parent link="hull"/><child link="dvl"/><origin xyz="0.2 0 -0.06"/>
  </joint>
  <link name="dvl"/>
</robot>
"""

HULL = """
[links.hull]
volume = 9.2e-3
center = [0.0, 0.0, 0.0]
added_mass = [0.5, 8.0, 8.0, 0.0, 0.5, 0.5]
linear_damping = [2.0, 10.0, 10.0, 0.1, 1.0, 1.0]
quadratic_damping = [3.0, 60.0, 60.0, 0.01, 3.0, 3.0]
"""
RUDDER = """
[links.rudder]
volume = 1.5e-4
center = [-0.03, 0.0, 0.0]
added_mass = [0.001, 0.05, 0.001, 0.0, 0.0, 1e-5]
linear_damping = [0.01, 0.5, 0.01, 0.0, 0.0, 0.001]
quadratic_damping = [0.01, 4.0, 0.01, 0.0, 0.0, 0.001]
"""
HEAD = "[vehicle]\nlength = 0.96\n\n[water]\ndensity = 1025.0\n"


def _write(tmp_path, sidecar: str, urdf: str = USER_URDF):
    path = tmp_path / "torpedo.urdf"
    path.write_text(urdf)
    (tmp_path / "torpedo_hydro.toml").write_text(textwrap.dedent(sidecar))
    return path


@pytest.fixture
def torpedo(tmp_path):
    return vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER))


def test_the_registry_has_the_fish_at_both_sizes_and_fish3():
    assert {"fish", "paper_scale", "fish3"} <= set(vehicles.names())
    assert vehicles.build("paper-scale").length == pytest.approx(1.6)
    fish3 = vehicles.build("fish3")
    assert fish3.model.nv == 9 and len(fish3.actuators) == 3
    assert fish3.params.link_names == ("head", "peduncle_front", "peduncle_rear", "caudal")
    with pytest.raises(InvalidParameterError, match="vehicle"):
        vehicles.build("no_such_vehicle")
    with pytest.raises(InvalidParameterError, match="root"):
        vehicles.build("fish", root="quaternion")


@pytest.mark.parametrize("root", ["freeflyer", "euler"])
@pytest.mark.parametrize(("name", "length"), [("fish", None), ("paper_scale", 1.6)])
def test_the_fish_vehicles_are_todays_plant(name, length, root, rng):
    """bf.vehicles.build gives exactly the plant the paper scenario builds today."""
    vehicle = vehicles.build(name, root=root)
    params = hydro.load_hydro_params(length=length)
    today = bf.Plant(bf.load(root, length=length), hydro.default_water(params))
    plant = vehicle.plant()
    for _ in range(20):
        q, v = random_state(vehicle.model, rng)
        tau, t = rng.normal(size=vehicle.model.nv), float(rng.uniform(0, 5))
        np.testing.assert_array_equal(
            plant.forward_dynamics(q, v, tau, t), today.forward_dynamics(q, v, tau, t)
        )


def test_a_users_description_with_its_own_names_loads(torpedo):
    assert torpedo.name == "torpedo" and torpedo.base_frame == "hull"
    assert torpedo.params.link_names == ("hull", "rudder")
    assert torpedo.mass == pytest.approx(9.2)
    assert torpedo.displaced_mass == pytest.approx(1025.0 * 9.35e-3)
    assert [m.joint for m in torpedo.actuators] == ["rudder_hinge"]
    assert torpedo.actuators[0].effort == 3.0
    B = torpedo.actuator_matrix(pin.neutral(torpedo.model))
    assert B.shape == (7, 1) and B[6, 0] == 1.0 and np.linalg.matrix_rank(B) == 1
    assert not hasattr(torpedo.params.fin, "span")  # no fin: no Lighthill thrust
    assert all(not isinstance(m, hydro.LighthillThrust) for m in torpedo.plant().water.models())


@pytest.mark.parametrize("link", ["hull", "rudder"])
def test_every_links_water_counts(tmp_path, link, rng):
    """Damping ×10 on one link changes ν̇ at a moving state (no link is ignored)."""
    base = vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER))
    links = tuple(
        dataclasses.replace(p, linear_damping=10 * p.linear_damping) if p.name == link else p
        for p in base.params.links
    )
    stronger = dataclasses.replace(base, params=dataclasses.replace(base.params, links=links))
    q, v = random_state(base.model, rng)
    tau = np.zeros(base.model.nv)
    a0 = base.plant().forward_dynamics(q, v, tau, 0.0)
    a1 = stronger.plant().forward_dynamics(q, v, tau, 0.0)
    assert np.abs(a1 - a0).max() > 1e-6 * np.abs(a0).max()


def test_a_forgotten_link_is_named(tmp_path):
    with pytest.raises(ModelLoadError, match=r"\['rudder'\] have mass but no water"):
        vehicles.from_file(_write(tmp_path, HEAD + HULL))


def test_a_dry_link_is_declared_and_a_frame_needs_nothing(tmp_path):
    dry = vehicles.from_file(_write(tmp_path, HEAD + HULL + "\n[links.rudder]\ndry = true\n"))
    assert dry.params.link_names == ("hull",) and dry.params.dry == ("rudder",)
    assert dry.displaced_mass == pytest.approx(1025.0 * 9.2e-3)


def test_a_sidecar_link_the_description_lacks_is_named(tmp_path):
    extra = RUDDER.replace("[links.rudder]", "[links.elevator]")
    with pytest.raises(ModelLoadError, match=r"\['elevator'\] are not links of the description"):
        vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER + extra))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[links.rudder]\ndry = false\n", "dry must be true and alone"),
        ("[links.rudder]\nvolume = 1e-4\n", "missing keys"),
        (RUDDER + "drag = 1.0\n", "unknown keys"),
    ],
)
def test_a_malformed_link_table_is_named(tmp_path, table, message):
    with pytest.raises(ModelLoadError, match=message):
        vehicles.from_file(_write(tmp_path, HEAD + HULL + table))


def test_length_is_a_length_in_metres_of_that_vehicle(tmp_path):
    """length=1.2 gives a 1.2 m torpedo (0.96 m declared): lengths ×1.25, masses ×1.25³."""
    path = _write(tmp_path, HEAD + HULL + RUDDER)
    base, big = vehicles.from_file(path), vehicles.from_file(path, length=1.2)
    k = 1.2 / 0.96
    assert big.length == pytest.approx(1.2)
    assert big.mass == pytest.approx(base.mass * k**3)
    hinge = big.model.getJointId("rudder_hinge")
    np.testing.assert_allclose(
        big.model.jointPlacements[hinge].translation,
        k * base.model.jointPlacements[hinge].translation,
    )
    assert big.params.link("hull").volume == pytest.approx(base.params.link("hull").volume * k**3)
    fish = vehicles.build("fish", length=0.7)
    assert fish.length == pytest.approx(0.7)
    assert fish.mass == pytest.approx(2.5 * 1.4**3)


def test_scaling_a_vehicle_without_a_reference_length_is_refused(tmp_path):
    path = _write(tmp_path, "[water]\ndensity = 1025.0\n" + HULL + RUDDER)
    assert vehicles.from_file(path).declares_length is False
    with pytest.raises(InvalidParameterError, match=r"\[vehicle\] length"):
        vehicles.from_file(path, length=1.2)


def test_not_a_urdf_is_refused(tmp_path):
    with pytest.raises(ModelLoadError, match="expected a URDF"):
        vehicles.from_file(tmp_path / "vehicle.xacro")
    with pytest.raises(ModelLoadError, match="not readable"):
        vehicles.from_file(tmp_path / "missing.urdf")
    with pytest.raises(InvalidParameterError, match="option"):
        vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER), colour="red")
    with pytest.raises(InvalidParameterError, match="fluid_density"):  # not silently ignored
        vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER), fluid_density=1025.0)


def test_the_nominal_vehicle_is_scaled_everywhere(torpedo):
    nominal = torpedo.nominal(0.8)
    q = pin.neutral(torpedo.model)
    np.testing.assert_allclose(
        pin.crba(nominal.model, nominal.model.createData(), q),
        0.8 * pin.crba(torpedo.model, torpedo.model.createData(), q),
        rtol=1e-14,
    )
    assert nominal.displaced_mass == pytest.approx(0.8 * torpedo.displaced_mass)


def test_buoyancy_and_weight_at_rest_are_the_declared_volumes_and_masses(torpedo):
    """At rest, level, in still water: the water's net force on the base is ρ g ΣV_k up and
    the rigid body's weight m g down, every link counted (hull and rudder)."""
    plant, model = torpedo.plant(), torpedo.model
    q, zero = pin.neutral(model), np.zeros(model.nv)
    ctx = plant.fluid
    ctx.update(q, zero, 0.0)
    water = plant.water.force(ctx, 0.0)
    g = 9.81
    np.testing.assert_allclose(water[:3], [0.0, 0.0, torpedo.displaced_mass * g], atol=1e-9)
    weight = pin.computeGeneralizedGravity(model, model.createData(), q)
    np.testing.assert_allclose(weight[:3], [0.0, 0.0, torpedo.mass * g], atol=1e-9)


@pytest.mark.skipif(not compiled.available(), reason="compiled core not built")
@pytest.mark.parametrize("name", ["fish", "paper_scale", "fish3", "torpedo"])
@pytest.mark.parametrize("root", ["freeflyer", "euler"])
def test_compiled_equals_python_on_every_vehicle(name, root, tmp_path, rng):
    """The compiled plant of each vehicle, in still water and in a current: 1e-10 relative."""
    if name == "torpedo":
        vehicle = vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER), root=root)
    else:
        vehicle = vehicles.build(name, root=root)
    current = hydro.SinusoidalCurrent(mean=[0.2, -0.1, 0.05], amplitude=[0.1, 0.05, 0.0])
    for cur in (None, current):
        assert_compiled_matches(vehicle.plant(current=cur), rng)


@pytest.mark.skipif(not compiled.available(), reason="compiled core not built")
@pytest.mark.parametrize("term", [1, 2, 4])
def test_a_broken_compiled_water_term_fails_the_user_vehicles_twin(tmp_path, term, rng):
    """Added-mass Coriolis, quadratic damping and buoyancy broken in the core: caught on a
    vehicle with other link names than the fish's."""
    vehicle = vehicles.from_file(_write(tmp_path, HEAD + HULL + RUDDER))
    plant = vehicle.plant()
    broken = compiled.compiled_plant(plant, broken_term=term)
    worst = 0.0
    for _ in range(20):
        q, v = random_state(vehicle.model, rng)
        tau = rng.normal(size=vehicle.model.nv)
        a_py = plant.forward_dynamics(q, v, tau, 0.0)
        gap = np.abs(broken.forward_dynamics(q, v, tau, 0.0) - a_py).max() / np.abs(a_py).max()
        worst = max(worst, gap)
    assert worst > 1e-9, f"breaking {compiled.BROKEN_TERMS[term]} went unnoticed ({worst:.1e})"


def test_the_cli_lists_the_vehicles(capsys):
    import json

    from biofish_pin.cli import main

    assert main(["vehicles", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["fish3"]["joint_dof"] == 3 and rows["fish3"]["base_dof"] == 6
    assert rows["paper_scale"]["length_m"] == pytest.approx(1.6)
    assert rows["fish"]["links"] == ["head", "peduncle", "caudal"]
    assert main(["vehicles"]) == 0
    text = capsys.readouterr().out
    assert "paper-scale: paper-scale (1.6 m), 81.92 kg, 1.6 m, 6 + 2 DOF" in text


@pytest.mark.parametrize("root", ["freeflyer", "euler"])
def test_the_paper_reference_is_sized_from_the_vehicle(root):
    """On fish3 (three tail joints) the lemniscate's samples have the model's sizes, and the
    vectorised grid equals the sample-by-sample one."""
    model = vehicles.build("fish3", root=root).model
    ref = bf.PaperReference(model)
    s = ref.sample(1.3)
    assert s.q.shape == (model.nq,) and s.v.shape == (model.nv,) and s.a.shape == (model.nv,)
    np.testing.assert_array_equal(s.q[-3:], 0.0)
    ts = np.array([0.0, 0.7, 1.3])
    q, v, a = ref.sample_many(ts)
    for k, t in enumerate(ts):
        one = ref.sample(t)
        np.testing.assert_allclose(q[k], one.q, atol=1e-15)
        np.testing.assert_allclose(v[k], one.v, atol=1e-15)
        np.testing.assert_allclose(a[k], one.a, atol=1e-15)
    with pytest.raises(bf.DimensionError, match="joints"):
        bf.base_configuration(model, np.zeros(6), np.zeros(2))


def test_the_sensors_truth_is_read_on_any_vehicles_base_and_joints(torpedo, rng):
    """The sensors' truth probe reads the base frame (the hull here) and every joint after the
    base (the rudder here, three tail joints on fish3), not the fish's names."""
    from biofish_pin.sensing.sensors.base import TruthProbe

    for vehicle in (torpedo, vehicles.build("fish3")):
        model = vehicle.model
        q, v = random_state(model, rng)
        truth = TruthProbe(model)(q, v, np.zeros(model.nv), 0.0)
        n = model.nv - 6
        assert truth.joint_q.shape == (n,) and truth.joint_v.shape == (n,)
        np.testing.assert_array_equal(truth.joint_q, q[-n:])
        np.testing.assert_array_equal(truth.joint_v, v[-n:])
        np.testing.assert_allclose(truth.twist, v[:6], atol=1e-12)  # free-flyer: the base twist
