r"""Geometric (Froude) scaling of the vehicle to another body length.

A fish of length :math:`L` is turned into a geometrically similar vehicle of
length :math:`kL` by giving every quantity the power of :math:`k` its units call
for, with time scaled as :math:`\sqrt{k}` (Froude similarity, the usual choice
for surface-independent hydrodynamics with gravity/buoyancy restoring):

=================================  ===========  ============================
quantity                           unit         factor
=================================  ===========  ============================
length, position                   [m]          :math:`k`
mass, added mass, volume·ρ         [kg]         :math:`k^3`
rotational inertia/added inertia   [kg·m²]      :math:`k^5`
coupling added mass                [kg·m]       :math:`k^4`
time, period                       [s]          :math:`k^{1/2}`
frequency, angular rate            [1/s]        :math:`k^{-1/2}`
linear speed                       [m/s]        :math:`k^{1/2}`
force                              [N]          :math:`k^3`
torque                             [N·m]        :math:`k^4`
linear damping (translation)       [N·s/m]      :math:`k^{5/2}`
linear damping (rotation)          [N·m·s]      :math:`k^{9/2}`
quadratic damping (translation)    [kg/m]       :math:`k^2`
quadratic damping (rotation)       [kg·m²]      :math:`k^5`
=================================  ===========  ============================

These are the only scaling rules in the package: the URDF loader and the
hydrodynamic parameter loader both use them.
"""

from __future__ import annotations

import math

from ._validation import check_positive

#: Length of the vehicle described by ``urdf/biofish.urdf`` [m].
REFERENCE_LENGTH = 0.5

#: Named vehicle sizes [m]: the 0.5 m fish and the paper-scale (REMUS-100-long) AUV.
VEHICLE_LENGTHS = {"fish": 0.5, "paper-scale": 1.6}

#: Power of the length ratio for each kind of quantity (see the module table).
POWERS = {
    "length": 1.0,
    "mass": 3.0,
    "inertia": 5.0,
    "coupling": 4.0,
    "time": 0.5,
    "frequency": -0.5,
    "speed": 0.5,
    "force": 3.0,
    "torque": 4.0,
    "linear_damping_translation": 2.5,
    "linear_damping_rotation": 4.5,
    "quadratic_damping_translation": 2.0,
    "quadratic_damping_rotation": 5.0,
}


def length_ratio(length: float | None) -> float:
    """Return :math:`k = L / L_0` for a vehicle of length ``length`` [m].

    ``None`` means the reference fish (``k = 1``).
    """
    if length is None:
        return 1.0
    return check_positive("length", length) / REFERENCE_LENGTH


def factor(kind: str, k: float) -> float:
    """Return the scaling factor of a quantity of ``kind`` for length ratio ``k``."""
    return math.pow(k, POWERS[kind])


def vehicle_length(vehicle: str) -> float:
    """Return the body length [m] of a named vehicle (``"fish"`` or ``"paper-scale"``)."""
    from .exceptions import InvalidParameterError

    if vehicle not in VEHICLE_LENGTHS:
        raise InvalidParameterError("vehicle", vehicle, f"one of {sorted(VEHICLE_LENGTHS)}")
    return VEHICLE_LENGTHS[vehicle]
