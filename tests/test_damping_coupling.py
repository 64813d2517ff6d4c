"""Full 6×6 and forward-speed damping, and the added mass's Coriolis and Munk switches:
Python against a direct evaluation of each formula, the compiled core against Python, a
broken compiled term failing its twin, dissipation, Froude scaling (issue 30)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biofish_pin import vehicles
from biofish_pin.hydro import AddedMass, Damping
from biofish_pin.hydro.params import _froude
from biofish_pin.sim.backends import compiled

from .conftest import assert_compiled_matches, random_state
from .test_hydro_fidelity import m2c  # Fossen's C(nu), written out
from .test_vehicles import HEAD, HULL, RUDDER, _write

COUPLED_HULL = HULL.replace(
    "[links.hull]\n",
    "[links.hull]\n"
    "linear_coupling = [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1.5], [0, 0, 0, 0, -0.8, 0],"
    " [0, 0, 0, 0, 0, 0], [0, 0, 0.3, 0, 0, 0], [0, -0.9, 0, 0, 0, 0]]\n"
    "quadratic_coupling = [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 2.0], [0, 0, 0, 0, -1.1, 0],"
    " [0, 0, 0, 0, 0, 0], [0, 0, 0.4, 0, 0, 0], [0, 0.6, 0, 0, 0, 0]]\n"
    "speed_damping = [0.0, 4.0, 4.0, 0.0, 0.3, 0.3]\n",
)


def _vehicle(tmp_path, water="", hull=COUPLED_HULL):
    head = HEAD.replace("[water]\n", "[water]\n" + water)
    return vehicles.from_file(_write(tmp_path, head + hull + RUDDER))


PVS_ZEROED = [(4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5)]


def _at_random_state(vehicle, rng):
    """The vehicle's plant and its fluid context updated at a random state."""
    plant = vehicle.plant()
    q, vel = random_state(plant.model, rng)
    plant.fluid.update(q, vel, 0.0)
    return plant, plant.fluid


def test_a_full_matrix_in_the_sidecar_splits_into_diagonal_and_coupling(tmp_path):
    full = np.arange(36.0).reshape(6, 6) / 10.0
    rows = ", ".join("[" + ", ".join(f"{x:g}" for x in r) + "]" for r in full)
    hull = HULL.replace(
        "linear_damping = [2.0, 10.0, 10.0, 0.1, 1.0, 1.0]", f"linear_damping = [{rows}]"
    )
    link = _vehicle(tmp_path, hull=hull).params.link("hull")
    np.testing.assert_array_equal(link.linear_damping, np.diag(full))
    np.testing.assert_array_equal(link.linear_coupling + np.diag(np.diag(full)), full)


def test_the_coupled_wrench_is_each_formula(tmp_path, rng):
    v = _vehicle(tmp_path)
    plant, ctx = _at_random_state(v, rng)
    d = plant.water[Damping]
    w = d.wrenches(ctx)
    for k, link in enumerate(v.params.links):
        n = ctx.vr[k]
        expect = -(link.linear_damping + link.quadratic_damping * np.abs(n)) * n
        expect -= link.linear_coupling @ n + link.quadratic_coupling @ (np.abs(n) * n)
        expect -= abs(n[0]) * link.speed_damping @ n
        np.testing.assert_allclose(w[k], expect, rtol=1e-13, atol=1e-13)
    Q = sum(ctx.J[k].T @ w[k] for k in range(ctx.n_links))
    np.testing.assert_allclose(d.force(ctx, 0.0), Q, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("coriolis,munk", [(True, True), (True, False), (False, True)])
def test_the_added_mass_switches_are_fossens_m2c_with_pvs_entries_zeroed(
    tmp_path, rng, coriolis, munk
):
    water = f"added_mass_coriolis = {str(coriolis).lower()}\nmunk_moment = {str(munk).lower()}\n"
    v = _vehicle(tmp_path, water)
    plant, ctx = _at_random_state(v, rng)
    am = plant.water[AddedMass]
    w = am.wrenches(ctx)
    acc = ctx.bias if ctx.still else ctx.bias - ctx.dnu_c
    for k, link in enumerate(v.params.links):
        C = m2c(link.added_mass, ctx.vr[k]) if coriolis else np.zeros((6, 6))
        if not munk:
            for i, j in PVS_ZEROED:
                C[i, j] = 0.0
        expect = -(link.added_mass @ acc[k] + C @ ctx.vr[k])
        np.testing.assert_allclose(w[k], expect, rtol=1e-12, atol=1e-12)
    Q = sum(ctx.J[k].T @ w[k] for k in range(ctx.n_links))
    np.testing.assert_allclose(am.force(ctx, 0.0), Q, rtol=1e-12, atol=1e-12)


def test_the_cross_term_form_is_m2c_itself(rng):
    """Our ν ×* (M_A ν) is Fossen's C_A(ν) ν (the textbook form, before any switch)."""
    from biofish_pin.hydro.added_mass import spatial_cross_force

    A = rng.standard_normal((6, 6))
    M = A @ A.T
    nu = rng.standard_normal(6)
    np.testing.assert_allclose(spatial_cross_force(nu, M @ nu), m2c(M, nu) @ nu, atol=1e-12)


def test_coupled_damping_with_a_dissipative_symmetric_part_removes_energy(tmp_path, rng):
    """ν_rᵀ f ≤ 0 when every map's symmetric part is positive semidefinite."""
    v = _vehicle(tmp_path)
    d = Damping(v.params)
    plant = v.plant()
    ctx = plant.fluid
    for _ in range(50):
        q, vel = random_state(plant.model, rng)
        ctx.update(q, vel, 0.0)
        for k, link in enumerate(v.params.links):
            sym = link.linear_coupling + link.linear_coupling.T + 2 * np.diag(link.linear_damping)
            if np.linalg.eigvalsh(sym).min() < 0:
                continue
            n = ctx.vr[k]
            lin = -(np.diag(link.linear_damping) + link.linear_coupling) @ n
            assert n @ lin <= 1e-12
        assert np.isfinite(d.force(ctx, 0.0)).all()


@pytest.mark.parametrize("root", ["freeflyer", "euler"])
@pytest.mark.parametrize("water", ["", "munk_moment = false\n", "added_mass_coriolis = false\n"])
def test_compiled_equals_python_with_coupling_and_switches(tmp_path, rng, root, water):
    if not compiled.available():
        pytest.skip("compiled core not built")
    head = HEAD.replace("[water]\n", "[water]\n" + water)
    v = vehicles.from_file(_write(tmp_path, head + COUPLED_HULL + RUDDER), root=root)
    assert_compiled_matches(v.plant(), rng, 20, 1e-10)


@pytest.mark.parametrize(("term", "water"), [(16, ""), (17, "munk_moment = false\n")])
def test_a_broken_compiled_coupling_or_munk_term_fails_its_twin(tmp_path, rng, term, water):
    if not compiled.available():
        pytest.skip("compiled core not built")
    head = HEAD.replace("[water]\n", "[water]\n" + water)
    plant = vehicles.from_file(_write(tmp_path, head + COUPLED_HULL + RUDDER)).plant()
    with pytest.raises(AssertionError):
        assert_compiled_matches(plant, rng, 20, 1e-10, broken_term=term)


def test_froude_scaling_of_the_matrices_keeps_the_dimensionless_damping(tmp_path):
    """Resizing by k scales each entry by wrench/velocity powers (force k³, moment k⁴,
    speed k^½, rate k^-½): the named powers of the diagonals agree."""
    from biofish_pin import scaling

    k = 2.3
    for kind, name in (("linear", "linear_damping"), ("quadratic", "quadratic_damping")):
        f = _froude(k, kind)
        assert np.isclose(f[0, 0], scaling.factor(f"{name}_translation", k))
        assert np.isclose(f[3, 3], scaling.factor(f"{name}_rotation", k))
    link = _vehicle(tmp_path).params.link("hull")
    big = link.resized(k)
    np.testing.assert_allclose(big.linear_coupling, link.linear_coupling * _froude(k, "linear"))
    np.testing.assert_allclose(big.speed_damping[1, 1], link.speed_damping[1, 1] * k**2)


def test_bad_matrices_and_switches_are_named(tmp_path):
    from biofish_pin.exceptions import BiofishError

    bad = [
        HULL.replace("[links.hull]\n", "[links.hull]\nlinear_coupling = [1.0, 2.0]\n"),
        HULL.replace("[links.hull]\n", "[links.hull]\nquadratic_coupling = [[1.0]]\n"),
        HULL.replace(
            "[links.hull]\n",
            "[links.hull]\nlinear_coupling = [" + ", ".join(["[1, 0, 0, 0, 0, 0]"] * 6) + "]\n",
        ),  # a nonzero diagonal belongs to linear_damping
    ]
    for hull in bad:
        with pytest.raises(BiofishError, match="hull"):
            _vehicle(tmp_path, hull=hull)
    with pytest.raises(BiofishError, match="munk_moment"):
        _vehicle(tmp_path, 'munk_moment = "no"\n')
    with pytest.raises(BiofishError, match="unknown keys"):
        _vehicle(tmp_path, "disable_coriolis = true\n")


def test_the_switches_survive_scaling_and_the_nominal(tmp_path):
    v = _vehicle(tmp_path, "munk_moment = false\nadded_mass_coriolis = false\n")
    for p in (v.params.scaled(0.8), v.params.resized(1.5), v.nominal(0.8).params):
        assert p.munk_moment is False and p.added_mass_coriolis is False
    assert dataclasses.replace(v.params).munk_moment is False
