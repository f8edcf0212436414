"""Task allocation by particle swarm over a real-coded vector (paper 3.2).

Modules: allocation.
"""

# The public face of planner.alloc: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.alloc.allocation import (
        MAX_TABLE_POINTS,
        STALL_FTOL,
        SwarmFitness,
        allocate,
        decode,
        encode,
        every_vehicle_busy,
        fitness,
        fitness_terms,
        greedy_sequences,
    )

__all__ = [
    "MAX_TABLE_POINTS",
    "STALL_FTOL",
    "SwarmFitness",
    "allocate",
    "decode",
    "encode",
    "every_vehicle_busy",
    "fitness",
    "fitness_terms",
    "greedy_sequences",
]

_LAZY = {
    "MAX_TABLE_POINTS": "planner.alloc.allocation",
    "STALL_FTOL": "planner.alloc.allocation",
    "SwarmFitness": "planner.alloc.allocation",
    "allocate": "planner.alloc.allocation",
    "decode": "planner.alloc.allocation",
    "encode": "planner.alloc.allocation",
    "every_vehicle_busy": "planner.alloc.allocation",
    "fitness": "planner.alloc.allocation",
    "fitness_terms": "planner.alloc.allocation",
    "greedy_sequences": "planner.alloc.allocation",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
