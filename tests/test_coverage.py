"""The coverage phase's draws: with balance 1 every occupied cell is drawn equally often, whatever its density."""

import torch

from cigan.model.coverage import _support_weights


def test_balance_one_weights_every_occupied_cell_equally():
    dense = torch.zeros(900, 2) + 0.01          # 900 points in one cell
    sparse = torch.tensor([[0.51, 0.51], [0.52, 0.52], [-0.7, 0.3]])  # two more cells: 2 points and 1 point
    w = _support_weights(torch.cat([dense, sparse]), cell=0.05, balance=1.0)
    per_cell = [w[:900].sum(), w[900:902].sum(), w[902:].sum()]
    assert torch.allclose(torch.stack(per_cell), torch.ones(3, dtype=w.dtype))


def test_balance_zero_draws_as_the_data_has_them():
    assert _support_weights(torch.rand(10, 2), cell=0.05, balance=0.0) is None


def test_half_balance_sits_between():
    pos = torch.cat([torch.zeros(100, 2), torch.ones(1, 2)])
    w = _support_weights(pos, cell=0.05, balance=0.5)
    assert torch.isclose(w[:100].sum() / w[100], torch.tensor(10.0, dtype=w.dtype))
