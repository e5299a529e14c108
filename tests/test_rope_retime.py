"""Re-timing a plan's path by the change G draws along it (`cigan.rope.retime`), and the abstraction's spacing."""

import numpy as np
import pytest
import torch
from test_rope_model import fake_rope

from cigan.errors import CiganError
from cigan.rope.model import RopeAbstraction
from cigan.rope.retime import blurred, densify, even_image_steps

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def dot_x(c: torch.Tensor) -> torch.Tensor:
    """A drawing whose change is packed into the middle of the path: a dot at x = 8 + 48·sigmoid(20(c - 0.5))."""
    return 8 + 48 / (1 + torch.exp(-20 * (c[..., 0] - 0.5)))


def draw_dot(z: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    xs = torch.arange(64.0)
    column = torch.exp(-0.5 * ((xs - dot_x(c)[..., None]) / 1.5) ** 2)  # (B, T, 64)
    return -1 + 2 * column[..., None, :].expand(*column.shape[:-1], 64, 64)


def test_densify_keeps_the_path_points_and_is_piecewise_linear():
    path = torch.tensor([[[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]]])
    d = densify(path, 4)
    assert d.shape == (1, 9, 2)
    assert torch.equal(d[0, ::4], path[0])
    assert torch.allclose(d[0, 1], torch.tensor([0.25, 0.5])) and torch.allclose(d[0, 6], torch.tensor([2.0, 2.0]))


def test_blur_keeps_the_background_and_the_mass():
    assert blurred(torch.full((1, 64, 64), -1.0), 2.0).abs().max() == 0
    dot = torch.full((1, 64, 64), -1.0)
    dot[0, 32, 32] = 1.0
    b = blurred(dot, 2.0)
    assert b.sum().item() == pytest.approx(1.0, abs=1e-4) and b[0, 32, 32] == b.max()


def test_even_steps_spread_a_change_packed_into_one_step_evenly():
    """Equal code steps move the dot 0.02 px at the ends and 24 px in the middle; re-timed, every step moves it by
    about the same, the ends are the path's own, and the new points lie on the same line."""
    codes = torch.linspace(0, 1, 10)[None, :, None].repeat(2, 1, 2)
    z = torch.randn(2, 10, 3)
    c2, z2, change = even_image_steps(draw_dot, codes, z, dense=16)
    before = np.diff(dot_x(codes[0]).numpy())
    after = np.diff(dot_x(c2[0]).numpy())
    assert before.max() / before.min() > 100
    assert after.max() / after.min() < 1.1
    assert torch.equal(c2[:, [0, -1]], codes[:, [0, -1]]) and torch.equal(z2[:, [0, -1]], z[:, [0, -1]])
    assert torch.allclose(c2[..., 0], c2[..., 1]) and bool((torch.diff(c2[..., 0], dim=1) > 0).all())
    assert change.shape == (2, 9 * 16) and bool((change >= 0).all())


def test_a_path_along_which_nothing_changes_is_kept():
    codes = torch.rand(1, 5, 3)
    z = torch.rand(1, 5, 2)
    c2, z2, _ = even_image_steps(lambda zz, cc: torch.full((*cc.shape[:2], 64, 64), -1.0), codes, z, dense=3)
    assert torch.allclose(c2, codes) and torch.allclose(z2, z)


def test_bad_shapes_and_options_are_refused():
    with pytest.raises(CiganError, match="shaped"):
        even_image_steps(draw_dot, torch.zeros(1, 5, 2), torch.zeros(1, 4, 2))
    with pytest.raises(CiganError, match="dense must be"):
        even_image_steps(draw_dot, torch.zeros(1, 5, 2), torch.zeros(1, 5, 2), dense=0)
    with pytest.raises(CiganError, match="spacing must be one of code, image"):
        RopeAbstraction(spacing="arc")


def test_the_abstraction_decodes_its_plans_at_even_image_steps_and_saves_the_choice(tmp_path):
    """spacing="image" keeps a plan's ends and its length, evens out the change between its frames (the largest
    step's share of the plan's change falls), and is saved with the checkpoint."""
    torch.manual_seed(0)
    data = fake_rope()
    ab = RopeAbstraction("causal", width=4, batch=8, iterations=6, log_every=3, encoder="amortised",
                         encoder_iterations=3, n_frames=6, progress=False).fit(data)
    start, goal = data.frames[:3], data.frames[20:23]
    code = ab.plan_observations(start, goal)
    ab.spacing, ab.dense = "image", 8
    even = ab.plan_observations(start, goal)
    assert len(even) == 3 and even[0].shape == (6, 64, 64)

    def largest_share(plan):
        b = blurred(torch.as_tensor(plan), 2.0).flatten(1)
        steps = (b[1:] - b[:-1]).norm(dim=1)
        return float(steps.max() / steps.sum())

    for a, b in zip(code, even):
        assert np.array_equal(a[[0, -1]], b[[0, -1]])
    assert np.mean([largest_share(p) for p in even]) < np.mean([largest_share(p) for p in code])
    ab.save(tmp_path / "ck")
    loaded = RopeAbstraction.load(tmp_path / "ck")
    assert (loaded.spacing, loaded.dense) == ("image", 8)
    for a, b in zip(even, loaded.plan_observations(start, goal)):
        assert np.array_equal(a, b)
