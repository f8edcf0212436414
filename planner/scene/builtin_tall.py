"""Built-in tall and slender scenes (issue 13, part 3): ``tower`` and ``statue``.

Both stand alone on open ground (the ground grid of planner.scene.builtin), with the launch strip
to the
south, so that what is tested is the height, not the clutter:

- ``tower``  a clock tower on a 120 x 120 m ground: an 18 x 18 m shaft to 60 m, a set-back
  15 x 15 m belfry stage to 76 m with four clock faces (0.4 m deep boxes, one per side), a
  pyramid roof to 86 m and a slender spire (a 0.8 m wide square prism) to 96 m;
- ``statue`` a slender figure on a 100 x 60 m ground, 8 x 5 x 20 m overall: a 5 x 5 x 3 m
  plinth, two legs, a torso, a head, one arm held out sideways and one raised with a torch
  (the tip at 20 m).

Every part is a closed prism (``planner.scene.parts.prism``) or a pyramid (a closed convex
hull); parts that touch overlap by ``ROOF_EMBED_M`` so no faces are coplanar.
"""

from __future__ import annotations

import numpy as np
import trimesh

from planner.scene.parts import ROOF_EMBED_M, oriented, prism, rect


def _pyramid(cx: float, cy: float, half_m: float, z0: float, z1: float) -> trimesh.Trimesh:
    base = [(cx + sx * half_m, cy + sy * half_m, z0) for sx in (-1, 1) for sy in (-1, 1)]
    hull = trimesh.convex.convex_hull(np.array([*base, (cx, cy, z1)]))
    return oriented(hull)


def tower(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """The clock tower (module docstring); ``rng`` unused (the tower is fixed), kept for the
    builder signature."""
    del rng
    e = ROOF_EMBED_M
    parts = [
        prism(rect(0.0, 0.0, 18.0, 18.0), 0.0, 60.0),  # shaft
        prism(rect(0.0, 0.0, 15.0, 15.0), 60.0 - e, 76.0),  # belfry stage
    ]
    for dx, dy, w, d in ((0.0, 7.5, 6.0, 0.8), (0.0, -7.5, 6.0, 0.8), (7.5, 0.0, 0.8, 6.0),
                         (-7.5, 0.0, 0.8, 6.0)):  # clock faces (0.4 m proud of the walls)
        parts.append(prism(rect(dx, dy, w, d), 66.0, 72.0))
    parts.append(_pyramid(0.0, 0.0, 8.0, 76.0 - e, 86.0))  # roof
    parts.append(prism(rect(0.0, 0.0, 0.8, 0.8), 84.0, 96.0))  # spire
    return parts


def statue(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """The figure (module docstring); ``rng`` unused (fixed shape)."""
    del rng
    e = ROOF_EMBED_M
    return [
        prism(rect(0.0, 0.0, 5.0, 5.0), 0.0, 3.0),  # plinth
        prism(rect(-0.8, 0.0, 1.1, 1.2), 3.0 - e, 10.0),  # legs
        prism(rect(0.8, 0.0, 1.1, 1.2), 3.0 - e, 10.0),
        prism(rect(0.0, 0.0, 3.2, 1.8), 10.0 - e, 15.5),  # torso
        prism(rect(0.0, 0.0, 1.0, 1.0), 15.5 - e, 16.2),  # neck
        prism(rect(0.0, 0.0, 1.6, 1.8), 16.2 - e, 18.0),  # head
        prism(rect(-2.8, 0.0, 2.8, 0.8), 14.2, 15.0),  # outstretched arm (west)
        prism(rect(-4.3, 0.0, 0.6, 0.9), 14.0, 15.2),  # hand (to x = -4.6)
        prism(rect(1.9, 0.0, 0.8, 0.8), 14.5, 19.0),  # raised arm (east)
        prism(rect(2.6, 0.0, 0.9, 0.9), 18.5, 20.0),  # torch
        prism(rect(0.0, 2.0, 4.0, 0.6), 3.0 - e, 4.2),  # a plaque block on the plinth (north)
    ]
