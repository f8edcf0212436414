"""The planner's exception tree. Every error names what is wrong; CLI prints ``str(err)``.

Every error pickles with its fields (``__reduce__``): the daemon's planning worker process sends
them back to the daemon, and an exception that cannot be rebuilt there would be reported as a
dead worker process instead of its reason.
"""

from __future__ import annotations

from typing import Any


class PlannerError(Exception):
    """Base of every error the planner raises for bad input or an impossible request."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild, (type(self), self.__dict__.copy(), self.args))


class MeshError(PlannerError):
    """A mesh file cannot be used. ``path`` names the file."""

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path


class SceneError(PlannerError):
    """The scene cannot be planned (no safe candidates, launch point inside a building...)."""


class PlanningError(PlannerError):
    """The search or allocation cannot produce a valid plan."""

    def __init__(self, reason: str, vehicle_id: str | None = None) -> None:
        super().__init__(reason if vehicle_id is None else f"vehicle {vehicle_id}: {reason}")
        self.vehicle_id = vehicle_id


class PlanFileError(PlannerError):
    """A plan file is missing, malformed or of the wrong schema. ``path`` names the file."""

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path


def _rebuild(cls: type[PlannerError], state: dict[str, Any], args: tuple[Any, ...]
             ) -> PlannerError:
    """Unpickle a PlannerError without calling its __init__ (whose arguments differ)."""
    err = cls.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err
