r"""The compiled backend: the closed loop in C++ over Pinocchio's C++ (``cpp/``), with a batch axis.

The Python plug-ins, controllers and the reference loop (:mod:`biofish_pin.sim.backends.python`)
stay the readable reference; this package turns a :class:`~biofish_pin.sim.config.LoopConfig`
into numbers for the extension module ``biofish_pin._core`` and its results back into a
:class:`~biofish_pin.result.SimulationResult`:

* :mod:`~biofish_pin.sim.backends.compiled.translate`: plants, force models, currents, actuators and
  controllers as numbers (through the registries' translators);
* :mod:`~biofish_pin.sim.backends.compiled.runs`: single runs: the whole loop in C++; guidance every
  ``guidance_period`` over compiled segments; a controller with no compiled form (a user's
  own) in Python over the compiled plant, actuator, sub-steps, log and divergence guard;
* :mod:`~biofish_pin.sim.backends.compiled.batch`: :func:`simulate_batch`, B loops of one true plant that
  differ in initial state, controller, disturbance scale and current, over a thread pool;
* :mod:`~biofish_pin.sim.backends.compiled.session`: :class:`Session`, :func:`advance_batch`, loops
  advanced segment by segment; :func:`advance_into` and :class:`SegmentLog`, the same into
  reused arrays with no result built (the Gymnasium environments' step).

What has a compiled form: every force model and controller whose registry entry has a
translator (:mod:`biofish_pin.hydro.registry`, :mod:`biofish_pin.control.registry`: the built-ins),
uniform and sinusoidal currents, models of up to 31 DOF of Pinocchio's revolute, prismatic,
unbounded, unaligned, spherical, planar, translation, free-flyer and composite joints, both
integrators, plant sub-steps and the :class:`~biofish_pin.actuator.Actuator`.  A force model
or a controller without one (a user's own, a subclass of a built-in) runs in Python inside
the compiled loop: the force model once per plant evaluation, the controller once per control
period.  What cannot run compiled at all (a ``TimeVaryingCurrent``, another joint type or a
larger model, an ``Actuator`` subclass) runs on the Python backend, and asking for ``backend="compiled"`` with
it raises :class:`~biofish_pin.exceptions.BackendError` naming it.
"""

from __future__ import annotations

from ._ext import BACKENDS, available, check_backend
from .batch import BatchMember, ReducedBatch, simulate_batch
from .runs import check_supported, run, unsupported
from .session import SegmentLog, Session, advance_batch, advance_each, advance_into
from .translate import (
    BROKEN_CONTROL_TERMS,
    BROKEN_TERMS,
    actuator_spec,
    compiled_plant,
    controller_spec,
    has_compiled_controller,
    plant_spec,
)

__all__ = [
    "BACKENDS",
    "BROKEN_CONTROL_TERMS",
    "BROKEN_TERMS",
    "BatchMember",
    "ReducedBatch",
    "SegmentLog",
    "Session",
    "actuator_spec",
    "advance_batch",
    "advance_each",
    "advance_into",
    "available",
    "check_backend",
    "check_supported",
    "compiled_plant",
    "controller_spec",
    "has_compiled_controller",
    "plant_spec",
    "run",
    "simulate_batch",
    "unsupported",
]
