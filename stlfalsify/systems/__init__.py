"""Systems under test: the System protocol, builders, the benchmark registry and entries.

Importing this package registers the built-in benchmark entries.
"""

# importing the benchmark modules registers their entries
from stlfalsify.systems import acc, afc, apv, cstr, demo, lka, lr, sc, wt, wtk  # noqa: F401
from stlfalsify.systems.base import System
from stlfalsify.systems.builders import black_box, ode_system, step_system
from stlfalsify.systems.registry import Benchmark, list_benchmarks, make, register

__all__ = [
    "Benchmark",
    "System",
    "black_box",
    "list_benchmarks",
    "make",
    "ode_system",
    "register",
    "step_system",
]
