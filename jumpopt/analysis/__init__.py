"""Analysis: reading runs back (`load_run`) and figures (matplotlib is imported inside the functions)."""
from .runs import Run, load_run

__all__ = ["Run", "load_run"]
