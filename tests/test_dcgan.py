"""The DCGAN networks of Appendix B.2 (cigan.model.dcgan) and one pass of the shared trainer through them."""

from __future__ import annotations

import pytest
import torch

from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.dcgan import DCGANDiscriminator, DCGANGenerator, DCGANPosterior, as_images
from cigan.model.model import CausalInfoGANModel
from cigan.model.train import fit_pairs


def tiny_config(**kw) -> TrainConfig:
    base = dict(network="dcgan", width=4, latent="continuous", code_dim=3, noise_dim=2, transition_hidden=8,
                batch=8, iterations=1, log_every=1, lr_g=2e-4, lr_d=2e-4, mi_weight=0.1, cont_weight=0.1,
                min_log_var=-6.0, max_log_var=-2.0, self_consistency_weight=0.0, real_mi_weight=0.0)
    base.update(kw)
    return TrainConfig(**base).validate()


def random_pairs(n: int = 32, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    o = torch.rand(n, 1, 64, 64, generator=g) * 2 - 1
    o_next = (o + 0.1 * torch.randn(n, 1, 64, 64, generator=g)).clamp(-1, 1)
    return lambda idx, gen: (o[idx], o_next[idx])


@pytest.mark.parametrize("frame", [True, False])
def test_shapes_and_ranges(frame):
    torch.manual_seed(0)
    G, D, Q = DCGANGenerator(2, 7, 8, frame=frame).eval(), DCGANDiscriminator(8), DCGANPosterior(14, 8)
    z, s, s2 = torch.randn(5, 2), torch.rand(5, 7) * 2 - 1, torch.rand(5, 7) * 2 - 1
    o, o_next = G(z, s, s2)
    assert o.shape == o_next.shape == (5, 1, 64, 64)
    assert o.abs().max() <= 1 and o_next.abs().max() <= 1
    assert torch.allclose(G.first(z, s, s2), o, atol=1e-6)
    assert D(o, o_next).shape == (5,)
    assert Q(o).shape == (5, 14)
    # (n, 64, 64) and flattened (n, 4096) images are accepted too, with the same result
    assert torch.allclose(D(o[:, 0], o_next.flatten(1)), D(o, o_next))
    assert torch.allclose(Q(o[:, 0]), Q(o))


def test_frame_generator_renders_each_code_alone():
    # g(z, s): o depends on s only and o' on s' only, so equal codes give the same frame (a real pair's near copy)
    torch.manual_seed(0)
    G = DCGANGenerator(2, 3, 4).eval()
    z, s, s2, s3 = torch.randn(4, 2), torch.rand(4, 3), torch.rand(4, 3), torch.rand(4, 3)
    o, o_next = G(z, s, s2)
    assert torch.allclose(G(z, s, s3)[0], o, atol=1e-6)
    assert torch.allclose(G(z, s2, s3)[0], o_next, atol=1e-6)
    o_same, o_same_next = G(z, s, s)
    assert torch.allclose(o_same, o_same_next, atol=1e-6)
    frames = G.decode_path(z, torch.stack([s, s2, s3], 1))
    assert torch.allclose(frames[:, 2], G.frames(z, s3)[:, 0], atol=1e-6)
    with pytest.raises(CiganError, match="frame generator"):
        DCGANGenerator(2, 3, 4, frame=False).frames(z, s)


def test_decode_path_uses_consecutive_pairs():
    torch.manual_seed(0)
    G = DCGANGenerator(2, 3, 4, frame=False).eval()
    z, codes = torch.randn(2, 2), torch.rand(2, 5, 3)
    frames = G.decode_path(z, codes)
    assert frames.shape == (2, 5, 64, 64)
    o, o_next = G(z, codes[:, 1], codes[:, 2])
    assert torch.allclose(frames[:, 1], o[:, 0], atol=1e-6)
    _, last = G(z, codes[:, 3], codes[:, 4])
    assert torch.allclose(frames[:, 4], last[:, 0], atol=1e-6)


def test_dcgan_init():
    torch.manual_seed(0)
    D = DCGANDiscriminator(16)
    conv = D.trunk[2]
    assert abs(float(conv.weight.detach().std()) - 0.02) < 0.002
    bn = D.trunk[3]
    assert abs(float(bn.weight.detach().mean()) - 1.0) < 0.01 and float(bn.bias.detach().abs().max()) == 0.0


@pytest.mark.parametrize("bad", [torch.zeros(3, 32, 32), torch.zeros(3, 2, 64, 64), torch.zeros(3, 100)])
def test_bad_image_shapes_raise(bad):
    with pytest.raises(CiganError, match="64×64"):
        as_images(bad)
    with pytest.raises(CiganError):
        DCGANPosterior(4, 4)(bad)


def test_bad_code_shapes_raise():
    G = DCGANGenerator(2, 3, 4)
    with pytest.raises(CiganError, match="z"):
        G(torch.zeros(2, 5), torch.zeros(2, 3), torch.zeros(2, 3))
    with pytest.raises(CiganError, match="s_next"):
        G(torch.zeros(2, 2), torch.zeros(2, 3), torch.zeros(3, 3))
    with pytest.raises(CiganError, match="codes"):
        G.decode_path(torch.zeros(2, 2), torch.zeros(2, 1, 3))


def test_one_fit_pairs_step_reaches_g_q_and_t():
    cfg = tiny_config()
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    for part in (model.generator, model.posterior, model.latent, model.discriminator):
        grads = [p.grad for p in part.parameters() if p.grad is not None]
        assert grads and any(float(g.abs().sum()) > 0 for g in grads), type(part).__name__
    after = model.state_dict()
    for prefix in ("generator.", "posterior.", "latent.", "discriminator."):
        assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith(prefix)), prefix


@pytest.mark.parametrize("variant", ["infogan", "gan"])
def test_baseline_variants_train(variant):
    cfg = tiny_config(variant=variant, iterations=2)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    assert all(torch.isfinite(torch.tensor(v)).all() for v in model.history.values())


def test_a_few_iterations_raise_the_mi_bound():
    cfg = tiny_config(iterations=40, log_every=10, mi_weight=1.0, lr_g=2e-3, lr_d=2e-4)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    mi = model.history["loss_mi"]
    assert mi[-1] < mi[0] - 1.0, mi  # -E[log Q(s|o) + log Q(s'|o')] falls: the variational MI bound rises


def test_discriminator_sees_pure_batches():
    """Batch norm: D must never normalise real and generated pairs together (fit_pairs, network="dcgan")."""
    cfg = tiny_config(iterations=2)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    g = torch.Generator().manual_seed(1)
    real = torch.rand(32, 1, 64, 64, generator=g) * 2 - 1 + 5.0  # real pairs far off the generator's [-1, 1]
    seen = []
    D = model.discriminator
    D.register_forward_pre_hook(lambda mod, args: seen.append((len(args[0]), bool((args[0] > 2).all()),
                                                               bool((args[0] <= 1).all()))))
    fit_pairs(model, lambda idx, gen: (real[idx], real[idx]), 32, cfg, progress=False)
    assert seen and all(n == cfg.batch and (is_real or is_fake) for n, is_real, is_fake in seen), seen


def test_single_frame_baselines_show_d_copies_of_one_frame():
    """InfoGAN / DCGAN on images with a frame generator: D sees (o, o) for real and generated frames alike."""
    cfg = tiny_config(variant="infogan", iterations=2)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    seen = []
    model.discriminator.register_forward_pre_hook(lambda mod, args: seen.append(torch.equal(args[0], args[1])))
    fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    assert seen and all(seen)
    seen.clear()  # Causal InfoGAN keeps real pairs (o, o') and generated pairs (g(z, s), g(z, s'))
    causal = tiny_config(iterations=2)
    model = CausalInfoGANModel(causal, domain_name="rope", obs_dim=64 * 64)
    model.discriminator.register_forward_pre_hook(lambda mod, args: seen.append(torch.equal(args[0], args[1])))
    fit_pairs(model, random_pairs(), 32, causal, progress=False)
    assert seen and not any(seen)


def test_output_bias_starts_g_at_the_data_brightness():
    torch.manual_seed(0)
    G = DCGANGenerator(2, 3, 8)
    G.init_output_bias(-0.92)
    with torch.no_grad():
        o = G.frames(torch.randn(64, 2), torch.rand(64, 3) * 2 - 1)
    assert abs(float(o.mean()) + 0.92) < 0.05


def test_instance_noise_reaches_d_and_anneals_to_zero():
    cfg = tiny_config(iterations=3, instance_noise=0.5, instance_noise_iterations=2)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    real = torch.full((32, 1, 64, 64), 0.25)
    stds = []
    model.discriminator.register_forward_pre_hook(lambda mod, args: stds.append(float(args[0].detach().std())))
    fit_pairs(model, lambda idx, gen: (real[idx], real[idx]), 32, cfg, progress=False)
    real_stds = stds[0::3]  # per iteration: D(real), D(generated) in the D step, D(generated) in the G step
    assert len(real_stds) == 3
    assert abs(real_stds[0] - 0.5) < 0.02 and abs(real_stds[1] - 0.25) < 0.02 and real_stds[2] == 0.0


def test_clamped_output_reaches_the_exact_background():
    from cigan.model.dcgan import ClampedTanh

    x = torch.tensor([-5.0, -1.9, -1.0, 0.0, 1.0, 5.0])
    y = ClampedTanh()(x)
    assert y[0] == -1.0 and y[1] == -1.0 and y[-1] == 1.0  # reached at |x| ≥ atanh(1 / 1.05) ≈ 1.85
    assert torch.allclose(y[2:5], 1.05 * torch.tanh(x[2:5]))
    assert float(torch.tanh(torch.tensor(-5.0))) > -1.0  # what tanh gives instead
    torch.manual_seed(0)
    G = DCGANGenerator(2, 3, 8, output="clamped")
    G.init_output_bias(-0.92)  # starts at the data's brightness as the tanh generator does
    with torch.no_grad():
        o = G.frames(torch.randn(64, 2), torch.rand(64, 3) * 2 - 1)
        assert abs(float(o.mean()) + 0.92) < 0.05
        G.net[-2].bias.fill_(-3.0)
        assert float(G.frames(torch.randn(8, 2), torch.rand(8, 3) * 2 - 1).max()) == -1.0
    with pytest.raises(CiganError, match="output must be"):
        DCGANGenerator(2, 3, 8, output="sigmoid")


def test_weight_average_is_what_g_ends_with():
    """TrainConfig.g_ema: G ends as the running average of its weights after every G step (its batch-norm
    statistics re-estimated), and its last weights are kept beside it."""
    from cigan.model.ema import WeightAverage

    cfg = tiny_config(iterations=5, g_ema=0.5)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    expected = [p.detach().clone() for p in model.generator.parameters()]
    opt_steps = []  # G's weights after each G step: the average's inputs
    orig = torch.optim.Adam.step

    def step_and_record(self, *a, **k):
        out = orig(self, *a, **k)
        if any(p is q for p in self.param_groups[0]["params"] for q in model.generator.parameters()):
            opt_steps.append([p.detach().clone() for p in model.generator.parameters()])
        return out
    torch.optim.Adam.step = step_and_record
    try:
        fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    finally:
        torch.optim.Adam.step = orig
    assert len(opt_steps) == 5
    for weights in opt_steps:
        expected = [0.5 * e + 0.5 * w for e, w in zip(expected, weights)]
    for p, e in zip(model.generator.parameters(), expected):
        assert torch.allclose(p, e, atol=1e-6)
    last = model.last_generator_state
    names = [n for n, _ in model.generator.named_parameters()]
    assert all(torch.equal(last[n], w) for n, w in zip(names, opt_steps[-1]))
    bn = model.generator.net[1]
    assert not torch.equal(bn.running_mean, last["net.1.running_mean"])  # re-estimated for the average
    assert int(bn.num_batches_tracked) == 32
    assert isinstance(WeightAverage(model.generator, 0.9).average[0], torch.Tensor)


def test_weight_average_is_for_the_image_networks():
    from cigan.model.config_check import ConfigError

    with pytest.raises(ConfigError, match="g_ema must be in"):
        tiny_config(g_ema=1.0)
    with pytest.raises(ConfigError, match="g_ema is for the image networks"):
        TrainConfig(g_ema=0.9)


def test_a_resumed_run_continues_the_weight_average(tmp_path):
    from cigan.model.train_state import TrainState

    cfg = tiny_config(iterations=4, g_ema=0.7)

    def run(state):
        torch.manual_seed(0)
        model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
        return fit_pairs(model, random_pairs(), 32, cfg, progress=False, state=state)

    whole = run(None)
    state = TrainState(tmp_path / "state.safetensors", every=2, fingerprint={"run": 1})
    torch.manual_seed(0)
    first = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    half = TrainConfig(**{**cfg.to_dict(), "iterations": 2})
    fit_pairs(first, random_pairs(), 32, half, progress=False, state=state)  # saves at 2 (its end)
    resumed = run(state)  # starts from the saved iteration 2, the average included
    for (k, a), b in zip(whole.generator.state_dict().items(), resumed.generator.state_dict().values()):
        assert torch.equal(a, b), k


def test_networks_at_32_px_take_and_give_64_px_frames():
    """TrainConfig.net_resolution = 32: G draws 32×32 and upsamples to 64×64; D and Q pool 64×64 inputs."""
    cfg = tiny_config(net_resolution=32, iterations=2)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    with torch.no_grad():
        o, o_next = model.generator(torch.randn(5, 2), torch.rand(5, 3) * 2 - 1, torch.rand(5, 3) * 2 - 1)
        assert o.shape == o_next.shape == (5, 1, 64, 64) and float(o.abs().max()) <= 1.0
        assert model.discriminator(o, o_next).shape == (5,)
        assert model.posterior(o).shape == (5, model.latent.posterior_param_dim)
    fit_pairs(model, random_pairs(), 32, cfg, progress=False)
    assert all(torch.isfinite(torch.tensor(v)).all() for v in model.history.values())
    # the 32-px drawing is smooth at 64 px: a frame is the bicubic upsampling of its own 2×2 average pooling
    with torch.no_grad():
        f = model.generator.frames(torch.randn(3, 2), torch.rand(3, 3) * 2 - 1)
        from cigan.model.dcgan import Upsample64
        again = Upsample64()(torch.nn.functional.avg_pool2d(f, 2))
    assert float((again - f).abs().mean()) < 0.05
    from cigan.model.config_check import ConfigError
    with pytest.raises(ConfigError, match="net_resolution must be 32 or 64"):
        tiny_config(net_resolution=48)
    with pytest.raises(CiganError, match="resolution must be 32 or 64"):
        DCGANDiscriminator(4, resolution=16)


def test_augmentation_shifts_and_cuts_pairs_alike():
    """cigan.model.augment: a shift moves the frame and fills the border with the background; a cutout sets a
    square to the background; o and o' of a pair get the same transform; gradients pass through."""
    from cigan.model import augment

    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 1, 64, 64, generator=g)
    xs = augment._shift(x, torch.tensor([[2, -3], [0, 0]]), 3)  # (dx, dy) = (2, -3): out[i, j] = x[i + 3, j - 2]
    assert torch.equal(xs[0, 0, :61, 2:], x[0, 0, 3:, :62])
    assert bool((xs[0, 0, 61:] == -1).all()) and bool((xs[0, 0, :, :2] == -1).all()) and torch.equal(xs[1], x[1])
    c = augment._cutout(x, torch.tensor([[10, 10], [63, 63]]), 6)
    assert bool((c[0, 0, 7:13, 7:13] == -1).all()) and int((c[0] == -1).sum()) == 36  # whole square inside
    assert int((c[1] == -1).sum()) == 16  # clipped at the corner: rows and columns 60-63 of 60-65
    params = augment.draws(2, 64, 0.125, 0.5, g)
    o = x.clone().requires_grad_()
    a, b = augment.apply(o, o.detach().clone(), params, 1, 0.125, 0.5)
    assert torch.equal(a, b)  # the pair moved and cut alike
    a.sum().backward()
    assert o.grad is not None and float(o.grad.abs().sum()) > 0


def test_augmentation_reaches_d_in_both_steps_and_leaves_other_runs_unchanged():
    """TrainConfig.augment_*: every input of D is augmented (real and generated, D and G step); a run without it
    trains exactly as before (its draws come last in the training stream)."""
    real = torch.full((32, 1, 64, 64), 0.25)
    sample = lambda idx, gen: (real[idx], real[idx])  # noqa: E731
    cfg = tiny_config(iterations=2, augment_translation=0.125, augment_cutout=0.5)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    backgrounds = []
    model.discriminator.register_forward_pre_hook(lambda mod, args: backgrounds.append(float((args[0] == -1).float().mean())))
    fit_pairs(model, sample, 32, cfg, progress=False)
    assert len(backgrounds) == 6 and min(backgrounds[0::3]) > 0.2  # a cutout of a quarter of the real frame, or more
    plain, augmented = tiny_config(iterations=3), tiny_config(iterations=3, augment_translation=0.125)
    weights = []
    for c in (plain, plain, augmented):
        torch.manual_seed(0)
        m = CausalInfoGANModel(c, domain_name="rope", obs_dim=64 * 64)
        fit_pairs(m, random_pairs(), 32, c, progress=False)
        weights.append(torch.cat([p.detach().flatten() for p in m.generator.parameters()]))
    assert torch.equal(weights[0], weights[1]) and not torch.equal(weights[0], weights[2])


def test_augmentation_is_for_the_image_networks():
    from cigan.model.config_check import ConfigError

    with pytest.raises(ConfigError, match="augment_cutout must be in"):
        tiny_config(augment_cutout=0.7)
    with pytest.raises(ConfigError, match="augment_translation is for the image networks"):
        TrainConfig(augment_translation=0.1)


def test_resize_upsampling_draws_no_checkerboard():
    """TrainConfig.g_upsample "resize": G's stride-2 transposed convolutions become nearest ×2 + 3×3
    convolutions. On a uniform input a transposed convolution's overlapping kernels give alternate pixels
    different sums (the dotted pattern the rope check counted); the resize layer's interior is uniform."""
    from cigan.model.dcgan import resize_conv

    torch.manual_seed(0)
    x = torch.ones(1, 4, 8, 8)
    with torch.no_grad():
        dotted = torch.nn.ConvTranspose2d(4, 1, 4, 2, 1, bias=False)(x)[0, 0, 2:-2, 2:-2]
        flat = resize_conv(4, 1, bias=False)(x)[0, 0, 1:-1, 1:-1]
    assert dotted.shape == (12, 12) and float(dotted.std()) > 1e-3  # a period-2 pattern
    assert flat.shape == (14, 14) and float(flat.std()) < 1e-6
    G = DCGANGenerator(2, 3, 8, output="clamped", upsample="resize")
    assert not any(isinstance(m, torch.nn.ConvTranspose2d) and m.stride == (2, 2) for m in G.modules())
    G.init_output_bias(-0.92)  # the output layer's bias, inside the resize layer
    with torch.no_grad():
        o = G.frames(torch.randn(64, 2), torch.rand(64, 3) * 2 - 1)
    assert o.shape == (64, 1, 64, 64) and abs(float(o.mean()) + 0.92) < 0.05
    with pytest.raises(CiganError, match="upsample must be"):
        DCGANGenerator(2, 3, 8, upsample="bilinear")
    with pytest.raises(CiganError, match="g_upsample is for the image networks"):
        TrainConfig(g_upsample="resize").validate()
    resized = TrainConfig(network="dcgan", latent="continuous", code_dim=3, noise_dim=2, width=4,
                          g_upsample="resize").validate()
    model = CausalInfoGANModel(resized, domain_name="rope", obs_dim=64 * 64)
    assert isinstance(model.generator.net[3], torch.nn.Sequential)


def test_a_spectrally_normalised_d_with_the_hinge_loss_trains_and_round_trips(tmp_path):
    """TrainConfig.d_norm "spectral" (every convolution of D spectrally normalised, no batch norm) and gan_loss
    "hinge": D's layers have unit spectral norm, the losses are the hinge's, a short run trains, and the checkpoint
    rebuilds the same D."""
    from cigan.model import checkpoint
    from cigan.model.step import hinge

    D = DCGANDiscriminator(width=4, norm="spectral")
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in D.modules())
    convs = [m for m in D.modules() if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 5 and all(torch.nn.utils.parametrize.is_parametrized(m, "weight") for m in convs)
    D.train()
    for _ in range(20):  # power iterations converge on the largest singular value
        D(torch.zeros(2, 1, 64, 64), torch.zeros(2, 1, 64, 64))
    with torch.no_grad():
        sigma = torch.linalg.matrix_norm(convs[1].weight.flatten(1), ord=2)
    assert abs(float(sigma) - 1.0) < 0.05
    assert torch.allclose(hinge(torch.tensor([2.0, 0.5]), 1.0), torch.tensor(0.25))  # relu(1 - x)
    assert torch.allclose(hinge(torch.tensor([-2.0, 0.5]), -1.0), torch.tensor(0.75))  # relu(1 + x)
    with pytest.raises(CiganError, match="D's norm must be"):
        DCGANDiscriminator(width=4, norm="layer")
    with pytest.raises(CiganError, match="d_norm is for the image networks"):
        TrainConfig(d_norm="spectral").validate()
    with pytest.raises(CiganError, match="real_label must be 1 with gan_loss hinge"):
        tiny_config(gan_loss="hinge", real_label=0.9)
    cfg = tiny_config(d_norm="spectral", gan_loss="hinge", iterations=3, log_every=1)
    torch.manual_seed(0)
    model = fit_pairs(CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64), random_pairs(), 32, cfg,
                      progress=False)
    hist = model.history
    assert len(hist["loss_d"]) == 3 and all(v == v for v in hist["loss_d"])
    assert all(v >= 0 for v in hist["loss_d"])  # a sum of two hinges
    checkpoint.save(model, tmp_path / "ck")
    loaded = checkpoint.load(tmp_path / "ck").model
    assert loaded.config.d_norm == "spectral" and loaded.config.gan_loss == "hinge"
    x = torch.rand(4, 1, 64, 64) * 2 - 1
    model.discriminator.eval()
    loaded.discriminator.eval()
    with torch.no_grad():
        assert torch.allclose(model.discriminator(x, x), loaded.discriminator(x, x), atol=1e-5)
