"""Training configuration of Causal InfoGAN on the 2D domains (paper Appendix B.1, plus what it leaves open).

Every field says where its default comes from: the paper, the released rope code, or our tunnels experiment
(shared/notes/tunnels-experiment.md). A `TrainConfig` checks itself when it is made (`validate`, by
`cigan.model.config_check`): an impossible value raises `ConfigError` naming the field, what it expects and what it
got.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from cigan.errors import CiganError
from cigan.model.config_check import check
from cigan.names import (CRITIC_FIELDS, IMAGE_GENERATORS, IMAGE_OUTPUTS, LATENTS, NETWORKS, OBS_SCALINGS, VARIANTS,
                         CriticField, DNorm, GanLoss, GUpsample, ImageGenerator, ImageOutput, Latent, Network,
                         ObsScaling, Variant)

__all__ = ["TrainConfig", "CRITIC_FIELDS", "LATENTS", "VARIANTS", "NETWORKS", "IMAGE_GENERATORS", "IMAGE_OUTPUTS", "OBS_SCALINGS"]


@dataclass
class TrainConfig:
    """Hyper-parameters of one training run (`cigan.model.train.train`)."""

    # -- the model: latent system, variant, networks, and their sizes (each size says which latent it is for)
    latent: Latent = "binary"
    """Latent planning system: "binary" (s ∈ {0,1}^n_bits with actions, §4.3.2; the paper's 2D choice),
    "onehot" (n_states one-hot states, §4.3.1) or "continuous" (s ∈ R^code_dim, §4.3.3)."""
    variant: Variant = "causal"
    """"causal": Causal InfoGAN (s' ~ T(s'|s)); "infogan": a code without transitions (s' drawn from the prior,
    independent of s; no T, no self-consistency); "gan": no mutual-information term either."""
    network: Network = "mlp"
    """"mlp": the Appendix B.1 networks for low-dimensional observations (the 2D domains); "dcgan": the
    Appendix B.2 convolutional networks for 64×64 grayscale images (the rope domain, `cigan.model.dcgan`)."""
    n_bits: int = 4
    """Binary latent: number of state bits N (2^N abstract states). Appendix B.1: 4 (3–5 similar)."""
    n_action_bits: int = 3
    """Binary latent: number of action bits M of the transition model. Appendix B.1: 3."""
    n_states: int = 16
    """One-hot latent: number of abstract states (16 matches 4 binary bits)."""
    code_dim: int = 2
    """Continuous latent: dimension of s (ours: 2 for planar observations; the rope model used 7)."""
    noise_dim: int = 4
    """Size of the generator's noise z. Appendix B.1: 4."""
    hidden: int = 100
    """Width of the two hidden layers of G1, G2, D and Q. Appendix B.1: 100."""
    transition_hidden: int = 10
    """Width of the two hidden layers of the transition MLP. Appendix B.1: 10 (the continuous T uses it too)."""

    # -- optimisation
    batch: int = 128
    """Minibatch size, for real and for generated pairs (the paper gives none; the experiment used 128)."""
    iterations: int = 8000
    """Number of (D step, G+Q+T step) iterations (ours: the paper gives none; 8000 matched 15000 on the
    data protocol at half the time, docs/decisions.md#training-defaults)."""
    lr_g: float = 3e-4
    """Adam learning rate of G, Q and T together (3× the paper's 1e-4, which had not converged after 20k
    iterations; docs/decisions.md#training-defaults)."""
    lr_d: float = 1e-3
    """Adam learning rate of D (3× the paper's 5e-4, as lr_g)."""
    beta1: float = 0.5
    """Adam β1 for both optimisers (0.5 as in the released rope code and DCGAN)."""

    # -- the GAN's losses (both network families)
    mi_weight: float = 1.0
    """Weight of the mutual-information loss -E[log Q(s|o) + log Q(s'|o')]. Appendix B.1 weights the
    generator, posterior and transition-consistency losses equally: 1. Ignored (0) for variant "gan"."""
    self_consistency_weight: float = 1.0
    """Weight of -log T(s*(o')|s*(o)) on real pairs with s* = hard Q labels (Appendix A; needed for stable
    binary models in 2D). Only the causal variant has a T to train."""
    soft_self_consistency: bool = False
    """Ours, off (measured harmful): the self-consistency loss with Q's soft posteriors,
    -Σ_ij Q(i|o) Q(j|o') log T(j|i), so that it also trains Q (the hard version trains T only)."""
    real_mi_weight: float = 1.0
    """Ours (discrete latents): weight of an IIC-style term (Ji et al. 2019) that trains Q on the REAL pairs:
    -I(s; s') of the symmetrised joint E_pairs[Q(s|o) Q(s'|o')ᵀ] over each minibatch (0: the paper, Q sees
    generated pairs only). Why: without it Q's states straddle the thin walls of the low-density tunnels
    (docs/decisions.md#training-defaults)."""
    temperature: float = 1.0
    """Relaxation temperature τ of the Gumbel-softmax / binary-concrete samples of s' at the start of training
    (not in the paper; the throwaway experiment used a fixed 0.5)."""
    temperature_final: float | None = 0.2
    """If set, τ is annealed geometrically from `temperature` to this value over the run (None: fixed τ;
    measured better than a fixed 0.5, docs/decisions.md#training-defaults)."""
    instance_noise: float = 0.0
    """Std of Gaussian noise added to every input of D (real and generated alike), annealed linearly to 0 over
    `instance_noise_iterations` (instance noise, Sønderby et al. 2017). 0: none (the paper)."""
    instance_noise_iterations: int | None = None
    """Iterations over which the instance noise falls to 0 (None: the whole run)."""
    real_label: float = 1.0
    """D's target for real pairs (one-sided label smoothing below 1; the paper: 1)."""
    gan_loss: GanLoss = "bce"
    """The adversarial loss: "bce" (the paper: D's binary cross-entropy, G's non-saturating loss) or "hinge"
    (ours: D minimises E relu(1 − D(real)) + E relu(1 + D(generated)), G minimises −E D(generated); Lim & Ye 2017,
    the loss of SN-GAN's and BigGAN's image models)."""
    coverage_weight: float = 0.0
    """Ours, off: weight of a mode-covering term (IMLE, Li & Malik 2018) during the GAN, each real pair pulling
    the nearest of `coverage_samples` generated pairs; the coverage phase after the GAN replaced it
    (`coverage_iterations`). On images (DCGAN networks, Causal InfoGAN and InfoGAN) the same term is a
    reconstruction of each real pair's first frame by G at Q's mean code of it (`cigan.model.step`), which ties
    G's range to the real ropes; the rope's measurements are in benchmarks/rope_samples.py's results."""
    coverage_samples: int = 8
    """Generated candidates per real pair for `coverage_weight`."""

    # -- continuous latent only (latent="continuous")
    cont_weight: float = 0.1
    """Continuous latent: weight of L_cont = E‖Σ_θ(s)‖ (§4.3.3; the rope code used 0.1)."""
    cont_squared: bool = False
    """Continuous latent: L_cont as E Σ σ⁴ (the released rope code) instead of E ‖Σ_θ(s)‖₂ (the paper, §4.3.3)."""
    min_log_var: float | None = None
    """Continuous latent: lower bound of log σ²_θ(s) of the transition (None: unbounded). See ContinuousLatent:
    a learned σ² drifts to wherever the losses balance, so the rope model bounds it deliberately."""
    max_log_var: float | None = None
    """Continuous latent: upper bound of log σ²_θ(s) (min == max fixes σ²). None: unbounded."""
    posterior_log_var: float | None = None
    """Continuous latent: fix log σ² of Q(s|o) (InfoGAN's fixed-std posterior) instead of Q's own
    log-variance output (None, the released rope code). Off: it did not help on the rope
    (docs/decisions.md#training-defaults)."""

    # -- MLP networks only (network="mlp", the 2D domains); the critic and the coverage phase follow the GAN
    residual: bool = True
    """G2 predicts o' = o + 0.5·tanh(·) (ours; measured better, docs/decisions.md#training-defaults). False
    is the paper's plain G2."""
    obs_scaling: ObsScaling = "range"
    """Ours (MLP networks): how observations are scaled before G, D and Q see them (stored in the checkpoint).
    "range": each dimension divided by its data range over the largest range (no shift), so door-key's and
    rescaled door-key's keys look the same to the networks; "std": (o - mean) / std; "none": the paper's raw
    input (docs/decisions.md#training-defaults)."""
    key_noise_std: float = 0.1
    """Door-key domains: std of Gaussian noise added to the key dimension of real observations during
    training, as a fraction of the domain's key_scale. The paper: ≤ 0.2·key scale (more is more stable but
    blurs boundaries). No effect on domains without a key."""
    critic_iterations: int = 1500
    """Training steps of the reachability critic (`cigan.model.critic`), trained on the walks' one-step moves after
    the GAN, for at most `iterations` steps (a short test run gets a short critic); the imagined protocol plans
    with it. 0: no critic (MLP networks only)."""
    critic_features: int = 128
    """Random Fourier features of the critic's point field, 32 per frequency scale: 128 → scales (4, 16, 64,
    128); 96 (critics saved before 2026-12-17) → the first three (`cigan.model.critic.CriticConfig`)."""
    critic_field: CriticField = "fourier"
    """The critic's point field: "fourier" (an MLP on those features; every model and table before 2026-12-24) or
    "grid" (ours: multi-resolution feature grids and a small MLP, trained with its own batch and learning rate,
    `cigan.model.critic.GRID_DEFAULTS`): on tunnels dev it planned as well after 500 steps in ~2.5 s as the
    Fourier field after 1,500 in ~100 s (docs/decisions.md, "A fast recipe"). `TrainConfig.fast` uses it."""
    coverage_iterations: int = 400
    """Steps of the coverage phase after the GAN (`cigan.model.coverage`: G alone, so that its samples cover
    each state's region; Q, T, D frozen), at most a 20th of `iterations`; run only with a critic. 0: none (models
    saved before 2026-12-17)."""

    # -- DCGAN networks only (network="dcgan", 64×64 images)
    width: int = 16
    """DCGAN networks: channels of the first (discriminator) / last (generator) conv layer; the others are 2×, 4×,
    8× that. The paper and the released code use 64 (a GPU); 16 trains on 2 CPU cores (≈0.3 s per iteration in
    the rope experiment). Ignored by the MLP networks."""
    image_generator: ImageGenerator = "frame"
    """DCGAN networks: "frame" (ours): one network g(z, s) renders ONE frame and G(z, s, s') = (g(z, s),
    g(z, s')), so a pair of close codes is a near copy by construction; "two-channel": the released code's
    G(z, s, s') → a 2-channel image (o, o'), which D beat at once on the CPU rope model
    (docs/decisions.md#training-defaults). The image baselines are single-frame models, as in the paper."""
    coverage_trains_q: bool = False
    """Ours, images only: the coverage term's gradient also reaches Q through its mean code of the real frame, so
    that G and Q together are an autoencoder of the real frames (False: Q's code is a fixed target and the term
    trains G alone, as on the 2D domains)."""
    image_output: ImageOutput = "tanh"
    """DCGAN generator's output layer: "tanh" (DCGAN, the paper) or "clamped", clamp(1.05·tanh(x), -1, 1), which
    reaches the data's exact -1 background (tanh never does: G drew a faint haze over the black table that the
    rope check's unexplained-brightness gate counted, 42 px of a frame, docs/decisions.md)."""
    g_upsample: GUpsample = "transposed"
    """DCGAN generator's upsampling layers: "transposed" (DCGAN, the paper: 4×4 transposed convolutions of stride
    2) or "resize" (ours: nearest-neighbour ×2, then a 3×3 convolution; Odena et al. 2016, "Deconvolution and
    checkerboard artifacts"), which cannot draw the faint dotted pattern a stride-2 transposed convolution leaves
    on the background (counted by the rope check's unexplained-brightness gate). 2.25× G's multiply-adds."""
    d_norm: DNorm = "batch"
    """DCGAN discriminator's normalisation: "batch" (DCGAN, the paper: batch norm after every convolution but the
    first) or "spectral" (ours: spectral normalisation of every convolution and no batch norm, Miyato et al. 2018),
    which bounds D's Lipschitz constant instead of normalising its activations."""
    net_resolution: int = 64
    """DCGAN networks: the resolution they draw and judge at, 64 (the paper) or 32 (ours, for CPUs): G draws 32×32
    and a fixed bicubic upsampling gives its 64×64 frames; D and Q average-pool their 64×64 inputs to 32×32 first.
    Frames in and out are 64×64 either way. Real rope frames pooled to 32 px and upsampled back pass the rope
    check's gate (`cigan.model.dcgan.Upsample64`)."""
    g_ema: float = 0.0
    """Ours, images only: decay of an exponential moving average of G's weights (Karras et al. 2018; e.g. 0.999);
    the trained model's G is the average, its batch-norm statistics re-estimated (`cigan.model.ema`). 0: off (G's
    last weights, the paper)."""
    augment_translation: float = 0.0
    """Ours, images only: differentiable augmentation of every input of D (DiffAugment, Zhao et al. 2020), real
    and generated alike, in both the D and the G step: each pair is shifted by up to this share of the image in x
    and y (0.125 in DiffAugment: 8 px), the vacated border filled with the background (-1). D cannot then
    memorise the few thousand training frames, and G is not pushed to draw shifted frames (the shift is applied
    after G, differentiably). 0: off (`cigan.model.augment`)."""
    augment_cutout: float = 0.0
    """Ours, images only: DiffAugment's cutout, a square this share of the image's side (0.5 in DiffAugment)
    set to the background at a random place in each pair D sees. 0: off."""

    # -- the run
    seed: int = 0
    """Seeds torch (network initialisation) and the training torch.Generator (batches, noise)."""
    num_threads: int = 1
    """torch CPU threads during training. The experiment measured two threads no faster than one at batch 128; a
    batched ensemble of 5 seeds (`cigan.model.ensemble`) trains 1.2-1.35x faster on two."""
    log_every: int = 100
    """Record the losses (history, TensorBoard) every this many iterations."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, *, flags: bool = False) -> "TrainConfig":
        """Check every field's type, choices (its `Literal`) and range (`config_check.LIMITS`); `ConfigError`
        naming the field, expected vs got. Runs when the config is made, before any network is built, so an absurd
        size (hidden 100000) is refused before anything is allocated. `flags`: name the fields as the CLI's flags
        (--n-bits)."""
        check(self, flags=flags)
        return self

    @classmethod
    def fast(cls, **overrides) -> "TrainConfig":
        """The fast recipe (ours, for the imagined protocol): 2,000 GAN iterations instead of 8,000, 100 coverage
        steps, and the grid critic for 500 steps; two threads, for an ensemble of seeds. On tunnels,
        four-rooms and spiral it plans as well as the default recipe in an eighth of the time, serpentine lost one
        seed of five (`benchmarks/fast_recipe.py`, README "Performance and scale"); on the door-key domains its key
        pick-ups fail (83-87% against 96-98%), and the data protocol needs the full GAN. Table 1 stays the default
        recipe's. `overrides`: any field."""
        recipe = {"iterations": 2000, "coverage_iterations": 100, "critic_iterations": 500, "critic_field": "grid",
                  "num_threads": 2}
        return cls(**{**recipe, **overrides})

    def temperature_at(self, iteration: int) -> float:
        """τ at `iteration` (geometric annealing when `temperature_final` is set)."""
        if self.temperature_final is None or self.iterations <= 1:
            return self.temperature
        frac = min(max(iteration / (self.iterations - 1), 0.0), 1.0)
        return self.temperature * (self.temperature_final / self.temperature) ** frac

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        if not isinstance(d, dict):
            raise CiganError(f"the training config must be a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise CiganError(f"unknown training config field(s): {', '.join(map(str, unknown))}")
        return cls(**d).validate()  # the dataclass stores any value; validate checks every field's type and range
