"""The run layer: evaluator, executors, run directory and `optimize` (the GA glue).

The optimiser knows nothing of muscles, the evaluator nothing of bits; this package owns every
file a run writes (atomically, see `rundir`).
"""
from .evaluator import RESULT_FIELDS, TIMING_FIELDS, Evaluator
from .executors import DaskPool, ExecutorError, Pool, ProcessPool, SerialExecutor, SerialPool, make_pool
from .optimize import RunInterrupted, make_ga, optimize
from .rundir import EVALUATION_COLUMNS, GENERATION_COLUMNS, GENERATION_TIMING_COLUMNS, TIMING_COLUMNS, RunDir, run_path

__all__ = ["Evaluator", "RESULT_FIELDS", "TIMING_FIELDS", "Pool", "SerialPool", "ProcessPool", "DaskPool",
           "SerialExecutor", "ExecutorError", "make_pool", "optimize", "make_ga", "RunInterrupted", "RunDir",
           "run_path", "EVALUATION_COLUMNS", "TIMING_COLUMNS", "GENERATION_COLUMNS", "GENERATION_TIMING_COLUMNS"]
