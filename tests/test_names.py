"""`cigan.names` is the one list of each set of names; `TrainConfig` checks itself against its `Literal`s and
ranges when made; the explorer's fit cache keys on every field of the domain."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import typing

import pytest

from cigan import names
from cigan.domains import PlanarDomain, make_domain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.config_check import ConfigError, field_kind


def test_the_names_module_imports_nothing_heavy():
    code = ("import sys, cigan.names, cigan.protocols, cigan.model.config\n"
            "heavy = [m for m in ('torch', 'sklearn', 'scipy', 'viser') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_list_comes_from_the_names_module():
    from cigan import causal_infogan, protocols
    from cigan.baselines import base
    from cigan.evaluation import methods
    from cigan.model import config, step
    from explorer import fitcache, panel, registry, training

    assert tuple(methods.METHODS) == tuple(names.METHODS)
    assert methods.BASELINES is names.BASELINES == ("kmeans", "temporal-kmeans", "spectral")
    assert names.CACHEABLE == ("kmeans", "temporal-kmeans") and fitcache.CACHEABLE is names.CACHEABLE
    assert names.DATA_REFERENCES == ("replay-graph",) and names.GENERATIVE == ("cigan", "cigan-paper", "infogan")
    assert causal_infogan.DECODERS is names.DECODERS and causal_infogan.GRAPHS is names.GRAPHS
    assert base.DECODERS is names.CLUSTER_DECODERS and protocols.PROTOCOLS is names.PROTOCOLS
    assert config.LATENTS is names.LATENTS and training.LATENTS is names.LATENTS
    assert step.LOSS_NAMES is names.LOSS_NAMES and set(training.LOSSES) < set(names.LOSS_NAMES)
    assert panel.DECODER_OPTIONS[1:] == names.DECODERS
    assert {p: s["decoder"] for p, s in methods.CLUSTER_PROTOCOLS.items()} == names.CLUSTER_DECODER_BY_PROTOCOL
    assert registry.ASSETS.name == names.ASSETS_DIR and fitcache.SHIPPED.parent == registry.ASSETS


def test_the_explorer_labels_come_from_the_method_table():
    from explorer.registry import ModelRegistry

    reg = ModelRegistry(n_clusters=8, cache_dir=None)
    try:
        assert reg.label("kmeans", "tunnels") == "K-means (k=8)"
        assert reg.label("replay-graph", "tunnels") == "replay graph (no learning)"
    finally:
        reg.close()


# ---------------------------------------------------------------------- TrainConfig
def test_train_config_fields_are_typed_with_the_literals():
    hints = typing.get_type_hints(TrainConfig)
    assert hints["latent"] is names.Latent and hints["variant"] is names.Variant
    assert hints["network"] is names.Network and hints["obs_scaling"] is names.ObsScaling
    assert field_kind(TrainConfig, "latent") == ("str", names.LATENTS, False)
    assert field_kind(TrainConfig, "temperature_final") == ("float", None, True)
    assert field_kind(TrainConfig, "n_bits") == ("int", None, False)


@pytest.mark.parametrize("changes, message", [
    ({"latent": "ternary"}, "latent must be one of binary, onehot, continuous, got 'ternary'"),
    ({"variant": "vae"}, "variant must be one of causal, infogan, gan, got 'vae'"),
    ({"obs_scaling": 1}, "obs_scaling must be a string, got 1 (int)"),
    ({"n_bits": 40}, "n_bits must be from 1 to 12, got 40"),
    ({"hidden": 2.5}, "hidden must be an integer, got 2.5 (float)"),
    ({"residual": "yes"}, "residual must be true or false, got 'yes' (str)"),
    ({"lr_g": 0.0}, "lr_g must be > 0, got 0.0"),
    ({"temperature_final": float("nan")}, "temperature_final must be a finite number, got nan"),
    ({"min_log_var": 2.0, "max_log_var": 1.0}, "min_log_var 2.0 > max_log_var 1.0"),
])
def test_train_config_refuses_a_bad_value_when_made(changes, message):
    with pytest.raises(ConfigError) as e:
        TrainConfig(**changes)
    assert str(e.value) == message
    flag = e.value.flag_message
    assert flag.startswith("--") and "_" not in flag.split(" ")[0]  # the CLI's spelling, --n-bits
    with pytest.raises(ConfigError):
        dataclasses.replace(TrainConfig(), **changes)  # a copy is made, and so checked, too
    assert isinstance(e.value, CiganError)


def test_validate_names_the_flags_on_request():
    cfg = TrainConfig()
    assert cfg.validate() is cfg
    cfg.n_bits = 40  # assigned after construction: validate() still checks it
    with pytest.raises(ConfigError, match="^--n-bits must be from 1 to 12, got 40$"):
        cfg.validate(flags=True)


def test_the_cli_says_a_bad_choice_in_one_line(capsys, tmp_path):
    from cigan.cli import main

    assert main(["train", "--domain", "tunnels", "--out", str(tmp_path / "o"), "--latent", "binry"]) == 2
    assert capsys.readouterr().err == "error: --latent must be one of binary, onehot, continuous, got 'binry'\n"
    assert main(["train", "--domain", "tunnels", "--out", str(tmp_path / "o"), "--temperature", "-1"]) == 2
    assert capsys.readouterr().err == "error: --temperature must be > 0, got -1.0\n"
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------- the fit cache's fingerprint
def test_the_fingerprint_covers_every_field_of_the_domain():
    from explorer.fitcache import fingerprint

    tunnels = make_domain("tunnels")
    values = {f.name: getattr(tunnels, f.name) for f in dataclasses.fields(tunnels)}

    @dataclasses.dataclass
    class WithExtra(PlanarDomain):
        extra: int = 0

    base = fingerprint(tunnels)
    assert fingerprint(make_domain("tunnels")) == base  # stable
    assert fingerprint(dataclasses.replace(tunnels, description="other words")) == base  # not data
    for name, value in (("step_std", tunnels.step_std * 2), ("max_tries", 7), ("n_trajectories", 999)):
        assert fingerprint(dataclasses.replace(tunnels, **{name: value})) != base, name
    moved = [dataclasses.replace(tunnels.walls[0], xmin=tunnels.walls[0].xmin + 1e-6), *tunnels.walls[1:]]
    assert fingerprint(dataclasses.replace(tunnels, walls=moved)) != base  # nested dataclasses, field by field
    extra = WithExtra(**values)
    assert fingerprint(extra) != base  # a new field (and the class) enters the key
    assert fingerprint(WithExtra(**values, extra=1)) != fingerprint(extra)


def test_the_fingerprint_of_recorded_data_covers_its_episodes():
    import numpy as np

    from explorer.fitcache import _canonical

    a = np.arange(6.0).reshape(2, 3)
    b = a.copy()
    b[1, 2] += 1e-9
    assert _canonical(a) == _canonical(a.copy()) and _canonical(a) != _canonical(b)
