"""Clustering baselines of the paper (§6.1), each an `Abstraction`."""

from cigan.baselines.kmeans import KMeansAbstraction
from cigan.baselines.spectral import SpectralAbstraction
from cigan.baselines.temporal_kmeans import TemporalKMeansAbstraction

__all__ = ["KMeansAbstraction", "SpectralAbstraction", "TemporalKMeansAbstraction"]
