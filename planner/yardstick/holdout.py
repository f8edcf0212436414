"""Held-out coverage: the reconstructability of a plan's photos on surface samples the planner
never saw (issue 13, "the yardstick").

The planner optimises h' (eq. 6) on its own samples (``SamplingParams``, 0.35 per m^2, seed
``sampling.seed``) and stops when 92 % of them reach h' >= 12; counting coverage on those samples
again measures its stopping rule. Here, for every method alike (ours, the baselines, any plan
file):

- **samples**: ``planner.scene.sampling.sample_surface`` with ``HoldoutParams.density_per_m2`` (1
per
  m^2, about 3x the planner's) and its own seed (``seed``, fixed, different from any planning
  seed: the planner's samples are not a subset); every other sampling rule at the documented
  defaults of ``SamplingParams``, NOT the plan's, so that the surface is the same for every
  method: all building faces area-weighted, faces hidden inside solid dropped, the ground within
  ``ground_margin_m`` (15 m) of a building kept, the ground farther away dropped;
- **h'**: the paper's heuristic (eq. 1-6) with the paper's constants (``ReconParams()``
  defaults: h_max 20, k3 0.24, ...; not the plan's), visibility by ray casting against the full
  mesh (planner.recon.visibility: distance <= d_max of the plan's camera, incidence < 85 deg, not
  occluded, inside the image), every capture of the plan committed at its recorded position,
  heading and gimbal pitch;
- **figures**: the fraction of samples with h' >= 8, 12 and 16 (``coverage_h8`` ...), mean h'
  (``mean_h_holdout``) and the number of samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from planner.params import CameraParams, ReconParams, SamplingParams


class HoldoutParams(BaseModel):
    """How held-out coverage is measured (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    density_per_m2: float = Field(1.0, ge=1.0, description="held-out samples per m^2")
    seed: int = Field(1_000_003, description="sampling seed of the held-out set (fixed)")
    thresholds: tuple[float, ...] = Field((8.0, 12.0, 16.0), description="h' levels reported")


def holdout_samples(scene: Any, hp: HoldoutParams | None = None) -> Any:
    """The held-out SurfaceSamples of a scene (deterministic: scene and ``hp`` only)."""
    from planner.scene.sampling import sample_surface

    hp = hp or HoldoutParams()
    return sample_surface(scene, SamplingParams(density_per_m2=hp.density_per_m2, seed=hp.seed))


def holdout_coverage(scene: Any, camera_params: CameraParams, captures: list[Any],
                     hp: HoldoutParams | None = None) -> dict[str, float]:
    """Held-out figures of captures (objects with pos_enu, yaw_rad, gimbal_pitch_rad) on a
    scene: ``coverage_h8`` / ``coverage_h12`` / ``coverage_h16`` (one per threshold, named by
    its value), ``mean_h_holdout``, ``n_holdout_samples``."""
    from planner.recon.camera import Camera
    from planner.recon.reconstructability import ReconState
    from planner.recon.visibility import Visibility

    hp = hp or HoldoutParams()
    samples = holdout_samples(scene, hp)
    camera = Camera(camera_params)
    recon = ReconState(samples, camera, Visibility(scene.mesh, samples, camera), ReconParams())
    for c in captures:
        recon.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    hq = recon.h_prime
    n = max(len(hq), 1)
    out: dict[str, float] = {f"coverage_h{t:g}": float(np.count_nonzero(hq >= t) / n)
                             for t in hp.thresholds}
    out["mean_h_holdout"] = float(hq.mean()) if len(hq) else 0.0
    out["n_holdout_samples"] = float(len(hq))
    return out


def plan_holdout(plan: Any, scene: Any, hp: HoldoutParams | None = None) -> dict[str, float]:
    """``holdout_coverage`` of every capture of a plan (camera from the plan's parameters)."""
    caps = [c for v in plan.vehicles for c in v.captures]
    return holdout_coverage(scene, plan.planner_params().camera, caps, hp)
