"""Planar paths, line-of-sight guidance (:mod:`.planar`) and the registry of named paths
(:mod:`.registry`, ``bf.paths``; entry-point group ``biofish_pin.paths``)."""

from .planar import Circle, Lemniscate, LOSGuidance, Path, PathPoint, StraightLine, wrap

__all__ = ["Circle", "LOSGuidance", "Lemniscate", "Path", "PathPoint", "StraightLine", "wrap"]
