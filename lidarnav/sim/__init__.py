"""Simulation: the fixed-rate Simulator, VecSim (many environments at once) and Gymnasium envs."""

from lidarnav.sim.simulator import Event, Simulator, StepResult
from lidarnav.sim.task import NavTaskConfig

__all__ = ["Event", "NavTaskConfig", "Simulator", "StepResult"]
