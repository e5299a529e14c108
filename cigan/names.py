"""Names shared by the library, the CLI and the explorer: the choices of each option as a `Literal` type and as
a tuple, and the methods with their labels. It imports nothing heavy (no torch, no scikit-learn), so the explorer
can list choices before any model is loaded; every other module takes its lists from here.

Adding a method is one `METHODS` entry here (label, family, whether a fit can be cached) and one `MethodSpec` in
`cigan.evaluation.methods` (how it is made and tuned).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

__all__ = [
    "Latent", "Variant", "Network", "ImageGenerator", "ImageOutput", "GUpsample", "DNorm", "GanLoss", "ObsScaling",
    "CriticField", "Protocol", "Graph", "Decoder",
    "ClusterDecoder", "Method", "MethodFamily", "MethodInfo", "LATENTS", "VARIANTS", "NETWORKS", "IMAGE_GENERATORS",
    "IMAGE_OUTPUTS", "G_UPSAMPLES", "D_NORMS", "GAN_LOSSES", "NET_RESOLUTIONS", "OBS_SCALINGS", "CRITIC_FIELDS",
    "PROTOCOLS", "GRAPHS", "DECODERS", "CLUSTER_DECODERS", "DATA_GRAPHS", "DATA_DECODERS", "SAMPLING_DECODERS",
    "CLUSTER_DECODER_BY_PROTOCOL", "LOSS_NAMES", "METHODS", "BASELINES", "GENERATIVE", "DATA_REFERENCES",
    "REFERENCES", "CACHEABLE", "ASSETS_DIR",
]

# ---------------------------------------------------------------------- training (cigan.model.config.TrainConfig)
Latent = Literal["binary", "onehot", "continuous"]
Variant = Literal["causal", "infogan", "gan"]
Network = Literal["mlp", "dcgan"]
ImageGenerator = Literal["frame", "two-channel"]
ImageOutput = Literal["tanh", "clamped"]
GUpsample = Literal["transposed", "resize"]
DNorm = Literal["batch", "spectral"]
GanLoss = Literal["bce", "hinge"]
ObsScaling = Literal["range", "std", "none"]
CriticField = Literal["fourier", "grid"]

LATENTS: tuple[str, ...] = get_args(Latent)
VARIANTS: tuple[str, ...] = get_args(Variant)
NETWORKS: tuple[str, ...] = get_args(Network)
IMAGE_GENERATORS: tuple[str, ...] = get_args(ImageGenerator)
IMAGE_OUTPUTS: tuple[str, ...] = get_args(ImageOutput)
G_UPSAMPLES: tuple[str, ...] = get_args(GUpsample)
D_NORMS: tuple[str, ...] = get_args(DNorm)
GAN_LOSSES: tuple[str, ...] = get_args(GanLoss)
NET_RESOLUTIONS: tuple[int, ...] = (32, 64)
"""The resolutions the DCGAN networks may draw and judge at (TrainConfig.net_resolution); frames are 64×64."""
OBS_SCALINGS: tuple[str, ...] = get_args(ObsScaling)
CRITIC_FIELDS: tuple[str, ...] = get_args(CriticField)

LOSS_NAMES = ("loss_d", "loss_gan", "loss_mi", "loss_sc", "loss_real_mi", "loss_cont", "loss_cover")
"""The trainer's losses in the order `cigan.model.step` stacks them (D's first, then the G + Q + T step's terms)."""

# ---------------------------------------------------------------------- planning
Protocol = Literal["imagined", "data"]
"""The planning protocols (`cigan.protocols`)."""
Graph = Literal["data", "model", "hallucinated"]
"""Causal InfoGAN's planning graphs (`cigan.causal_infogan`)."""
Decoder = Literal["edges", "routes", "generator", "sequential"]
"""Causal InfoGAN's decoders."""
ClusterDecoder = Literal["centroids", "routes"]
"""The clustering baselines' decoders (`cigan.baselines.base`)."""

PROTOCOLS: tuple[str, ...] = get_args(Protocol)
GRAPHS: tuple[str, ...] = get_args(Graph)
DECODERS: tuple[str, ...] = get_args(Decoder)
CLUSTER_DECODERS: tuple[str, ...] = get_args(ClusterDecoder)
DATA_GRAPHS: tuple[str, ...] = ("data",)
DATA_DECODERS: tuple[str, ...] = ("routes", "edges")
"""The graph and decoders that read the training data, refused by the imagined protocol."""
SAMPLING_DECODERS: tuple[str, ...] = ("generator", "sequential")
"""Decoders that sample noise z and keep the best of K by the discriminator's score."""
CLUSTER_DECODER_BY_PROTOCOL: dict[str, str] = {"imagined": "centroids", "data": "routes"}
"""The clustering baselines' decoder under each protocol: centroid plans in the imagined protocol (their graph is
counted from the data at fit time), routes through the training observations in the data protocol."""

# ---------------------------------------------------------------------- methods
Method = Literal["cigan", "cigan-paper", "infogan", "kmeans", "temporal-kmeans", "spectral", "replay-graph",
                 "no-plan", "straight", "reachable-straight"]
MethodFamily = Literal["generative", "cluster", "data-reference", "reference"]


@dataclass(frozen=True)
class MethodInfo:
    label: str
    """How the explorer and the tables name it."""
    family: MethodFamily
    """"generative": Causal InfoGAN and its variants; "cluster": the clustering baselines; "data-reference": plans
    over the training observations themselves (data protocol only); "reference": the trivial references."""
    cacheable: bool = False
    """Its fit is fully described by centroids and a transition matrix (`Abstraction.fitted_state`), so the
    explorer keeps it on disk (`explorer.fitcache`)."""


METHODS: dict[str, MethodInfo] = {
    "cigan": MethodInfo("Causal InfoGAN", "generative"),
    "cigan-paper": MethodInfo("Causal InfoGAN (the paper's recipe)", "generative"),
    "infogan": MethodInfo("InfoGAN", "generative"),
    "kmeans": MethodInfo("K-means", "cluster", cacheable=True),
    "temporal-kmeans": MethodInfo("temporal K-means", "cluster", cacheable=True),
    "spectral": MethodInfo("spectral", "cluster"),  # encodes by a neighbour classifier: refitted, not cached
    "replay-graph": MethodInfo("replay graph (no learning)", "data-reference"),
    "no-plan": MethodInfo("no plan", "reference"),
    "straight": MethodInfo("straight line", "reference"),
    "reachable-straight": MethodInfo("straight line where reachable", "reference"),
}
# the Literal is what type checkers read, the table is what the code reads: they must name the same methods
assert tuple(METHODS) == get_args(Method), "cigan.names: Method and METHODS list different methods"


def _family(family: str) -> tuple[str, ...]:
    return tuple(name for name, info in METHODS.items() if info.family == family)


GENERATIVE = _family("generative")
BASELINES = _family("cluster")
DATA_REFERENCES = _family("data-reference")
REFERENCES = _family("reference")
CACHEABLE = tuple(name for name, info in METHODS.items() if info.cacheable)

ASSETS_DIR = "assets"
"""The repository folder of shipped data: mazes/, models/ (checkpoints), baselines/ (the explorer's fits)."""
