"""Controllers: TDE (paper eq. 16), computed-torque PD, plain PD; Lemma 1 / Theorem 1."""

from __future__ import annotations

from .base import Controller
from .ctc import ComputedTorquePD, PDController
from .lemma import Theorem1Report, closed_loop_matrix, lemma1_margin, theorem1_report
from .tde import TDEController

__all__ = [
    "ComputedTorquePD",
    "Controller",
    "PDController",
    "TDEController",
    "Theorem1Report",
    "closed_loop_matrix",
    "lemma1_margin",
    "theorem1_report",
]
