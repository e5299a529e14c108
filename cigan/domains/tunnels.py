"""Tunnels (paper §6.1): two rooms that are NOT connected, each split by an obstacle so that left↔right travel
passes through a narrow tunnel against the dividing wall.

Geometry (ours; the paper fixes only the meridian at y = -0.1). Every wall is 0.02 thick: thin walls are what
make Euclidean distance misleading — points 0.02 apart lie in different rooms, and points on the two sides of a
divider are close but a long walk apart. (A 0.04 meridian let K-means plan 99.75% of the pairs in an experiment:
the density gap at a thick wall pulls cluster boundaries onto it.)

    meridian          x ∈ [-1, 1],       y ∈ [-0.11, -0.09]   (the rooms never connect)
    top roof          x ∈ [-0.2, 0.2],   y ∈ [-0.03, -0.01]   top tunnel: y ∈ (-0.09, -0.03), 0.06 wide, 0.4 long
    top divider       x ∈ [-0.01, 0.01], y ∈ [-0.01, 1]
    bottom floor      x ∈ [-0.2, 0.2],   y ∈ [-0.19, -0.17]   bottom tunnel: y ∈ (-0.17, -0.11)
    bottom divider    x ∈ [-0.01, 0.01], y ∈ [-1, -0.19]

The tunnels are narrow (0.06) on purpose: with 0.13-wide tunnels the dense band of the two tunnels is split by
K-means into two rows whose boundary falls exactly on the meridian, and K-means then keeps the rooms apart by
coincidence at large k (measured: 86% feasible at k = 256 on tunnels 0.13 wide; see the README).

Data: 1000 walks × 100 steps, steps N(0, 0.05²), pairs (o_t, o_{t+k}) with k ~ U{5..9}. Starts are biased toward
the chokes: 10% of the walks start inside the tunnels (1.2% of the free area), the rest uniformly. With half of
the walks starting there the tunnels became dense enough for K-means to give them rows of their own, aligned with
the meridian, and its dev score at k = 256 swung between 41% and 85% across seeds; with 10% it stayed at 28–57%.
"""

from cigan.domains.base import PlanarDomain, Wall


def tunnels() -> PlanarDomain:
    return PlanarDomain(
        name="tunnels",
        walls=[
            Wall("meridian", -1.0, 1.0, -0.11, -0.09),
            Wall("top roof", -0.2, 0.2, -0.03, -0.01),
            Wall("top divider", -0.01, 0.01, -0.01, 1.0),
            Wall("bottom floor", -0.2, 0.2, -0.19, -0.17),
            Wall("bottom divider", -0.01, 0.01, -1.0, -0.19),
        ],
        step_std=0.05,
        k_range=(5, 9),
        n_trajectories=1000,
        trajectory_length=100,
        start_regions=[Wall("top tunnel", -0.2, 0.2, -0.085, -0.035), Wall("bottom tunnel", -0.2, 0.2, -0.165, -0.115)],
        start_region_fraction=0.1,
        description="two unconnected rooms, each with a tunnel under a T-shaped thin obstacle",
    )
