"""A torpedo AUV's depth, heading and speed autopilot: the paper's time-delay law on the three
directions its fins and propeller serve (:mod:`.scenario`)."""

from .scenario import AUTOPILOT_LAWS, AutopilotScenario, AutopilotSetup, build, run

__all__ = ["AUTOPILOT_LAWS", "AutopilotScenario", "AutopilotSetup", "build", "run"]
