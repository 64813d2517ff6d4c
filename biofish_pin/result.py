"""The result of a closed-loop run: every logged array with time on axis 0.

:class:`SimulationResult` is what every backend returns (the Python reference loop, the
compiled core, a compiled session's segments); it lives below the simulator and the backends
so that each of them, the metrics and the Lemma-1/Theorem-1 evaluation import it without
importing one another.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .model import PAPER_ORDER, head_pose, is_euler_root

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class SimulationResult:
    """A closed-loop run; every array has time on axis 0.

    Attributes:
        t: control-step times [s], ``(N,)``.
        q: configurations, ``(N, nq)``.
        v: velocities, ``(N, nv)``.
        a: mean plant acceleration over each control step, ``(v[p+1]-v[p])/dt`` [m/s², rad/s²],
            ``(N, nv)``; the last row is zero (no step follows it).
        tau: torques actually applied by the actuator, mean over each control period,
            ``(N, nv)`` [N, N·m].
        tau_cmd: the controller's commands, ``(N, nv)`` [N, N·m].
        q_ref, v_ref, a_ref: the reference, ``(N, nq)``, ``(N, nv)``, ``(N, nv)``.
        error: tangent-space error ``q ⊖ q_ref``, ``(N, nv)``.
        error_rate: ``v - v_ref``, ``(N, nv)``.
        lemma1: Lemma-1 margin ``‖M⁻¹M̄ − I‖₂`` per step (NaN when not logged), ``(N,)``.
        info: run settings (integrator, steps, controller name, ...).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    tau_cmd: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    lemma1: np.ndarray
    info: dict = field(default_factory=dict)
    model: pin.Model | None = None

    def __len__(self) -> int:
        return len(self.t)

    def head_error(self) -> np.ndarray:
        """Head error in the paper's coordinates (x, y, z [m], φ, θ, ψ [rad]), ``(N, 6)``.

        Pose minus reference pose, with angles wrapped to (−π, π]; the same for both roots.
        """
        err = self.head_pose() - self.head_pose_ref()
        err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        return err

    def _poses(self, qs: np.ndarray) -> np.ndarray:
        if is_euler_root(self.model):
            return qs[:, PAPER_ORDER]
        return np.array([head_pose(self.model, q) for q in qs])

    def head_pose(self) -> np.ndarray:
        """Head pose in paper order, ``(N, 6)``."""
        return self._poses(self.q)

    def head_pose_ref(self) -> np.ndarray:
        """Reference head pose in paper order, ``(N, 6)``."""
        return self._poses(self.q_ref)

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by name."""
        names = (
            "t",
            "q",
            "v",
            "a",
            "tau",
            "tau_cmd",
            "q_ref",
            "v_ref",
            "a_ref",
            "error",
            "error_rate",
            "lemma1",
        )
        return {n: getattr(self, n) for n in names}

    def to_npz(self, path: str | Path, **extra: np.ndarray) -> Path:
        """Save every array (plus ``extra``) to a compressed ``.npz``."""
        path = Path(path)
        np.savez_compressed(path, **{**self.arrays(), **extra})  # type: ignore[arg-type]
        return path

    def to_dataframe(self) -> pd.DataFrame:
        """A :class:`pandas.DataFrame` indexed by time, one column per array component."""
        import pandas as pd

        cols = {}
        for name, arr in self.arrays().items():
            if name == "t":
                continue
            if arr.ndim == 1:
                cols[name] = arr
            else:
                for j in range(arr.shape[1]):
                    cols[f"{name}_{j}"] = arr[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
