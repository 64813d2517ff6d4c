"""The fish: its names, its URDF and the loader of fish descriptions.

``urdf/biofish.urdf`` is a head link (the floating base) and two revolute tail joints about
the body's vertical axis; the frame ``trailing_edge`` sits at the caudal fin's trailing edge
(docs/architecture.md, docs/physics.md).  This module and :mod:`biofish_pin.tasks` are the
only ones that know these names; every other layer reads the vehicle it is given.
"""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin

from .. import scaling
from .._validation import check_positive
from ..exceptions import InvalidParameterError, ModelLoadError
from ..model import ROOTS, URDF_DIR, load_description, scaled_description_xml

#: The fish's URDF.
URDF_PATH = URDF_DIR / "biofish.urdf"

#: Names of the fish's hydrodynamic bodies (links) in kinematic order.
LINK_NAMES = ("head", "peduncle", "caudal")

#: Names of the fish's tail joints.
TAIL_JOINTS = ("tail_joint_1", "tail_joint_2")

#: Frame at the caudal fin's trailing edge.
TRAILING_EDGE = "trailing_edge"


def scaled_urdf_xml(length: float | None = None, urdf_path: str | Path | None = None) -> str:
    """Return the URDF text of the fish geometrically scaled to ``length`` [m].

    The fish's reference length is 0.5 m (:data:`biofish_pin.scaling.REFERENCE_LENGTH`);
    :func:`scaled_description_xml` scales any description by a length ratio.
    ``length=None`` returns the file unchanged.

    Raises:
        ModelLoadError: the file is missing or is not valid XML.
        InvalidParameterError: ``length`` is not a finite positive number.
    """
    path = Path(urdf_path) if urdf_path is not None else URDF_PATH
    k = scaling.length_ratio(length)
    return scaled_description_xml(path, None if length is None else k)


def load(
    root: str = "freeflyer",
    scale: float = 1.0,
    *,
    length: float | None = None,
    urdf_path: str | Path | None = None,
) -> pin.RobotWrapper:
    """Load the fish as a :class:`pinocchio.RobotWrapper` (model, collision, visual).

    Args:
        root: ``"freeflyer"`` (SE(3) head, nq = 9, nv = 8) or ``"euler"`` (paper
            coordinates x, y, z, ψ, θ, φ, nq = nv = 8).
        scale: factor on every mass and rotational inertia (not on lengths):
            ``scale=0.8`` is the paper's nominal model.
        length: body length of a geometrically scaled vehicle [m]
            (:func:`scaled_urdf_xml`); ``None`` keeps the 0.5 m fish.
        urdf_path: another fish URDF to load instead of ``urdf/biofish.urdf`` (with the
            fish's tail joints and trailing edge); its meshes are resolved relative to its
            directory. Any other vehicle: :func:`biofish_pin.vehicles.from_file`.

    Returns:
        The robot wrapper; ``robot.model.name`` is ``"biofish"``.

    Raises:
        InvalidParameterError: unknown ``root``, non-positive or non-finite ``scale``/``length``.
        ModelLoadError: missing or malformed URDF.
    """
    if root not in ROOTS:
        raise InvalidParameterError("root", root, f"one of {ROOTS}")
    scale = check_positive("scale", scale)
    path = Path(urdf_path) if urdf_path is not None else URDF_PATH
    k = None if length is None else scaling.length_ratio(length)
    robot = load_description(path, root, k=k, scale=scale)
    model = robot.model
    missing = [n for n in (*TAIL_JOINTS,) if not model.existJointName(n)]
    if missing or not model.existFrame(TRAILING_EDGE):
        raise ModelLoadError(
            path,
            f"not a biofish description (missing {missing or TRAILING_EDGE}); "
            "load other vehicles with biofish_pin.vehicles.from_file",
        )
    return robot
