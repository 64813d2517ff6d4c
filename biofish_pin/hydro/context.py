r"""Per-evaluation kinematic cache shared by all force models.

One :class:`FluidContext` belongs to one :class:`~biofish_pin.plant.Plant`.
``update(q, v, t)`` runs Pinocchio's kinematics once and stores, for each
hydrodynamic link :math:`k` (its centre frame :math:`c_k`, see
:mod:`biofish_pin.hydro.params`) and for each tracked frame (the trailing
edge):

* ``J[k]`` — the LOCAL Jacobian of the centre frame, shape ``(6, nv)``;
* ``vel[k]`` — its twist in its own axes (linear [m/s], angular [rad/s]);
* ``bias[k]`` — its spatial acceleration at zero joint acceleration,
  :math:`\dot J v` [m/s², rad/s²], so the acceleration is ``J[k] @ a + bias[k]``;
* ``R[k]`` — its orientation in the world;
* ``vr[k]`` — the twist relative to the water, :math:`\nu_r = \nu - [R^T u_c; 0]`;
* ``dnu_c[k]`` — the body-frame derivative of the current,
  :math:`\dot\nu_c = -\omega\times R^T u_c + R^T\dot u_c` (linear part).

Velocities and accelerations are Pinocchio's LOCAL *spatial* quantities, which
are exactly Fossen's body-fixed :math:`\nu` and :math:`\dot\nu`.
Wrenches on the vehicle expressed in a centre frame map to generalized forces
with :meth:`FluidContext.generalized`, and to Pinocchio ``fext`` (one
:class:`pinocchio.Force` per joint, in the joint frame) with
:meth:`FluidContext.fext`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..exceptions import DimensionError, InvalidParameterError
from ..model import link_frame_id, link_joint_ids
from .current import Current, UniformCurrent


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product without NumPy's dispatch overhead."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


class FluidContext:
    """Kinematics of the hydrodynamic links at one ``(q, v, t)``.

    The context works on its own copy of the model, to which it adds one
    operational frame per link at the link's centre of buoyancy (named
    ``"<link>_hydro"``), so Pinocchio computes every centre-frame Jacobian,
    velocity and acceleration directly; the caller's model is not modified.

    Args:
        model: the vehicle's model (any floating-base tree, either root, any size).
        centers: centre of buoyancy of each link in its link frame [m],
            shape ``(n_links, 3)``, in ``links`` order.
        current: the water's velocity field; still water when omitted.
        frames: names of extra frames to track (e.g. a vehicle's trailing edge).
        links: the names of the wetted links (the description's own), one per row of
            ``centers`` (:attr:`~biofish_pin.hydro.HydroParams.link_names`).
    """

    def __init__(
        self,
        model: pin.Model,
        centers: np.ndarray,
        current: Current | None = None,
        frames: tuple[str, ...] = (),
        *,
        links: Sequence[str],
    ) -> None:
        self.model = model.copy()
        model = self.model
        self.current = current if current is not None else UniformCurrent()
        self.links = tuple(links)
        self.n_links = len(self.links)
        centers = np.asarray(centers, dtype=float)
        if centers.shape != (self.n_links, 3):
            raise DimensionError("centers", centers.shape, (self.n_links, 3))
        self.joint_ids = link_joint_ids(model, self.links)
        self._jMc = []
        self.center_ids = []
        for k, name in enumerate(self.links):
            body = model.frames[link_frame_id(model, name)]
            jMc = body.placement * pin.SE3(np.eye(3), centers[k])
            self._jMc.append(jMc)
            frame = pin.Frame(f"{name}_hydro", body.parentJoint, jMc, pin.OP_FRAME)
            self.center_ids.append(model.addFrame(frame, False))
        self.frame_ids = {}
        for name in frames:
            if not model.existFrame(name):
                raise InvalidParameterError("frame", name, "a frame of the model")
            self.frame_ids[name] = model.getFrameId(name)
        self._allocate()

    def _allocate(self) -> None:
        """The per-evaluation workspace: Pinocchio data and every cached array."""
        model = self.model
        self.data = model.createData()
        nv = model.nv
        self.J = np.zeros((self.n_links, 6, nv))
        self.J_flat = self.J.reshape(6 * self.n_links, nv)
        self.vel = np.zeros((self.n_links, 6))
        self.bias = np.zeros((self.n_links, 6))
        self.R = np.zeros((self.n_links, 3, 3))
        self.vr = self.vel
        self.dnu_c = np.zeros((self.n_links, 6))
        self.still = True
        self.frame_J: dict[str, np.ndarray] = {}
        self.frame_vel: dict[str, np.ndarray] = {}
        self.frame_bias: dict[str, np.ndarray] = {}
        self.frame_R: dict[str, np.ndarray] = {}
        self.frame_vr: dict[str, np.ndarray] = {}
        self.frame_dnu_c: dict[str, np.ndarray] = {}
        self._zero_a = np.zeros(nv)
        self._zero6 = np.zeros(6)
        self.q: np.ndarray = np.zeros(model.nq)
        self.v: np.ndarray = np.zeros(nv)
        self.t = 0.0
        self._key_full: tuple[bytes, bytes, float] | None = None  # (q, v, t) of the last update
        self._key_q: bytes | None = None  # q of the last Jacobian update

    def clone(self) -> FluidContext:
        """A context sharing this one's model (with its frames) and current, with its own
        workspace: Pinocchio's model/data split, so several workspaces share one model."""
        other = copy.copy(self)
        other._allocate()
        return other

    def compatible_with(self, model: pin.Model) -> bool:
        """True when ``model`` has this context's kinematics (same joints and placements)."""
        if model.njoints != self.model.njoints or model.nq != self.model.nq:
            return False
        return all(
            model.jointPlacements[i].isApprox(self.model.jointPlacements[i], 1e-12)
            and model.joints[i].shortname() == self.model.joints[i].shortname()
            for i in range(1, model.njoints)
        )

    def _relative(
        self, R: np.ndarray, vel: np.ndarray, uw: np.ndarray, duw: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        ub = R.T @ uw
        vr = vel.copy()
        vr[:3] -= ub
        dnu = np.zeros(6)
        dnu[:3] = R.T @ duw - _cross(vel[3:], ub)
        return vr, dnu

    def _placements_and_jacobians(self) -> None:
        """Frame placements, rotations and LOCAL Jacobians from the joint placements in ``data``."""
        model, data, LOCAL = self.model, self.data, pin.LOCAL
        for k, fid in enumerate(self.center_ids):
            self.R[k] = pin.updateFramePlacement(model, data, fid).rotation
            self.J[k] = pin.getFrameJacobian(model, data, fid, LOCAL)
        for name, fid in self.frame_ids.items():
            self.frame_R[name] = pin.updateFramePlacement(model, data, fid).rotation
            self.frame_J[name] = pin.getFrameJacobian(model, data, fid, LOCAL)

    def update_jacobians(self, q: np.ndarray) -> None:
        """Recompute only the placements and Jacobians at ``q`` (enough for ``mass``)."""
        key = q.tobytes()
        if key == self._key_q:
            return  # Jacobians already at this configuration
        self._key_q, self._key_full = key, None
        self.q = q
        pin.computeJointJacobians(self.model, self.data, q)
        self._placements_and_jacobians()

    def update(self, q: np.ndarray, v: np.ndarray, t: float) -> None:
        """Recompute every cached quantity at ``(q [nq], v [nv], t [s])``.

        A call with the same values as the previous one returns at once, so plants
        sharing this context (the true and the nominal fish, which have the same
        kinematics) compute it once per state; the Jacobians of an earlier
        :meth:`update_jacobians` at the same ``q`` are reused.
        """
        qkey = q.tobytes()
        key = (qkey, v.tobytes(), float(t))
        if key == self._key_full:
            return
        model, data = self.model, self.data
        self.q, self.v, self.t = q, v, t
        pin.forwardKinematics(model, data, q, v, self._zero_a)
        if qkey != self._key_q:
            pin.computeJointJacobians(model, data)
            self._placements_and_jacobians()
        self._key_full, self._key_q = key, qkey
        LOCAL = pin.LOCAL
        still = self.current.is_still(t)
        self.still = still
        for k, fid in enumerate(self.center_ids):
            self.bias[k] = pin.getFrameAcceleration(model, data, fid, LOCAL).vector
        self.vel[:] = (self.J_flat @ v).reshape(self.n_links, 6)
        if still:
            self.vr = self.vel
            self.dnu_c[:] = 0.0
        else:
            uw, duw = self.current.velocity(t), self.current.acceleration(t)
            self.vr = self.vel.copy()
            for k in range(self.n_links):
                self.vr[k], self.dnu_c[k] = self._relative(self.R[k], self.vel[k], uw, duw)
        for name, fid in self.frame_ids.items():
            vel = self.frame_J[name] @ v
            self.frame_vel[name] = vel
            self.frame_bias[name] = pin.getFrameAcceleration(model, data, fid, LOCAL).vector
            if still:
                self.frame_vr[name], self.frame_dnu_c[name] = vel, self._zero6
            else:
                uw, duw = self.current.velocity(t), self.current.acceleration(t)
                self.frame_vr[name], self.frame_dnu_c[name] = self._relative(
                    self.frame_R[name], vel, uw, duw
                )

    def generalized(self, wrenches: np.ndarray) -> np.ndarray:
        """Generalized force [N, N·m] of per-link wrenches, shape ``(n_links, 6)``.

        Each wrench acts on the vehicle and is expressed in its link's centre frame
        (force [N] at the centre, moment [N·m]); the result is
        :math:`\\sum_k J_k^T f_k`, shape ``(nv,)``.
        """
        return self.J_flat.T @ wrenches.reshape(-1)

    def fext(self, wrenches: np.ndarray) -> list[pin.Force]:
        """Pinocchio ``fext``: the same wrenches as one :class:`pinocchio.Force` per joint.

        Each force is expressed in its *joint* frame, as :func:`pinocchio.aba`
        and :func:`pinocchio.rnea` expect.
        """
        out = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for k, jid in enumerate(self.joint_ids):
            out[jid] += self._jMc[k].act(pin.Force(wrenches[k]))
        return out
