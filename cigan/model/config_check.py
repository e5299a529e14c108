"""What a valid `TrainConfig` is: the bounds of its integer fields (`LIMITS`) and the check of every field.

`check` tests each field's type (from its annotation), its choices (a `Literal`), its range, and the rules
between fields, and raises `ConfigError` naming the first bad field, what it expects and what it got.
"""

from __future__ import annotations

import math
import typing
from dataclasses import fields
from functools import cache
from typing import Callable

import numpy as np

from cigan.errors import CiganError
from cigan.names import NET_RESOLUTIONS

MAX_SEED = 2**31 - 1
LIMITS: dict[str, tuple[int, int]] = {
    "n_bits": (1, 12), "n_action_bits": (1, 8), "n_states": (1, 4096), "code_dim": (1, 64), "noise_dim": (1, 1024),
    "hidden": (1, 2048), "transition_hidden": (1, 1024), "batch": (1, 65536), "iterations": (1, 10_000_000),
    "num_threads": (1, 256), "log_every": (1, 10_000_000), "width": (1, 256), "coverage_samples": (1, 256),
    "critic_iterations": (0, 1_000_000), "critic_features": (32, 128), "coverage_iterations": (0, 1_000_000),
    "instance_noise_iterations": (1, 10_000_000), "seed": (0, MAX_SEED),
}
"""Inclusive bounds of the integer fields. The upper ones keep every tensor the model builds to a few hundred MB
(2^12 binary states: a 4096 × 4096 joint in the IIC term; hidden 2048: ~4M weights per layer) and are far above
anything the experiments used (n_bits 4, hidden 100, batch 128, 15000 iterations)."""
POSITIVE = ("lr_g", "lr_d", "temperature")
NON_NEGATIVE = ("mi_weight", "self_consistency_weight", "real_mi_weight", "cont_weight", "key_noise_std",
                "coverage_weight", "instance_noise")
EXPECTED = {"bool": "true or false", "int": "an integer", "float": "a number", "str": "a string"}


class ConfigError(CiganError):
    """A bad `TrainConfig` value; `flag_message` says the same naming the CLI's flags (--n-bits) for the fields."""

    def __init__(self, message: str, flag_message: str | None = None) -> None:
        super().__init__(message)
        self.flag_message = message if flag_message is None else flag_message


@cache
def field_kind(config_type: type, name: str) -> tuple[str, tuple | None, bool]:
    """(base kind, Literal choices or None, optional) of a config dataclass's field: kind is "bool", "int",
    "float" or "str" (Literal fields are "str" with their choices)."""
    hint = typing.get_type_hints(config_type)[name]
    args = typing.get_args(hint)
    optional = type(None) in args
    if optional:
        hint = next(a for a in args if a is not type(None))
    if typing.get_origin(hint) is typing.Literal:
        return "str", typing.get_args(hint), optional
    return hint.__name__, None, optional


def check(config, *, flags: bool = False) -> None:
    """Raise `ConfigError` for the first bad value of `config` (a `TrainConfig`); `flags`: name the fields as the
    CLI's flags (--n-bits) in the message (`flag_message` always does)."""
    problem = first_problem(config, lambda f: f)
    if problem is not None:
        flag_problem = first_problem(config, lambda f: "--" + f.replace("_", "-"))
        raise ConfigError(flag_problem if flags else problem, flag_problem)


def first_problem(config, name: Callable[[str], str]) -> str | None:
    """The first bad value, in words, with `name(field)` naming the fields; None if every field is good."""
    for f in fields(config):
        value = getattr(config, f.name)
        base, choices, optional = field_kind(type(config), f.name)
        if value is None and optional:
            continue
        if not _has_type(value, base):
            return (f"{name(f.name)} must be {EXPECTED[base]}{' or null' if optional else ''}, got {value!r} "
                    f"({type(value).__name__})")
        if base == "float" and not math.isfinite(value):
            return f"{name(f.name)} must be a finite number, got {value!r}"
        if f.name in LIMITS:
            lo, hi = LIMITS[f.name]
            if not lo <= value <= hi:
                return f"{name(f.name)} must be from {lo:,} to {hi:,}, got {value!r}"
    for f in fields(config):  # the `Literal` fields, after the types: a wrong type is named as such first
        _, choices, optional = field_kind(type(config), f.name)
        value = getattr(config, f.name)
        if choices is not None and value not in choices and not (value is None and optional):
            return f"{name(f.name)} must be one of {', '.join(choices)}, got {value!r}"
    return _rule_problem(config, name)


def _has_type(value, base: str) -> bool:
    if base == "bool":
        return isinstance(value, (bool, np.bool_))
    if base == "int":
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if base == "float":
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    return isinstance(value, str)


def _rule_problem(c, name: Callable[[str], str]) -> str | None:
    """The first broken rule beyond a single field's type and range (bounds between fields, signs)."""
    if c.min_log_var is not None and c.max_log_var is not None and c.min_log_var > c.max_log_var:
        return f"{name('min_log_var')} {c.min_log_var} > {name('max_log_var')} {c.max_log_var}"
    if c.latent == "onehot" and c.n_states < 2:
        return f"{name('n_states')} must be ≥ 2, got {c.n_states}"
    for f in POSITIVE:
        if not getattr(c, f) > 0:
            return f"{name(f)} must be > 0, got {getattr(c, f)}"
    if c.temperature_final is not None and not c.temperature_final > 0:
        return f"{name('temperature_final')} must be > 0, got {c.temperature_final}"
    for f in NON_NEGATIVE:
        if getattr(c, f) < 0:
            return f"{name(f)} must be ≥ 0, got {getattr(c, f)}"
    if not 0.5 < c.real_label <= 1:
        return f"{name('real_label')} must be in (0.5, 1], got {c.real_label}"
    if not 0 <= c.beta1 < 1:
        return f"{name('beta1')} must be in [0, 1), got {c.beta1}"
    if c.net_resolution not in NET_RESOLUTIONS:
        return f"{name('net_resolution')} must be 32 or 64, got {c.net_resolution}"
    if not 0 <= c.g_ema < 1:
        return f"{name('g_ema')} must be in [0, 1), got {c.g_ema}"
    if c.d_norm != "batch" and c.network != "dcgan":
        return f"{name('d_norm')} is for the image networks (network dcgan), got network {c.network!r}"
    if c.gan_loss == "hinge" and c.real_label != 1:
        return f"{name('real_label')} must be 1 with {name('gan_loss')} hinge (no label to smooth), got {c.real_label}"
    if c.g_upsample != "transposed" and c.network != "dcgan":
        return f"{name('g_upsample')} is for the image networks (network dcgan), got network {c.network!r}"
    if c.g_ema > 0 and c.network != "dcgan":
        return f"{name('g_ema')} is for the image networks (network dcgan), got network {c.network!r}"
    for f in ("augment_translation", "augment_cutout"):
        v = getattr(c, f)
        if not 0 <= v <= 0.5:
            return f"{name(f)} must be in [0, 0.5], got {v}"
        if v > 0 and c.network != "dcgan":
            return f"{name(f)} is for the image networks (network dcgan), got network {c.network!r}"
    return None
