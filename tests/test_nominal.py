"""Nominal-model families, and Lemma 1 along the paper trajectory for nominals where it is a
real check (not the |0.8 − 1| = 0.2 of the uniform family)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.nominals import FAMILIES, parse_nominal
from biofish_pin.plant import Plant
from biofish_pin.tasks.paper.scenario import PaperScenario, build, run_controller

from .conftest import random_state

LENGTH = 1.6


@pytest.fixture(scope="module")
def truth():
    p = hydro.load_hydro_params(length=LENGTH)
    robot = bf.load("freeflyer", length=LENGTH)
    return robot, Plant(robot, hydro.default_water(p)), p


@pytest.mark.parametrize(
    "text",
    [
        "uniform:0.8",
        "split:rigid=0.8,added_mass=0.5,damping=1,restoring=1",
        "constant:0.8",
        "diagonal:1.2",
        "rigid_only:0.8",
    ],
)
def test_text_round_trip(text):
    fam = parse_nominal(text)
    assert str(fam) == text and parse_nominal(str(fam)) == fam


@pytest.mark.parametrize(
    "text",
    [
        "",
        "uniform",
        "uniform:",
        "uniform:0",
        "uniform:-1",
        "uniform:nan",
        "uniform:inf",
        "cubic:0.8",
        "split:rigid",
        "split:mass=0.8",
        "split:rigid=0.8,rigid=0.7",
        "split:rigid=abc",
    ],
)
def test_bad_family_text_is_a_typed_error(text):
    with pytest.raises(bf.InvalidParameterError, match="nominal"):
        parse_nominal(text)


@given(st.text(max_size=30))
@settings(max_examples=200, deadline=None)
def test_any_text_parses_or_is_a_typed_error(text):
    try:
        fam = parse_nominal(text)
    except bf.InvalidParameterError:
        return
    assert fam.kind in FAMILIES


def _parts(truth_plant, q):
    """M_rb(q) and the fluid part M_f(q) of the true plant [kg, kg·m²]."""
    M = truth_plant.clone().augmented_mass_matrix(q)
    m = truth_plant.model
    Mrb = pin.crba(m, m.createData(), q)
    Mrb = np.triu(Mrb) + np.triu(Mrb, 1).T
    return Mrb, M - Mrb


def test_split_is_linear_in_its_factors(truth, rng):
    """M̄ of split:rigid=a,added_mass=b is a·M_rb(q) + b·M_f(q) at every q (mass matrices are
    linear in the inertial parameters and the added-mass coefficients)."""
    robot, plant, p = truth
    q0 = pin.neutral(robot.model)
    nm = parse_nominal("split:rigid=0.7,added_mass=0.4,damping=2,restoring=0.5").build(
        "freeflyer", LENGTH, p, plant, q0
    )
    for _ in range(20):
        q, _v = random_state(robot.model, rng)
        Mrb, Mf = _parts(plant, q)
        np.testing.assert_allclose(
            nm.plant.augmented_mass_matrix(q), 0.7 * Mrb + 0.4 * Mf, atol=1e-10
        )


def test_split_scales_damping_and_buoyancy(truth, rng):
    """The split factors reach the bias terms: damping and restoring forces scale with them."""
    robot, plant, p = truth
    q0 = pin.neutral(robot.model)
    only = {k: False for k in ("restoring", "added_mass", "damping", "lighthill", "froude_krylov")}
    for part, model in (("damping", "damping"), ("restoring", "restoring")):
        base = Plant(robot, hydro.default_water(p, **dict(only, **{model: True})))
        fam = parse_nominal(f"split:{part}=0.6")
        nm = fam.build("freeflyer", LENGTH, p, plant, q0)
        scaled = Plant(
            robot, hydro.default_water(p.scaled_parts(**{part: 0.6}), **dict(only, **{model: True}))
        )
        q, v = random_state(robot.model, rng)
        f_base = base.bias(q, v) - pin.nonLinearEffects(robot.model, robot.model.createData(), q, v)
        f_scaled = scaled.bias(q, v) - pin.nonLinearEffects(
            robot.model, robot.model.createData(), q, v
        )
        np.testing.assert_allclose(f_scaled, 0.6 * f_base, rtol=1e-9, atol=1e-9)
        assert nm.constant is None


def test_constant_diagonal_rigid_only(truth, rng):
    robot, plant, p = truth
    q0, _ = random_state(robot.model, rng)
    M0 = plant.augmented_mass_matrix(q0)
    const = parse_nominal("constant:0.8").build("freeflyer", LENGTH, p, plant, q0)
    np.testing.assert_allclose(const.constant, 0.8 * M0, rtol=1e-14)
    diag = parse_nominal("diagonal:0.8").build("freeflyer", LENGTH, p, plant, q0)
    np.testing.assert_allclose(diag.constant, np.diag(0.8 * np.diag(M0)), rtol=1e-14)
    dry = parse_nominal("rigid_only:0.8").build("freeflyer", LENGTH, p, plant, q0)
    assert dry.plant.water is None
    q, _ = random_state(robot.model, rng)
    Mrb, _Mf = _parts(plant, q)
    np.testing.assert_allclose(
        dry.plant.augmented_mass_matrix(q), 0.8 * Mrb, rtol=1e-12, atol=1e-12
    )


def test_scenario_uses_the_family():
    setup = build(PaperScenario(duration=3.0, nominal="constant:0.8"))
    assert isinstance(setup.nominal_inertia, np.ndarray)
    ctc = setup.controller("ctc_pd")
    np.testing.assert_array_equal(ctc.inertia, setup.nominal_inertia)
    assert PaperScenario(nominal="uniform:0.80").nominal == "uniform:0.8"
    with pytest.raises(bf.InvalidParameterError, match="nominal"):
        PaperScenario(nominal="uniform:3:4")


# ---------------------------------------------------------------- Lemma 1 along the trajectory


def _run(nominal, duration=10.0):
    out = run_controller(PaperScenario(duration=duration, nominal=nominal), "tde", log_every=5)
    lem = out.result.lemma1
    return out, lem[np.isfinite(lem)]


def test_lemma1_split_nominal_varies_holds_and_stays_bounded():
    """A split nominal's margin moves along the trajectory, stays below 1, the run is bounded."""
    out, lem = _run("split:rigid=0.8,added_mass=0.7")
    assert not out.diverged
    assert lem.max() < 1.0
    assert lem.max() - lem.min() > 0.01, "the margin should vary along the trajectory"


def test_lemma1_constant_nominal_breaks_and_diverges():
    """The usual TDE practice, M̄ = 0.8·M(q₀), breaks Lemma 1 on this fish and diverges.

    The unstable loop amplifies rounding: both backends agree to 1e-16 for the first second
    and to 1e-8 over four, then part, so *when* it diverges depends on the build (the Python
    backend at 9.7 s, the compiled core between 9 and 18 s); 30 s covers them."""
    out, lem = _run("constant:0.8", duration=30.0)
    assert lem.max() > 1.0
    assert out.diverged


@pytest.mark.parametrize("s, bounded", [(1.9, True), (2.1, False)])
def test_lemma1_uniform_boundary(s, bounded):
    """uniform:s has margin |s − 1| at every step: s < 2 holds and stays bounded, s > 2 not."""
    out, lem = _run(f"uniform:{s}", duration=3.0)
    np.testing.assert_allclose(lem, abs(s - 1.0), atol=1e-9)
    assert out.diverged is (not bounded)


def test_lemma1_is_sufficient_not_necessary():
    """rigid_only violates Lemma 1 at every step on this fish and still stays bounded."""
    out, lem = _run("rigid_only:0.8", duration=5.0)
    assert lem.min() > 1.0 and not out.diverged
