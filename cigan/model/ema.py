"""An exponential moving average of the generator's weights (`TrainConfig.g_ema`), for the image models.

A GAN's generator at its last step is one point of a noisy walk; the average of its recent weights draws cleaner
images (Karras et al. 2018, Yazıcı et al. 2019). The loop (`cigan.model.train.fit_pairs`) updates the average after
every G step — one fused `torch._foreach_lerp_` over the parameters, no Python loop over tensors' elements — and
at the end swaps it into G. Batch norm's running statistics belong to the last weights, not to their average, so
`recalibrate_batch_norm` re-estimates them by passing fresh prior draws through the averaged G.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor, nn

__all__ = ["WeightAverage", "recalibrate_batch_norm"]


class WeightAverage:
    """avg ← decay·avg + (1 − decay)·w for each parameter of `module`, starting at its current weights."""

    def __init__(self, module: nn.Module, decay: float) -> None:
        self.decay = float(decay)
        self.params = [p for p in module.parameters()]
        self.average = [p.detach().clone() for p in self.params]

    @torch.no_grad()
    def update(self) -> None:
        torch._foreach_lerp_(self.average, [p.detach() for p in self.params], 1.0 - self.decay)

    def tensors(self) -> dict[str, Tensor]:
        """The average as named tensors (the training state saves them, so a resumed run continues it exactly)."""
        return {str(i): a for i, a in enumerate(self.average)}

    @torch.no_grad()
    def swap_in(self) -> None:
        """Put the average into the module's parameters."""
        torch._foreach_copy_(self.params, self.average)


@torch.no_grad()
def recalibrate_batch_norm(module: nn.Module, draw: Callable[[], None], batches: int = 32) -> None:
    """Re-estimate every batch norm's running mean and variance of `module` as the plain average over `batches`
    calls of `draw()` (which runs the module on fresh inputs); the module is left in eval mode."""
    bns = [m for m in module.modules() if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d))]
    if not bns:
        return
    momenta = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the calls
    module.train()
    try:
        for _ in range(batches):
            draw()
    finally:
        for m, mom in zip(bns, momenta):
            m.momentum = mom
        module.eval()
