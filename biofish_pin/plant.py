r"""Plant dynamics of the vehicle in water: the function the simulator calls.

.. math::  \big(M(q) + M_f(q)\big)\,a = \tau - \mathrm{nle}(q, v) + Q_0(q, v, t)

:math:`M` and :math:`\mathrm{nle} = C(q, v)v + g(q)` come from Pinocchio
(CRBA, RNEA); :math:`M_f` (added mass, fin virtual mass) and :math:`Q_0` from
the force models (:mod:`biofish_pin.hydro.base`).  The augmented matrix has the
sparsity of :math:`M` (each :math:`J_k` is non-zero only on the ancestors of
link :math:`k`), so it is factorised in place with Pinocchio's sparse
:func:`pinocchio.cholesky.decompose` and solved with
:func:`pinocchio.cholesky.solve`.  Without force models the plant is
:func:`pinocchio.aba`.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ._validation import as_vector, check_finite
from .exceptions import InvalidParameterError
from .hydro.base import ForceModel, checked_force, checked_mass, is_builtin
from .hydro.context import FluidContext
from .hydro.current import Current
from .hydro.params import HydroParams


def _params_of(water: ForceModel) -> HydroParams | None:
    for m in water.models():
        p = getattr(m, "params", None)
        if isinstance(p, HydroParams):
            return p
    return None


class Plant:
    """Forward dynamics of a Pinocchio model under joint torques and force models.

    Args:
        robot: a :class:`pinocchio.RobotWrapper` or a :class:`pinocchio.Model`.
        water: force models (e.g. :func:`biofish_pin.hydro.default_water`), or
            None for the rigid body alone.
        params: hydrodynamic parameters giving the link centres; taken from the
            force models when omitted.
        current: water velocity field (still water when omitted).
        context: share the fluid kinematics cache of another plant with the same
            kinematics (e.g. the nominal model of the same fish); each state is
            then evaluated once for both.

    Attributes:
        model: the Pinocchio model.
        data: its workspace.
        water: the force models (or None).
        ctx: the fluid kinematics cache (or None without water).
    """

    def __init__(
        self,
        robot: pin.RobotWrapper | pin.Model,
        water: ForceModel | None = None,
        *,
        params: HydroParams | None = None,
        current: Current | None = None,
        context: FluidContext | None = None,
    ) -> None:
        self.model: pin.Model = robot.model if hasattr(robot, "model") else robot
        self.robot = robot
        self.data = self.model.createData()
        self.water: ForceModel | None = water
        self.ctx: FluidContext | None = None
        if water is not None:
            params = params or _params_of(water)
            if params is None:
                raise InvalidParameterError(
                    "params", None, "HydroParams (none of the force models carries them)"
                )
            if context is not None:
                if current is not None and current is not context.current:
                    raise InvalidParameterError(
                        "current", current, "None when sharing a context (it carries its own water)"
                    )
                if not context.compatible_with(self.model):
                    raise InvalidParameterError(
                        "context", context, "a context of the same kinematics"
                    )
                missing = set(water.frames) - set(context.frame_ids)
                if missing:
                    raise InvalidParameterError(
                        "context", sorted(missing), "frames tracked by the context"
                    )
                self.ctx = context
            else:
                centers = np.array([p.center for p in params.links])
                self.ctx = FluidContext(
                    self.model, centers, current, frames=water.frames, links=params.link_names
                )

    def clone(self) -> Plant:
        """A plant with this one's model and force models and a workspace of its own.

        Pinocchio's model/data split: the model, its hydrodynamic frames and every
        force model's coefficients are shared; the Pinocchio data and the fluid
        kinematics cache are new, so B workspaces of one model can be evaluated
        independently (the compiled core does the same in C++).
        """
        other = copy.copy(self)
        other.data = self.model.createData()
        other.ctx = None if self.ctx is None else self.ctx.clone()
        return other

    @property
    def fluid(self) -> FluidContext:
        """The fluid kinematics context (raises for a plant without water)."""
        if self.ctx is None:
            raise InvalidParameterError(
                "plant", "a plant without water", "a plant with force models"
            )
        return self.ctx

    @property
    def nq(self) -> int:
        """Configuration size."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Velocity size."""
        return self.model.nv

    def _assemble(self, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
        """Fill ``data.M`` with the augmented mass matrix; return ``nle - Q0``."""
        model, data = self.model, self.data
        pin.crba(model, data, q)
        bias = pin.nonLinearEffects(model, data, q, v).copy()
        water, ctx = self.water, self.ctx
        if water is not None and ctx is not None:
            ctx.update(q, v, t)
            f = water.force(ctx, t)
            bias -= f if is_builtin(water) else checked_force(water, f, model.nv)
            self._add_fluid_mass()
        return bias

    def _add_fluid_mass(self) -> None:
        """``data.M += M_f`` from the force models, at the context's current configuration."""
        if self.water is None or self.ctx is None:
            return
        mf = self.water.mass(self.ctx)
        if not is_builtin(self.water):
            mf = checked_mass(self.water, mf, self.model.nv)
        if mf is not None:
            self.data.M += mf

    def forward_dynamics(
        self, q: ArrayLike, v: ArrayLike, tau: ArrayLike, t: float = 0.0
    ) -> np.ndarray:
        """Generalized acceleration ``a`` [m/s², rad/s²] under ``tau`` [N, N·m] at time ``t`` [s].

        Raises:
            DimensionError, InvalidParameterError: ``q``, ``v`` or ``tau`` of the wrong
                shape or not finite, or ``t`` not finite.
        """
        model = self.model
        q = as_vector("q", q, model.nq)
        v = as_vector("v", v, model.nv)
        tau = as_vector("tau", tau, model.nv)
        return self.dynamics(q, v, tau, check_finite("t", t))

    def dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float = 0.0) -> np.ndarray:
        """:meth:`forward_dynamics` without the input checks: the simulator's hot path.

        The caller guarantees float arrays of the right shapes.
        """
        if self.water is None:
            return pin.aba(self.model, self.data, q, v, tau).copy()
        bias = self._assemble(q, v, t)
        pin.cholesky.decompose(self.model, self.data)
        return pin.cholesky.solve(self.model, self.data, tau - bias)

    def augmented_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Augmented mass matrix :math:`M(q) + M_f(q)`, shape ``(nv, nv)``."""
        model, data = self.model, self.data
        pin.crba(model, data, q)
        if self.ctx is not None:
            self.ctx.update_jacobians(q)
            self._add_fluid_mass()
        return data.M.copy()

    def bias(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> np.ndarray:
        """:math:`\\mathrm{nle}(q, v) - Q_0(q, v, t)`: so that :math:`(M+M_f)a + b = \\tau`."""
        return self._assemble(q, v, t)

    def inverse_dynamics(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, t: float = 0.0
    ) -> np.ndarray:
        """Torque ``tau`` [N, N·m] that produces acceleration ``a`` (exact inverse of the plant)."""
        bias = self._assemble(q, v, t)
        return self.data.M @ a + bias

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy of fish and entrained water :math:`\\tfrac12 v^T (M + M_f) v` [J].

        Exact for still water (no current).
        """
        return 0.5 * float(v @ self.augmented_mass_matrix(q) @ v)
