"""The controller registry: every control law by name, built-ins and plug-ins alike.

>>> import biofish_pin as bf
>>> bf.controllers.names()[:3]
('tde', 'ctc_pd', 'pd')

Each entry's factory is ``make(setup, **params) -> Controller``, where ``setup`` is what
:func:`biofish_pin.build_scenario` (or :func:`biofish_pin.tasks.swim.build_swim`) returns.  A setup
supplies what a law needs: ``setup.robot.model``, ``setup.scenario.dt_control``,
``setup.nominal`` (the nominal plant), ``setup.nominal_inertia`` (TDE's M̄ source),
``setup.actuated`` (the controlled coordinates, None for all) and ``setup.gains(name)`` (the
scenario's default gains of a built-in law).

A third-party package adds a law with one entry point::

    [project.entry-points."biofish_pin.controllers"]
    mine = "my_package.control:make"      # make(setup) -> biofish_pin.control.Controller

or, in a session, ``bf.controllers.register(name="mine", factory=make, label="Mine")``.  It
then works in ``biofish reproduce --controller mine``, ``setup.simulator("mine")`` and on the
sweep axis ``controller``.  A law without a compiled translator runs in Python over the
compiled plant (:mod:`biofish_pin.sim.backends.compiled`).

Translators turn a built-in law into the numbers of the compiled core: ``translator(ctrl,
n_steps) -> dict`` (a nominal :class:`~biofish_pin.plant.Plant` is left as a Plant; the
compiled backend converts it).  They are looked up by the law's exact class, so a subclass
of a built-in (which may change the law) has none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import InvalidParameterError
from ..plant import Plant
from ..registry import Entry, Param, Registry
from . import ComputedTorquePD, Controller, PDController, TDEController
from .acceleration import ESTIMATORS, DifferenceEstimator, ProvidedAcceleration
from .adaptation import GradientInertiaScale
from .auxiliary import (
    AdaptiveSlidingMode,
    AuxiliaryLaw,
    PDAuxiliary,
    SlidingMode,
    SuperTwisting,
    TerminalSlidingMode,
)

#: The registry of control laws (entry-point group ``biofish_pin.controllers``).
registry = Registry(
    "controller",
    "biofish_pin.controllers",
    base=Controller,
    adapt=lambda name, obj, origin: Entry(name, lambda setup, **_: obj(setup), origin=origin),
)

KP = Param("kp", None, "1/s²", "proportional gain (default: the scenario's)", low=0.0, strict=True)
KD = Param("kd", None, "1/s", "derivative gain (default: the scenario's)", low=0.0, strict=True)


def _gains(setup: Any, name: str, kp: Any, kd: Any) -> tuple[Any, Any]:
    dkp, dkd = setup.gains(name)
    return (dkp if kp is None else kp), (dkd if kd is None else kd)


# ---------------------------------------------------------------- TDE (paper eq. 16)


def make_tde(
    setup: Any,
    *,
    kp: float | None = None,
    kd: float | None = None,
    delay_steps: int = 1,
    estimator: str = "velocity",
    noise_q: float = 0.0,
    noise_v: float = 0.0,
    filter_time_constant: float | None = None,
    seed: int = 0,
    auxiliary: AuxiliaryLaw | None = None,
    adaptation: GradientInertiaScale | None = None,
) -> TDEController:
    """The paper's TDE law on a setup (M̄ from ``setup.nominal_inertia``); with an
    ``auxiliary`` law or an ``adaptation`` of M̄, a member of the TDE family (same gains)."""
    kp_, kd_ = _gains(setup, "tde", kp, kd)
    if estimator not in ESTIMATORS:
        raise InvalidParameterError("estimator", estimator, f"one of {ESTIMATORS}")
    return TDEController(
        setup.robot.model,
        kp=kp_,
        kd=kd_,
        dt=setup.scenario.dt_control,
        inertia=setup.nominal_inertia,
        delay_steps=delay_steps,
        estimator=estimator,
        noise_q=noise_q,
        noise_v=noise_v,
        filter_time_constant=filter_time_constant or None,
        seed=seed,
        actuated=setup.actuated,
        auxiliary=auxiliary,
        adaptation=adaptation,
    )


# ---------------------------------------------------------------- the TDE family
# Every variant is the paper's TDE with one more part (control/auxiliary.py,
# control/adaptation.py), on the same K_P, K_D and, where the law has one, the same
# boundary layer: the gain rule of docs/controllers.md.

#: The boundary layer φ of every switching law [m/s, rad/s].
BOUNDARY_LAYER = 0.05
#: The switching gain K of the sliding laws [m/s², rad/s²].
SWITCHING_GAIN = 1.0


def make_tde_smc(
    setup: Any,
    *,
    switching_gain: float = SWITCHING_GAIN,
    boundary_layer: float = BOUNDARY_LAYER,
    **tde: Any,
) -> TDEController:
    """TDE with sliding-mode switching in a boundary layer (:class:`SlidingMode`)."""
    return make_tde(setup, auxiliary=SlidingMode(switching_gain, boundary_layer), **tde)


def make_tde_asmc(
    setup: Any,
    *,
    switching_gain: float = 0.5 * SWITCHING_GAIN,
    boundary_layer: float = BOUNDARY_LAYER,
    vicinity: float = 0.5 * BOUNDARY_LAYER,
    rate_up: float = 50.0,
    rate_down: float = 0.5 * BOUNDARY_LAYER * SWITCHING_GAIN,
    gain_min: float = 0.0,
    gain_max: float = 10.0 * SWITCHING_GAIN,
    **tde: Any,
) -> TDEController:
    """TDE with an adaptive switching gain (:class:`AdaptiveSlidingMode`)."""
    aux = AdaptiveSlidingMode(
        switching_gain, boundary_layer, vicinity, rate_up, rate_down, gain_min, gain_max
    )
    return make_tde(setup, auxiliary=aux, **tde)


def make_tde_sta(
    setup: Any,
    *,
    perturbation_rate: float = 2.0,
    boundary_layer: float = BOUNDARY_LAYER,
    **tde: Any,
) -> TDEController:
    """TDE with the super-twisting algorithm (:class:`SuperTwisting`), Levant's gains
    :math:`k_1 = 1.5\\sqrt C`, :math:`k_2 = 1.1\\,C` for the bound ``perturbation_rate`` C."""
    c = float(perturbation_rate) if isinstance(perturbation_rate, (int, float)) else -1.0
    if not c > 0.0 or c != c or c == float("inf"):
        raise InvalidParameterError("perturbation_rate", perturbation_rate, "a finite C > 0")
    aux = SuperTwisting(1.5 * c**0.5, 1.1 * c, boundary_layer)
    return make_tde(setup, auxiliary=aux, **tde)


def make_tde_ntsm(
    setup: Any,
    *,
    exponent: float = 5.0 / 3.0,
    switching_gain: float = SWITCHING_GAIN,
    reach: float = 1.0,
    boundary_layer: float = BOUNDARY_LAYER,
    matched_error: float = 0.05,
    **tde: Any,
) -> TDEController:
    """TDE with a nonsingular terminal sliding surface (:class:`TerminalSlidingMode`); the
    reaching term is ``reach``·K_P·s."""
    aux = TerminalSlidingMode(exponent, switching_gain, reach, boundary_layer, matched_error)
    return make_tde(setup, auxiliary=aux, **tde)


def make_tde_adaptive(
    setup: Any,
    *,
    adapt_rate: float = 1e-3,
    adapt_normalisation: float = 1e-2,
    adapt_dead_zone: float = 0.5,
    scale_min: float = 0.2,
    scale_max: float = 2.0,
    **tde: Any,
) -> TDEController:
    """TDE whose M̄ scale adapts online (:class:`GradientInertiaScale`)."""
    adapt = GradientInertiaScale(
        adapt_rate, adapt_normalisation, adapt_dead_zone, scale_min, scale_max
    )
    return make_tde(setup, adaptation=adapt, **tde)


def tde_noise(ctrl: TDEController, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The measurement noise the Python law draws over ``n`` steps, in its order (q, then v)."""
    if ctrl.noise_q == 0.0 and ctrl.noise_v == 0.0:
        return None, None
    rng = np.random.default_rng(ctrl.seed)
    nq_ = np.zeros((n, ctrl.nv)) if ctrl.noise_q > 0.0 else None
    nv_ = np.zeros((n, ctrl.nv)) if ctrl.noise_v > 0.0 else None
    for p in range(n):
        if nq_ is not None:
            nq_[p] = rng.normal(0.0, ctrl.noise_q, ctrl.nv)
        if nv_ is not None:
            nv_[p] = rng.normal(0.0, ctrl.noise_v, ctrl.nv)
    return nq_, nv_


def translate_tde(ctrl: TDEController, n_steps: int) -> dict:
    """The compiled core's numbers of a :class:`TDEController` (kind 0)."""
    src = ctrl.inertia_source
    acc = ctrl.acceleration
    provided = type(acc) is ProvidedAcceleration  # a sensing stage's estimator gives it
    if not (provided or type(acc) is DifferenceEstimator):
        return {"unsupported": f"the acceleration part {type(acc).__name__} runs only in Python"}
    spec: dict[str, Any] = {
        "kind": 0,
        "kp": ctrl.kp,
        "kd": ctrl.kd,
        "dt": ctrl.dt,
        "delay_steps": ctrl.L,
        "estimator": 0 if provided else ESTIMATORS.index(acc.kind),
        "alpha": float(acc.alpha),
        "provided_acceleration": provided,
    }
    if isinstance(src, Plant):
        spec["nominal"] = src
    elif isinstance(src, np.ndarray):
        spec["inertia"] = np.array(src, dtype=float)
    else:
        return {"unsupported": "a callable inertia runs only in Python"}
    spec["noise_q"], spec["noise_v"] = tde_noise(ctrl, n_steps)
    if ctrl.actuated is not None:
        spec["actuated"] = [int(i) for i in ctrl.actuated]
    aux, adapt = ctrl.auxiliary, ctrl.adaptation
    if type(aux) not in COMPILED_AUXILIARIES:  # a user's law, or a subclass that may change it
        return {"unsupported": f"the auxiliary law {type(aux).__name__} runs only in Python"}
    if aux.code != COMPILED_AUXILIARIES.index(type(aux)):
        raise InvalidParameterError("auxiliary.code", aux.code, "the core's number of its law")
    spec["aux"], spec["aux_params"] = aux.code, np.asarray(aux.params(), dtype=float)
    if adapt is not None:
        if type(adapt) is not GradientInertiaScale:
            return {"unsupported": f"the adaptation {type(adapt).__name__} runs only in Python"}
        spec["adapt"], spec["adapt_params"] = adapt.code, np.asarray(adapt.params(), dtype=float)
    return spec


#: The auxiliary laws the core runs, at the index of their ``code`` (``cpp/loop.cpp``).
COMPILED_AUXILIARIES = (
    PDAuxiliary,
    SlidingMode,
    AdaptiveSlidingMode,
    SuperTwisting,
    TerminalSlidingMode,
)


# ---------------------------------------------------------------- CTC-PD, PD


def make_ctc_pd(setup: Any, *, kp: float | None = None, kd: float | None = None) -> Any:
    """The paper's computed-torque PD on the setup's nominal plant (``kd`` is its K_v)."""
    kp_, kd_ = _gains(setup, "ctc_pd", kp, kd)
    inertia = setup.nominal_inertia
    return ComputedTorquePD(
        setup.robot.model,
        kp=kp_,
        kv=kd_,
        nominal=setup.nominal,
        inertia=None if isinstance(inertia, Plant) else inertia,
    )


def translate_ctc_pd(ctrl: ComputedTorquePD, n_steps: int) -> dict:
    """The compiled core's numbers of a :class:`ComputedTorquePD` (kind 1)."""
    spec: dict[str, Any] = {"kind": 1, "kp": ctrl.kp, "kd": ctrl.kv, "nominal": ctrl.nominal}
    if ctrl.inertia is not None:
        spec["inertia"] = np.array(ctrl.inertia, dtype=float)
    return spec


def make_pd(setup: Any, *, kp: float | None = None, kd: float | None = None) -> PDController:
    """Plain PD; its default gains are the setup's (torque per error: [N/m, N·m/rad])."""
    kp_, kd_ = _gains(setup, "pd", kp, kd)
    return PDController(setup.robot.model, kp=kp_, kd=kd_)


def translate_pd(ctrl: PDController, n_steps: int) -> dict:
    """The compiled core's numbers of a :class:`PDController` (kind 2)."""
    return {"kind": 2, "kp": ctrl.kp, "kd": ctrl.kd}


#: The parameters every law of the TDE family shares (the paper's TDE has these only).
TDE_PARAMS = (
    KP,
    KD,
    Param("delay_steps", 1, "", "delay L in control steps (gamma = L dt)", "int", low=1),
    Param("estimator", "velocity", "", f"acceleration estimate, one of {ESTIMATORS}", "str"),
    Param("noise_q", 0.0, "m, rad", "std of the noise on the tangent of q", low=0.0),
    Param("noise_v", 0.0, "m/s, rad/s", "std of the noise on v", low=0.0),
    Param("filter_time_constant", None, "s", "low-pass on the acceleration (0: none)", low=0),
    Param("seed", 0, "", "seed of the measurement noise", "int", low=0),
)
PHI = Param(
    "boundary_layer",
    BOUNDARY_LAYER,
    "m/s, rad/s",
    "boundary layer phi of sat(s/phi)",
    low=0.0,
    strict=True,
)
K_SW = Param("switching_gain", SWITCHING_GAIN, "m/s², rad/s²", "switching gain K", low=0.0)
_FAMILY = {"has_inertia": True, "family": "tde"}


def _tde_entry(name: str, label: str, factory: Any, doc: str, params: tuple = ()) -> None:
    registry.register(
        name=name,
        label=label,
        factory=factory,
        cls=TDEController,
        translator=translate_tde,
        doc=doc,
        params=(*TDE_PARAMS, *params),
        options=_FAMILY,
    )


_tde_entry(
    "tde",
    "TDE",
    make_tde,
    "time-delay estimation, paper eq. (16): tau = Mbar u - Mbar qdd~(t-L) + tau(t-L)",
)
registry.register(
    name="ctc_pd",
    label="CTC-PD",
    factory=make_ctc_pd,
    cls=ComputedTorquePD,
    translator=translate_ctc_pd,
    doc="computed torque with PD on the nominal model (kd is K_v)",
    params=(KP, KD),
    options={"has_inertia": True},
)
registry.register(
    name="pd",
    label="PD",
    factory=make_pd,
    cls=PDController,
    translator=translate_pd,
    doc="plain PD, tau = -Kp e - Kd de",
    params=(
        Param("kp", None, "N/m, N·m/rad", "stiffness (default: the scenario's)", low=0.0),
        Param("kd", None, "N·s/m, N·m·s/rad", "damping (default: the scenario's)", low=0.0),
    ),
)

_tde_entry(
    "tde_smc",
    "TDE-SMC",
    make_tde_smc,
    "TDE + sliding-mode switching K sat(s/phi) on s = de + Kd e + Kp int e",
    (K_SW, PHI),
)
_tde_entry(
    "tde_ntsm",
    "TDE-NTSM",
    make_tde_ntsm,
    "TDE + nonsingular terminal sliding surface s = e + sig(de)^gamma / beta",
    (
        Param("exponent", 5.0 / 3.0, "", "gamma in (1, 2)", low=1.0, strict=True),
        K_SW,
        Param("reach", 1.0, "", "reaching term reach*Kp*s (a multiple of Kp)", low=0.0),
        PHI,
        Param(
            "matched_error",
            0.05,
            "m, rad",
            "error e* where beta matches Kp/Kd",
            low=0.0,
            strict=True,
        ),
    ),
)
_tde_entry(
    "tde_asmc",
    "TDE-ASMC",
    make_tde_asmc,
    "TDE + sliding mode with an adaptive switching gain (Baek, Jin & Han 2016)",
    (
        Param("switching_gain", 0.5 * SWITCHING_GAIN, "m/s², rad/s²", "initial gain K(0)", low=0.0),
        PHI,
        Param(
            "vicinity",
            0.5 * BOUNDARY_LAYER,
            "m/s, rad/s",
            "vicinity eps of s = 0",
            low=0.0,
            strict=True,
        ),
        Param("rate_up", 50.0, "1/s", "gain growth alpha |s| outside eps [per m/s]", low=0.0),
        Param(
            "rate_down",
            0.5 * BOUNDARY_LAYER * SWITCHING_GAIN,
            "m²/s⁴",
            "gain decrease beta/|s| inside eps",
            low=0.0,
        ),
        Param("gain_min", 0.0, "m/s², rad/s²", "lower bound of K", low=0.0),
        Param(
            "gain_max",
            10.0 * SWITCHING_GAIN,
            "m/s², rad/s²",
            "upper bound of K",
            low=0.0,
            strict=True,
        ),
    ),
)
_tde_entry(
    "tde_sta",
    "TDE-STA",
    make_tde_sta,
    "TDE + super-twisting on s = de + Kd e + Kp int e (k1 = 1.5 sqrt C, k2 = 1.1 C)",
    (
        Param(
            "perturbation_rate",
            2.0,
            "m/s³, rad/s³",
            "bound C of the perturbation's rate",
            low=0.0,
            strict=True,
        ),
        PHI,
    ),
)
_tde_entry(
    "tde_adaptive",
    "TDE-adaptive",
    make_tde_adaptive,
    "TDE whose Mbar scale adapts online (normalised gradient, Ioannou & Sun 1996)",
    (
        Param("adapt_rate", 1e-3, "", "normalised-gradient step mu", low=0.0, strict=True),
        Param("adapt_normalisation", 1e-2, "m²/s⁴", "normalisation delta", low=0.0, strict=True),
        Param("adapt_dead_zone", 0.5, "m/s²", "dead zone d0 on the asked change", low=0.0),
        Param("scale_min", 0.2, "", "lower bound of the scale", low=0.0, strict=True),
        Param("scale_max", 2.0, "", "upper bound of the scale", low=0.0, strict=True),
    ),
)
#: ``names()``, ``get(name)``, ``register(...)``, ...: the registry's methods at module level
names, get, register, unregister, build, label = registry.api()


def translator_of(ctrl: Controller) -> Any:
    """The compiled translator of ``ctrl``'s exact class, or None."""
    entry = registry.for_class(type(ctrl))
    return None if entry is None else entry.translator


def params_from_text(items: Sequence[str], laws: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``LAW.NAME=VALUE`` settings (a command line's ``--param``) as ``{law: {name: value}}``,
    each checked by its law's declaration (:class:`~biofish_pin.registry.Param`).

    Args:
        items: the settings, e.g. ``["tde_smc.switching_gain=0.5"]``.
        laws: the laws of the run (a setting for another law is refused).

    Raises:
        InvalidParameterError: a malformed setting, a law not run, an undeclared parameter
            (naming the law's parameters), or a value the declaration refuses.
    """
    run = {registry.get(law).name for law in laws}
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, eq, text = item.partition("=")
        law, dot, name = key.strip().partition(".")
        if not (eq and dot and law and name):
            raise InvalidParameterError("--param", item, "LAW.NAME=VALUE, e.g. tde.kp=20")
        entry = registry.get(law)
        if entry.name not in run:
            raise InvalidParameterError("--param", item, f"a parameter of a law run: {sorted(run)}")
        value = entry.param(name.strip()).from_text(text.strip(), f"{entry.name}.")
        out.setdefault(entry.name, {})[name.strip()] = value
    return out


def check_law_params(
    params: dict[str, dict[str, Any]] | None, laws: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """``{law: {name: value}}`` checked by each law's declaration; a law not in ``laws`` is
    refused (None: no parameter)."""
    run = {registry.get(law).name for law in laws}
    out: dict[str, dict[str, Any]] = {}
    for law, values in (params or {}).items():
        entry = registry.get(law)
        if entry.name not in run:
            raise InvalidParameterError("params", law, f"a law of the run, one of {sorted(run)}")
        if not isinstance(values, dict):
            raise InvalidParameterError(f"params[{law!r}]", values, "a {name: value} table")
        out[entry.name] = entry.check_params(values)
    return out


def in_tde_family(name: str) -> bool:
    """True for a registered law of the TDE family (``options["family"] == "tde"``, or a
    :class:`TDEController` subclass): the laws Lemma 1 is about."""
    entry = get(name)
    cls = entry.cls
    return entry.options.get("family") == "tde" or (
        isinstance(cls, type) and issubclass(cls, TDEController)
    )


def has_inertia(ctrl: Controller) -> bool:
    """True for a law that reports a mass matrix M̄ (its Lemma-1 margin is logged); a law
    behind a sensing stage (``ctrl.law``) is the law's."""
    ctrl = getattr(ctrl, "law", ctrl)
    entry = registry.for_class(type(ctrl))
    return bool(entry is not None and entry.options.get("has_inertia"))


__all__ = [
    "BOUNDARY_LAYER",
    "COMPILED_AUXILIARIES",
    "SWITCHING_GAIN",
    "TDE_PARAMS",
    "build",
    "check_law_params",
    "get",
    "has_inertia",
    "in_tde_family",
    "label",
    "make_ctc_pd",
    "make_pd",
    "make_tde",
    "make_tde_adaptive",
    "make_tde_asmc",
    "make_tde_ntsm",
    "make_tde_smc",
    "make_tde_sta",
    "names",
    "params_from_text",
    "register",
    "registry",
    "translator_of",
    "unregister",
]
