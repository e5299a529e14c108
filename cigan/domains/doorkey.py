"""Door-key and rescaled door-key (paper §6.1): two rooms joined by a door that opens only with the key, which
is picked up in a disc in the top-right corner of the upper room. Observations are (x, y, key).

Geometry (ours; the paper gives only the layout):

    wall (left part)   x ∈ [-1, -0.7],  y ∈ [-0.01, 0.01]
    door               x ∈ [-0.7, -0.4], y ∈ [-0.01, 0.01]   a wall unless the key is held; 0.3 wide
    wall (right part)  x ∈ [-0.4, 1],   y ∈ [-0.01, 0.01]
    key region         disc centre (0.7, 0.7), radius 0.2

The door sits far from the key (> 1.1 apart), so a single step cannot both pick up the key and pass the door.
key ∈ {0, 1} for door-key and {0, ε} with ε = 0.1 for rescaled door-key, where the key hardly moves Euclidean
distance. Data: 1000 walks × 50 steps without the key, starting uniformly (half of them in the upper room), steps N(0, 0.3²) (one walk must be
able to reach the key and then the door), pairs with k ~ U{1..4}. A walk that starts in the lower room never
leaves it: those states can never reach the upper room or the key, which the oracle scores as "no plan".
"""

from cigan.domains.base import KeyRegion, PlanarDomain, Wall


def door_key(key_scale: float = 1.0) -> PlanarDomain:
    return PlanarDomain(
        name="door-key" if key_scale == 1.0 else "rescaled-door-key",
        walls=[Wall("wall (left part)", -1.0, -0.7, -0.01, 0.01), Wall("wall (right part)", -0.4, 1.0, -0.01, 0.01)],
        door=Wall("door", -0.7, -0.4, -0.01, 0.01),
        key=KeyRegion(0.7, 0.7, 0.2),
        key_scale=key_scale,
        step_std=0.3,
        k_range=(1, 4),
        # Half of the walks start in the upper room, the rest uniformly: 75% start where the key can be had.
        start_regions=[Wall("upper room", -1.0, 1.0, 0.01, 1.0)],
        start_region_fraction=0.5,
        n_trajectories=1000,
        trajectory_length=50,
        description="two rooms joined by a door that opens only with the key" +
                    ("" if key_scale == 1.0 else f"; key flag rescaled to {key_scale:g}"),
    )
