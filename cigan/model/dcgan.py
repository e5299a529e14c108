"""DCGAN networks for 64×64 grayscale images (Kurutach et al. 2018, Appendix B.2, and the released rope code).

* `DCGANGenerator`: G(z, s, s') → (o, o'). Transposed convolutions 8w (k4 s1 p0, 1→4 px) → 4w → 2w → w
  (k4 s2 p1: 8, 16, 32 px), each with batch norm and ReLU (the released code; the paper says leaky ReLU) → a
  transposed convolution to the output channels (64 px) + tanh (or `ClampedTanh`, which reaches -1 exactly). `frame=True` (the default, ours): the input is
  [z, s] and the output one frame, g(z, s); G(z, s, s') = (g(z, s), g(z, s')) in one batched pass, so a pair of
  close codes is a near copy — as real pairs are (see TrainConfig.image_generator). `frame=False` (the released
  code): the input is [z, s, s'] and the output 2 channels, channel 0 = o, channel 1 = o'.
* `DCGANDiscriminator`: D(o, o') → logits (n,), the pair stacked as 2 channels; convolutions w (no BN), 2w, 4w,
  8w (k4 s2 p1, BN, leaky ReLU 0.2: 64 → 4 px) → a conv 1 (k4) on the 4×4 map. Logits, not probabilities (the
  trainer uses BCE-with-logits). Batch norm makes D's answer depend on the batch: the trainer (`fit_pairs`) calls
  it on pure real and pure generated batches, as DCGAN and the released code — with one mixed batch in the D step
  and a generated-only one in the G step, D called every generated-only batch real and G got no signal.
* `DCGANPosterior`: Q(s|o) on ONE image, the same trunk as D (no weights shared with it, as the released code) →
  `out_dim` outputs (the latent system's `posterior_param_dim`: mean and log-variance for the continuous latent).

The paper's width is w = 64; w = 16 trains on a CPU (shared/notes/rope-experiment.md). Initialisation as DCGAN:
conv weights N(0, 0.02), BN weights N(1, 0.02), biases 0.

Image shapes: every network accepts one image per sample as (n, 1, 64, 64), (n, 64, 64) or flattened
(n, 4096) (the trainer's `obs_dim` = 64·64), and the generator returns (n, 1, 64, 64) each for o and o'.
A wrong shape raises CiganError.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.names import D_NORMS, G_UPSAMPLES, IMAGE_OUTPUTS, NET_RESOLUTIONS

__all__ = ["IMAGE_SIZE", "as_images", "init_dcgan", "ClampedTanh", "Upsample64", "DCGANGenerator", "DCGANDiscriminator",
           "DCGANPosterior", "conv_trunk"]

IMAGE_SIZE = 64
D_LEAKY_SLOPE = 0.2  # DCGAN / the released code


def as_images(x: Tensor, name: str = "o") -> Tensor:
    """(n, 1, 64, 64) from (n, 1, 64, 64), (n, 64, 64) or (n, 4096); CiganError for anything else."""
    if not isinstance(x, Tensor):
        x = torch.as_tensor(x, dtype=torch.float32)
    s = IMAGE_SIZE
    if x.dim() == 4 and tuple(x.shape[1:]) == (1, s, s):
        return x
    if x.dim() == 3 and tuple(x.shape[1:]) == (s, s):
        return x[:, None]
    if x.dim() == 2 and x.shape[1] == s * s:
        return x.reshape(-1, 1, s, s)
    raise CiganError(f"{name} must be 64×64 grayscale images shaped (n, 1, 64, 64), (n, 64, 64) or (n, 4096), "
                     f"got {tuple(x.shape)}")


def init_dcgan(module: nn.Module) -> None:
    """DCGAN initialisation: conv / transposed conv weights N(0, 0.02), BN weights N(1, 0.02), biases 0."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.normal_(m.weight, 0.0, 0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.normal_(m.weight, 1.0, 0.02)
            nn.init.zeros_(m.bias)


def conv_trunk(in_channels: int, width: int, *, slope: float = D_LEAKY_SLOPE, first_bn: bool = False,
               resolution: int = IMAGE_SIZE, no_bn: bool = False) -> nn.Sequential:
    """64 px → 4 px: convolutions w, 2w, 4w, 8w (k4 s2 p1), BN (not on the first unless `first_bn`), leaky ReLU.
    `resolution` 32: a fixed 2×2 average pooling first (64 → 32 px), then convolutions 2w, 4w, 8w (32 → 4 px).
    `no_bn`: no BN at all (a spectrally normalised D, `DCGANDiscriminator`)."""
    check_resolution(resolution)
    layers: list[nn.Module] = [nn.AvgPool2d(2)] if resolution == 32 else []
    c_in = in_channels
    for i, mult in enumerate((1, 2, 4, 8) if resolution == IMAGE_SIZE else (2, 4, 8)):
        c_out = width * mult
        bn = (i > 0 or first_bn) and not no_bn
        layers.append(nn.Conv2d(c_in, c_out, 4, 2, 1, bias=not bn))
        if bn:
            layers.append(nn.BatchNorm2d(c_out))
        layers.append(nn.LeakyReLU(slope, inplace=True))
        c_in = c_out
    return nn.Sequential(*layers)


def check_resolution(resolution: int) -> None:
    if resolution not in NET_RESOLUTIONS:
        raise CiganError(f"resolution must be 32 or 64, got {resolution!r}")


class Upsample64(nn.Module):
    """32 → 64 px: bicubic interpolation (half-pixel centres, as OpenCV's INTER_CUBIC), clamped to [-1, 1]. A real
    rope frame pooled to 32 px and brought back this way passes the rope check's gate (60 of 60 held-out frames;
    bilinear: 1 of 60, too blurred: benchmarks/rope_resolution.py)."""

    def forward(self, x: Tensor) -> Tensor:
        return F.interpolate(x, scale_factor=2, mode="bicubic", align_corners=False).clamp(-1.0, 1.0)


class ClampedTanh(nn.Module):
    """clamp(scale·tanh(x), -1, 1): reaches the image range's ends at a finite input (|x| ≥ atanh(1/scale), 1.85 at
    scale 1.05), so a generator can draw the background's exact -1 — tanh approaches it only as x → -∞ and leaves
    a faint haze. Pixels at the clamp get no gradient, which is what they need once they sit at the target."""

    def __init__(self, scale: float = 1.05) -> None:
        super().__init__()
        self.scale = scale

    def forward(self, x: Tensor) -> Tensor:
        return (self.scale * torch.tanh(x)).clamp(-1.0, 1.0)


def transposed_conv(in_ch: int, out_ch: int, bias: bool = True) -> nn.ConvTranspose2d:
    """DCGAN's ×2 upsampling layer: a 4×4 transposed convolution of stride 2."""
    return nn.ConvTranspose2d(in_ch, out_ch, 4, 2, 1, bias=bias)


def resize_conv(in_ch: int, out_ch: int, bias: bool = True) -> nn.Sequential:
    """In place of `transposed_conv`: nearest-neighbour ×2, then a 3×3 convolution (the same output size). Every
    output pixel sees the same number of input pixels, so no checkerboard can arise (a stride-2 transposed
    convolution's overlapping kernels give alternate pixels different sums)."""
    return nn.Sequential(nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(in_ch, out_ch, 3, 1, 1, bias=bias))


class DCGANGenerator(nn.Module):
    """G(z, s, s') → (o, o'), each (n, 1, 64, 64) in [-1, 1].

    Args:
        noise_dim: size of z (2 in the released rope code, 4 in the paper).
        code_dim: size of one abstract state s (7 for the rope).
        width: channels of the last hidden layer (w; the others 2w, 4w, 8w). 64 in the paper.
        frame: one frame per code, g(z, s) (ours), or the released code's 2-channel pair from [z, s, s'].
        output: "tanh" (DCGAN) or "clamped" (`ClampedTanh`, TrainConfig.image_output).
        upsample: "transposed" (DCGAN) or "resize" (`resize_conv`, TrainConfig.g_upsample).
        resolution: 64, or 32: the layer at 64 px is dropped, and a fixed `Upsample64` brings the 32-px drawing to
            64 × 64 (TrainConfig.net_resolution); the output is 64 × 64 either way.
    """

    def __init__(self, noise_dim: int, code_dim: int, width: int = 64, *, frame: bool = True,
                 output: str = "tanh", upsample: str = "transposed", resolution: int = IMAGE_SIZE) -> None:
        super().__init__()
        check_resolution(resolution)
        if output not in IMAGE_OUTPUTS:
            raise CiganError(f"output must be one of {', '.join(IMAGE_OUTPUTS)}, got {output!r}")
        if upsample not in G_UPSAMPLES:
            raise CiganError(f"upsample must be one of {', '.join(G_UPSAMPLES)}, got {upsample!r}")
        self.noise_dim, self.code_dim, self.width, self.frame = noise_dim, code_dim, width, frame
        up = transposed_conv if upsample == "transposed" else resize_conv
        in_dim = noise_dim + (1 if frame else 2) * code_dim
        layers: list[nn.Module] = [nn.ConvTranspose2d(in_dim, 8 * width, 4, 1, 0, bias=False),
                                   nn.BatchNorm2d(8 * width), nn.ReLU(inplace=True)]
        mults = (4, 2, 1) if resolution == IMAGE_SIZE else (4, 2)
        for mult in mults:
            layers += [up(2 * mult * width, mult * width, bias=False),
                       nn.BatchNorm2d(mult * width), nn.ReLU(inplace=True)]
        self._output_conv = len(layers)  # its index (not an attribute: the state dict's names stay the paper model's)
        layers += [up(mults[-1] * width, 1 if frame else 2),
                   nn.Tanh() if output == "tanh" else ClampedTanh()]
        if resolution != IMAGE_SIZE:
            layers.append(Upsample64())
        self.net = nn.Sequential(*layers)
        init_dcgan(self)

    @torch.no_grad()
    def init_output_bias(self, mean_pixel: float) -> None:
        """Start G at the data's mean brightness: the last layer's bias = atanh(mean pixel). Why: the rope frames
        are 94% background at -1 and a DCGAN-initialised G outputs ≈ 0 (grey); at w = 16 and lr 2e-4 G needed
        hundreds of iterations to darken its background, D separated real from fake by brightness alone within 50
        (loss_d 0.004 by 150 iterations, fake mean -0.34 vs real -0.92 at 350) and G never recovered. With the
        bias at atanh(-0.92), a plain DCGAN drew diverse rope-like strokes by 500 iterations (loss_d ≈ 0.05)."""
        scale = getattr(self.net[self._output_conv + 1], "scale", 1.0)  # ClampedTanh's; tanh: 1
        conv = self.net[self._output_conv]
        conv = conv[-1] if isinstance(conv, nn.Sequential) else conv  # resize_conv: (upsample, conv)
        conv.bias.fill_(math.atanh(min(max(float(mean_pixel) / scale, -0.99), 0.99)))

    def _check(self, z: Tensor, *codes: tuple[str, Tensor]) -> None:
        if z.dim() != 2 or z.shape[1] != self.noise_dim:
            raise CiganError(f"z must be shaped (n, {self.noise_dim}), got {tuple(z.shape)}")
        for name, x in codes:
            if x.dim() != 2 or x.shape[1] != self.code_dim or x.shape[0] != z.shape[0]:
                raise CiganError(f"{name} must be shaped (n, {self.code_dim}) with the same n as z, "
                                 f"got {tuple(x.shape)}")

    def frames(self, z: Tensor, s: Tensor) -> Tensor:
        """g(z, s) (n, 1, 64, 64): the frame of each code (frame generators only)."""
        if not self.frame:
            raise CiganError("frames(z, s) needs a frame generator (frame=True); this one renders pairs")
        self._check(z, ("s", s))
        return self.net(torch.cat([z, s], dim=1)[:, :, None, None])

    def pair(self, z: Tensor, s: Tensor, s_next: Tensor) -> Tensor:
        """(n, 2, 64, 64): channel 0 = o, channel 1 = o'."""
        self._check(z, ("s", s), ("s_next", s_next))
        if self.frame:  # both frames in one batch (batch norm sees them together, as D's real pairs)
            n = z.shape[0]
            out = self.net(torch.cat([torch.cat([z, z]), torch.cat([s, s_next])], dim=1)[:, :, None, None])
            return torch.cat([out[:n], out[n:]], dim=1)
        return self.net(torch.cat([z, s, s_next], dim=1)[:, :, None, None])

    def forward(self, z: Tensor, s: Tensor, s_next: Tensor) -> tuple[Tensor, Tensor]:
        out = self.pair(z, s, s_next)
        return out[:, :1], out[:, 1:]

    def first(self, z: Tensor, s: Tensor, s_next: Tensor) -> Tensor:
        """o = G(z, s, s')[0] (n, 1, 64, 64): the image of s in the pair (s, s') — what a plan decodes per step
        (for a frame generator g(z, s), whatever s')."""
        if self.frame:
            self._check(z, ("s_next", s_next))
            return self.frames(z, s)
        return self.pair(z, s, s_next)[:, :1]

    def decode_path(self, z: Tensor, codes: Tensor) -> Tensor:
        """Frames of latent paths: z (B, noise_dim) or (B, T, noise_dim), codes (B, T, code_dim), T ≥ 2 →
        (B, T, 64, 64).

        z (B, noise_dim): one z per path, as the paper's planner; (B, T, noise_dim): a noise per frame (a path
        in z too, e.g. from the encoded start's noise to the goal's). Frame generator: frame t = g(z_t, s_t).
        Two-channel: frame t < T-1 is o of the pair (s_t, s_{t+1}) drawn with z_t, the last frame o' of
        (s_{T-2}, s_{T-1}) drawn with z_{T-2}. One batch through G."""
        if codes.dim() != 3 or codes.shape[1] < 2 or codes.shape[2] != self.code_dim:
            raise CiganError(f"codes must be shaped (B, T ≥ 2, {self.code_dim}), got {tuple(codes.shape)}")
        b, t, d = codes.shape
        if z.shape == (b, self.noise_dim):
            z = z[:, None].expand(b, t, self.noise_dim)
        elif z.shape != (b, t, self.noise_dim):
            raise CiganError(f"z must be shaped ({b}, {self.noise_dim}) or ({b}, {t}, {self.noise_dim}), "
                             f"got {tuple(z.shape)}")
        if self.frame:
            return self.frames(z.reshape(-1, self.noise_dim), codes.reshape(-1, d)).reshape(b, t, 64, 64)
        zz = z[:, :-1].reshape(-1, self.noise_dim)
        out = self.pair(zz, codes[:, :-1].reshape(-1, d), codes[:, 1:].reshape(-1, d)).reshape(b, t - 1, 2, 64, 64)
        return torch.cat([out[:, :, 0], out[:, -1:, 1]], dim=1)


class DCGANDiscriminator(nn.Module):
    """D(o, o') → logits (n,) that the pair is a real one-step transition; o, o' as in `as_images`."""

    def __init__(self, width: int = 64, *, resolution: int = IMAGE_SIZE, norm: str = "batch") -> None:
        super().__init__()
        if norm not in D_NORMS:
            raise CiganError(f"D's norm must be one of {', '.join(D_NORMS)}, got {norm!r}")
        self.width, self.norm = width, norm
        self.trunk = conv_trunk(2, width, resolution=resolution, no_bn=norm == "spectral")
        self.head = nn.Conv2d(8 * width, 1, 4, 1, 0)
        init_dcgan(self)
        if norm == "spectral":  # after the init: the parametrisation keeps the initialised weight as `original`
            for m in list(self.modules()):
                if isinstance(m, nn.Conv2d):
                    nn.utils.parametrizations.spectral_norm(m)

    def forward(self, o: Tensor, o_next: Tensor) -> Tensor:
        x = torch.cat([as_images(o, "o"), as_images(o_next, "o_next")], dim=1)
        return self.head(self.trunk(x)).flatten()


class DCGANPosterior(nn.Module):
    """Q(s|o) on one image (as in `as_images`) → (n, out_dim): for the continuous latent, the mean and the
    log-variance of a diagonal Gaussian (out_dim = 2·code_dim). No weights are shared with D."""

    def __init__(self, out_dim: int, width: int = 64, *, resolution: int = IMAGE_SIZE) -> None:
        super().__init__()
        self.out_dim, self.width = out_dim, width
        self.trunk = conv_trunk(1, width, resolution=resolution)
        self.head = nn.Conv2d(8 * width, out_dim, 4, 1, 0)
        init_dcgan(self)

    def forward(self, o: Tensor) -> Tensor:
        return self.head(self.trunk(as_images(o, "o"))).flatten(1)
