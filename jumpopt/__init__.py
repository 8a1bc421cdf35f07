"""jumpopt: maximum-height squat-jump optimisation with Hill-type and cross-bridge muscle models."""
from .config import Config, load_config
from .simulate import SimResult, Simulator, Status, simulate
from .runner import optimize
from .analysis import load_run

__all__ = ["Config", "load_config", "simulate", "Simulator", "SimResult", "Status", "optimize", "load_run"]
__version__ = "0.1.0"
