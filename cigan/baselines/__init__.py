"""Baselines, each an `Abstraction`: the clustering baselines of the paper (§6.1) and the replay graph, which
learns nothing."""

from cigan.baselines.kmeans import KMeansAbstraction
from cigan.baselines.replay_graph import ReplayGraph
from cigan.baselines.spectral import SpectralAbstraction
from cigan.baselines.temporal_kmeans import TemporalKMeansAbstraction

__all__ = ["KMeansAbstraction", "ReplayGraph", "SpectralAbstraction", "TemporalKMeansAbstraction"]
