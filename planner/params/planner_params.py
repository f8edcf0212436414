"""``PlannerParams``: every model the planner uses, one of each (written into every plan file as
``params``).
"""

from __future__ import annotations

from planner.params.base import _Model
from planner.params.limits import BatteryParams, SafetyParams, SceneLimits, VehicleLimits
from planner.params.mission import AllocationParams
from planner.params.recon import ReconParams, RlmParams
from planner.params.search import SearchParams
from planner.params.viewpoints import CameraParams, SamplingParams

__all__ = ["PlannerParams"]


class PlannerParams(_Model):
    """Everything the planner uses. Written into every plan file (``params``)."""

    camera: CameraParams = CameraParams()
    recon: ReconParams = ReconParams()
    sampling: SamplingParams = SamplingParams()
    rlm: RlmParams = RlmParams()
    allocation: AllocationParams = AllocationParams()
    search: SearchParams = SearchParams()
    limits: VehicleLimits = VehicleLimits()
    safety: SafetyParams = SafetyParams()
    scene_limits: SceneLimits = SceneLimits()
    battery: BatteryParams = BatteryParams()
    seed: int = 0
