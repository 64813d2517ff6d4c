"""The TDE family: each law on both backends, its broken compiled term caught, and its maths."""

from __future__ import annotations

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin.control import registry as controllers
from biofish_pin.control.adaptation import GradientInertiaScale
from biofish_pin.control.auxiliary import (
    AdaptiveSlidingMode,
    PDAuxiliary,
    SlidingMode,
    SuperTwisting,
    TerminalSlidingMode,
)
from biofish_pin.exceptions import InvalidParameterError
from biofish_pin.sim.backends import compiled
from biofish_pin.tasks.paper.scenario import PaperScenario, build
from biofish_pin.tasks.swim import SwimScenario, build_swim

needs_core = pytest.mark.skipif(not compiled.available(), reason="compiled core not built")

FAMILY = ("tde", "tde_smc", "tde_ntsm", "tde_asmc", "tde_sta", "tde_adaptive")
#: The broken compiled term of each variant (compiled.BROKEN_CONTROL_TERMS)
BROKEN = {"tde_smc": 9, "tde_asmc": 10, "tde_sta": 11, "tde_ntsm": 12, "tde_adaptive": 13}
NOISE = {"noise_q": 1e-5, "noise_v": 1e-4, "seed": 7}


@pytest.fixture(scope="module")
def paper():
    return build(PaperScenario())


def _run(setup, name, backend, duration=3.0, **params):
    ctrl = setup.controller(name, **{**NOISE, **params})
    return setup.simulator(ctrl, backend=backend).run(setup.q0, setup.v0, duration)


def _gap(a, b):
    return max(
        np.abs(getattr(a, f) - getattr(b, f)).max() / max(1.0, np.abs(getattr(a, f)).max())
        for f in ("q", "v", "tau")
    )


def test_every_law_is_registered_with_units():
    for name in FAMILY:
        entry = controllers.get(name)
        assert controllers.in_tde_family(name)
        assert entry.label.startswith("TDE")
        assert [p.name for p in entry.params[:8]] == [p.name for p in controllers.TDE_PARAMS]
        for p in entry.params:
            assert p.doc, f"{name}.{p.name} has no description"
            if p.kind == "float" and p.name not in ("exponent", "reach") and "scale" not in p.name:
                assert p.unit or p.name.startswith("adapt_rate"), f"{name}.{p.name} has no unit"


@needs_core
@pytest.mark.parametrize("name", FAMILY)
def test_python_and_compiled_agree_with_noise(paper, name):
    """3 s of the paper's lemniscate with measurement noise: 1e-10 on q, v and tau."""
    py = _run(paper, name, "python")
    cc = _run(paper, name, "compiled")
    assert cc.info["backend"] == "compiled"
    assert _gap(py, cc) < 1e-10


@needs_core
@pytest.mark.parametrize("name", sorted(BROKEN))
def test_a_broken_compiled_term_fails_the_twin(paper, name, monkeypatch):
    term = BROKEN[name]
    ref = _run(paper, name, "python", 1.0)
    real = controllers.translator_of

    def broken(ctrl):
        translate = real(ctrl)
        return lambda c, n: {**translate(c, n), "broken_term": term}

    monkeypatch.setattr(compiled.translate.controllers, "translator_of", broken)
    try:
        bad = _run(paper, name, "compiled", 1.0)
        gap = _gap(ref, bad)
    except bf.SimulationDiverged:
        gap = np.inf
    assert gap > 1e-6, f"breaking {compiled.BROKEN_CONTROL_TERMS[term]} went unnoticed ({gap:.1e})"


@needs_core
@pytest.mark.parametrize("name", FAMILY[1:])
def test_joint_space_on_the_free_swimmer(name):
    """Each law on the tail joints only (head unactuated): zero head torque, equal twins."""
    setup = build_swim(SwimScenario(vehicle="fish", duration=6.0))
    runs = {}
    for backend in ("python", "compiled"):
        ctrl = setup.controller(name, noise_v=1e-4, seed=2)
        assert list(ctrl.actuated) == [6, 7]
        sim = setup.simulator(ctrl, backend=backend)
        runs[backend] = sim.run(setup.q0, setup.v0, 0.5)
    py, cc = runs["python"], runs["compiled"]
    assert np.all(py.tau[:, :6] == 0.0) and np.all(cc.tau[:, :6] == 0.0)
    assert _gap(py, cc) < 1e-10


# ---------------------------------------------------------------- the maths of the parts


def _errors(rng, n=6):
    return rng.normal(size=n), rng.normal(size=n)


def test_sliding_laws_without_switching_are_the_paper_pd(rng):
    """K = 0 (and k1 = k2 = 0): every integral-sliding law is exactly the paper's u."""
    kp, kd = np.full(6, 18.0), np.full(6, 12.0)
    laws = [
        SlidingMode(0.0, 0.05),
        SuperTwisting(0.0, 0.0, 0.05),
        AdaptiveSlidingMode(0.0, 0.05, 0.025, 0.0, 0.0, 0.0, 1.0),
    ]
    pd = PDAuxiliary()
    for law in laws:
        law.reset(6)
        for _ in range(20):
            e, de = _errors(rng)
            np.testing.assert_array_equal(law(e, de, kp, kd, 1e-3), pd(e, de, kp, kd, 1e-3))


def test_integral_sliding_variable_starts_at_zero_and_integrates(rng):
    law = SlidingMode(1.0, 0.05)
    law.reset(3)
    kp, kd, dt = np.full(3, 18.0), np.full(3, 12.0), 1e-3
    e, de = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.0, -1.0])
    law(e, de, kp, kd, dt)
    np.testing.assert_array_equal(law.last_s, 0.0)
    law(e, de, kp, kd, dt)  # same errors one step later: s = Kp dt e
    np.testing.assert_allclose(law.last_s, kp * dt * e, rtol=1e-12)
    # inside the layer the switch is linear, outside it saturates at K
    u_in = law(e, de, kp, kd, dt) - (-kd * de - kp * e)
    np.testing.assert_allclose(u_in, -1.0 * law.last_s / 0.05, rtol=1e-12)


def test_adaptive_gain_rises_outside_the_vicinity_and_falls_inside():
    law = AdaptiveSlidingMode(0.5, 0.05, 0.025, 50.0, 0.0125, 0.0, 10.0)
    law.reset(1)
    kp, kd, dt = np.ones(1), np.ones(1), 1e-3
    law(np.zeros(1), np.zeros(1), kp, kd, dt)  # s0
    k0 = law.gain.copy()
    law(np.zeros(1), np.array([0.2]), kp, kd, dt)  # |s| = 0.2 > eps
    assert law.gain[0] == pytest.approx(k0[0] + dt * 50.0 * 0.2)
    k1 = law.gain.copy()
    law(np.zeros(1), np.array([0.01]), kp, kd, dt)  # |s| ~ 0.01 < eps: falls as beta/|s|
    assert law.gain[0] < k1[0]
    for _ in range(10000):
        law(np.zeros(1), np.zeros(1), kp, kd, dt)
    assert law.gain[0] == 0.0  # projected on [gain_min, gain_max]


def test_super_twisting_integral_accumulates_the_switch():
    law = SuperTwisting(0.0, 2.0, 0.05)
    law.reset(1)
    kp, kd, dt = np.ones(1), np.ones(1), 1e-3
    law(np.zeros(1), np.zeros(1), kp, kd, dt)
    for k in range(1, 6):
        u = law(np.zeros(1), np.array([1.0]), kp, kd, dt)  # s = 1 > phi: sat = 1
        # u = -kd de - nu, nu = (k - 1) dt k2 before this step's update
        assert u[0] == pytest.approx(-1.0 - (k - 1) * dt * 2.0)


def test_terminal_surface_matches_the_paper_rate_at_the_matched_error():
    law = TerminalSlidingMode(5.0 / 3.0, 1.0, 1.0, 0.05, 0.05)
    kp, kd = np.full(2, 18.0), np.full(2, 12.0)
    beta = law.beta(kp, kd)
    e = 0.05
    rate = (beta * e) ** (1.0 / law.exponent)  # |de| on s = 0
    np.testing.assert_allclose(rate, 1.5 * e, rtol=1e-12)
    law.reset(2)
    # on the surface with the sign of the paper (e > 0, de < 0) s is zero
    law(np.full(2, e), -rate, kp, kd, 1e-3)
    np.testing.assert_allclose(law.last_s, 0.0, atol=1e-15)


def test_terminal_law_refuses_zero_gains():
    law = TerminalSlidingMode(1.5, 1.0, 1.0, 0.05, 0.05)
    law.reset(1)
    with pytest.raises(InvalidParameterError, match="kp, kd"):
        law(np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1), 1e-3)


def test_scale_adaptation_finds_the_missing_inertia():
    """A plant whose answer to every asked change is 80 % of it (M̄ = 0.8 M): the
    normalised gradient drives c to 1.25, where Lemma 1's margin of a uniform nominal is 0."""
    law = GradientInertiaScale(rate=0.05, dead_zone=0.0)
    law.reset(3, 1)
    rng = np.random.default_rng(0)
    a = np.zeros(3)
    law.update(a, np.zeros(3))
    for _ in range(2000):
        w = rng.normal(size=3)
        a = a + 0.8 * law.scale[0] * (w - a)  # the plant's one-step answer to the asked change
        law.update(a, w)
    assert law.scale[0] == pytest.approx(1.25, rel=1e-3)


def test_scale_adaptation_respects_its_bounds_and_dead_zone():
    law = GradientInertiaScale(rate=0.5, dead_zone=10.0, scale_min=0.5, scale_max=2.0)
    law.reset(2, 1)
    law.update(np.zeros(2), np.ones(2))
    law.update(np.zeros(2), np.ones(2))  # |x| = 1.4 < d0: no change
    assert law.scale[0] == 1.0
    law = GradientInertiaScale(rate=1.0, scale_min=0.5, scale_max=2.0)
    law.reset(2, 1)
    for _ in range(50):
        law.update(np.zeros(2), np.ones(2))  # never answers: c climbs to its bound
    assert law.scale[0] == 2.0
    with pytest.raises(InvalidParameterError, match="scale0"):
        GradientInertiaScale(scale_min=2.0, scale_max=3.0)


def test_a_python_only_auxiliary_law_runs_over_the_compiled_plant(paper):
    """A user's auxiliary law (a subclass) has no compiled form: the law runs in Python."""

    class Mine(SlidingMode):
        pass

    ctrl = controllers.make_tde(paper, auxiliary=Mine(1.0, 0.05))
    assert not compiled.has_compiled_controller(ctrl)
    ref = controllers.make_tde(paper, auxiliary=SlidingMode(1.0, 0.05))
    a = paper.simulator(ctrl, backend="compiled").run(paper.q0, paper.v0, 0.3)
    b = paper.simulator(ref, backend="python").run(paper.q0, paper.v0, 0.3)
    assert _gap(a, b) < 1e-10


def test_a_provided_acceleration_has_no_compiled_form(paper):
    """A TDE law fed from outside (the sensing stage's estimator) runs only in Python: the
    compiled core would difference the velocity itself."""
    from biofish_pin.control.acceleration import ProvidedAcceleration

    ctrl = controllers.make_tde(paper)
    assert compiled.has_compiled_controller(ctrl)
    ctrl.acceleration = ProvidedAcceleration()
    assert not compiled.has_compiled_controller(ctrl)


@needs_core
def test_lemma1_of_a_proportional_nominal_is_its_fast_margin(paper, monkeypatch):
    """The 80 % uniform nominal gives M̄ = 0.8 M, so the core logs Lemma 1's margin as
    |r − 1| with no M⁻¹ and no norm (r times the adaptation's scale for tde_adaptive): equal
    to the Python backend's full ‖M⁻¹M̄ − I‖₂ at every step; with the scale left out
    (broken term 14) it is not, once the scale moves."""
    runs = {}
    for backend in ("python", "compiled"):
        ctrl = paper.controller("tde_adaptive")
        runs[backend] = paper.simulator(ctrl, backend=backend).run(paper.q0, paper.v0, 1.0)
    py, cc = runs["python"], runs["compiled"]
    assert np.isfinite(cc.lemma1).all() and np.ptp(py.lemma1) > 1e-3  # the scale moves
    np.testing.assert_allclose(cc.lemma1, py.lemma1, rtol=0, atol=1e-12)
    real = controllers.translator_of

    def broken(ctrl):
        translate = real(ctrl)
        return lambda c, n: {**translate(c, n), "broken_term": 14}

    monkeypatch.setattr(compiled.translate.controllers, "translator_of", broken)
    bad = paper.simulator(paper.controller("tde_adaptive"), backend="compiled").run(
        paper.q0, paper.v0, 1.0
    )
    assert np.abs(bad.lemma1 - py.lemma1).max() > 1e-3
