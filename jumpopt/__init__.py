"""jumpopt: maximum-height squat-jump optimisation with Hill-type and cross-bridge muscle models."""
from .config import Config, load_config
from .simulate import SimResult, Simulator, Status, simulate

__all__ = ["Config", "load_config", "simulate", "Simulator", "SimResult", "Status"]
__version__ = "0.1.0"
