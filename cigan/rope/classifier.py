"""The causal classifier of Appendix B.2: is (o, o') one poke apart? — with harder negatives (ours).

Network: two stacked 64×64 images → conv w, 2w, 4w, 8w (k4 s2 p1, BN, leaky ReLU 0.1) → conv 1 (k4) → a logit.
The paper trains it with positives = pairs one step apart and negatives = pairs from different runs only. The rope
experiment (shared/notes/rope-experiment.md) found that classifier accurate (99.8% held-out) and useless as a
plan metric: a pixel crossfade from start to goal scored 0.99998 and a mode-collapsed generator 0.99999995 —
every pair of near-identical frames looks "one poke apart", and nothing like a blend was ever a negative. So the
negatives here (shares in `ClassifierConfig`) are:

* "runs":      two frames of different runs (the paper's negatives);
* "far":       the same run, at least `far_min` pokes apart (≥ 4: several pokes are not one);
* "crossfade": two consecutive frames of a pixel crossfade between two unrelated frames, or a frame and its blend
               with another (blends are not rope states);
* "static":    a frame with itself, or with a copy plus a little pixel noise (staying still is not a poke; the
               positives are moved-only pairs).

Batch norm: every batch mixes positives and all negative kinds in fixed shares, so the running statistics see the
same mixture as training, and after training they are re-estimated over mixed batches (momentum None: a plain
average) before evaluation in eval mode — the experiment's harder-negatives variant (88% held-out) was suspected
of a BN train/eval mismatch. Runs are split train / held-out, and every reported number is on held-out runs.

`trajectory_score(frames (T, 64, 64))` = mean over the T-1 consecutive pairs of σ(logit);
`trajectory_scores(frames (B, T, 64, 64))` does B trajectories in one batch.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.io import write_atomic, write_json
from cigan.model.dcgan import as_images, conv_trunk, init_dcgan

__all__ = ["ClassifierConfig", "CausalClassifier", "PairSampler", "train_classifier", "score_vs_distance",
           "held_out_accuracy", "split_runs", "NEGATIVE_KINDS"]

LEAKY_SLOPE = 0.1  # Appendix B.2 / the released classifier
NEGATIVE_KINDS = ("runs", "far", "crossfade", "static")
WEIGHTS, CONFIG, FORMAT_VERSION = "classifier.safetensors", "classifier.json", 1


@dataclass
class ClassifierConfig:
    """Training of the causal classifier."""

    width: int = 16
    """Channels of the first conv (then 2×, 4×, 8×). The paper: 64."""
    iterations: int = 2000
    """Adam steps."""
    batch: int = 64
    """Pairs per step: half positives, half negatives."""
    lr: float = 1e-3
    """Adam learning rate (Appendix B.2)."""
    share_runs: float = 0.4
    """Share of the negatives from different runs (the paper's only kind)."""
    share_far: float = 0.25
    """Share of the negatives from the same run, ≥ far_min pokes apart."""
    share_crossfade: float = 0.2
    """Share of crossfade / blend negatives."""
    share_static: float = 0.15
    """Share of frame-with-itself (or a slightly noised copy) negatives."""
    far_min: int = 4
    """Minimal distance in pokes of a "far" negative."""
    held_out: float = 0.2
    """Share of the runs held out for evaluation."""
    seed: int = 0
    """Seeds the split, the initialisation and the batches."""
    num_threads: int = 1
    """torch CPU threads while training."""

    def validate(self) -> "ClassifierConfig":
        shares = [self.share_runs, self.share_far, self.share_crossfade, self.share_static]
        if min(shares) < 0 or sum(shares) <= 0:
            raise CiganError(f"negative shares must be ≥ 0 and not all 0, got {shares}")
        for name in ("width", "iterations", "batch", "far_min", "num_threads"):
            if int(getattr(self, name)) < 1:
                raise CiganError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if self.batch < 2:
            raise CiganError(f"batch must be ≥ 2, got {self.batch}")
        if not 0 <= self.held_out < 1:
            raise CiganError(f"held_out must be in [0, 1), got {self.held_out}")
        if not self.lr > 0:
            raise CiganError(f"lr must be > 0, got {self.lr}")
        return self

    @property
    def shares(self) -> dict[str, float]:
        s = np.array([self.share_runs, self.share_far, self.share_crossfade, self.share_static], dtype=float)
        return dict(zip(NEGATIVE_KINDS, (s / s.sum()).tolist()))


class CausalClassifier(nn.Module):
    """C(o, o') → logit that o' is one poke after o; images as in `cigan.model.dcgan.as_images`."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        self.width = width
        self.trunk = conv_trunk(2, width, slope=LEAKY_SLOPE, first_bn=True)
        self.head = nn.Conv2d(8 * width, 1, 4, 1, 0)
        init_dcgan(self)

    def forward(self, o: Tensor, o_next: Tensor) -> Tensor:
        return self.head(self.trunk(torch.cat([as_images(o, "o"), as_images(o_next, "o_next")], 1))).flatten()

    @torch.no_grad()
    def pair_scores(self, o: Tensor | np.ndarray, o_next: Tensor | np.ndarray, *, chunk: int = 1024) -> np.ndarray:
        """σ(logit) (n,) in eval mode."""
        o, o_next = _t(o), _t(o_next)
        if len(o) != len(o_next):
            raise CiganError(f"o and o_next must have the same length, got {len(o)} and {len(o_next)}")
        was = self.training
        self.eval()
        try:
            out = [torch.sigmoid(self(o[i:i + chunk], o_next[i:i + chunk])) for i in range(0, len(o), chunk)]
        finally:
            self.train(was)
        return torch.cat(out).numpy().astype(np.float64) if out else np.zeros(0)

    def trajectory_scores(self, frames: Tensor | np.ndarray) -> np.ndarray:
        """(B,) mean score over consecutive pairs of trajectories (B, T ≥ 2, 64, 64)."""
        x = _t(frames)
        if x.dim() == 5 and x.shape[2] == 1:
            x = x[:, :, 0]
        if x.dim() != 4 or x.shape[1] < 2 or tuple(x.shape[2:]) != (64, 64):
            raise CiganError(f"trajectories must be shaped (B, T ≥ 2, 64, 64), got {tuple(x.shape)}")
        b, t = x.shape[:2]
        sc = self.pair_scores(x[:, :-1].reshape(-1, 64, 64), x[:, 1:].reshape(-1, 64, 64))
        return sc.reshape(b, t - 1).mean(1)

    def trajectory_score(self, frames: Tensor | np.ndarray) -> float:
        """Mean score over the consecutive pairs of one trajectory (T ≥ 2, 64, 64)."""
        x = _t(frames)
        return float(self.trajectory_scores(x[None] if x.dim() == 3 else x[None, :, 0])[0])

    # ------------------------------------------------------------------ save / load
    def save(self, directory: str | Path, *, meta: dict | None = None) -> Path:
        """`directory`/classifier.safetensors + classifier.json (atomic)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        write_atomic(directory / WEIGHTS, st_save({k: v.detach().contiguous().cpu()
                                                   for k, v in self.state_dict().items()}))
        write_json(directory / CONFIG, {"format_version": FORMAT_VERSION, "kind": "rope-causal-classifier",
                                        "width": self.width, "meta": meta or {}})
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> "CausalClassifier":
        directory = Path(directory)
        for p in (directory / CONFIG, directory / WEIGHTS):
            if not p.is_file():
                raise CiganError(f"classifier file {str(p)!r} not found")
        try:
            info = json.loads((directory / CONFIG).read_text())
            width = int(info["width"])
        except (ValueError, KeyError, TypeError) as e:
            raise CiganError(f"{str(directory / CONFIG)!r} is not a classifier config ({e})") from None
        if info.get("format_version") != FORMAT_VERSION or info.get("kind") != "rope-causal-classifier":
            raise CiganError(f"{str(directory / CONFIG)!r}: not a rope causal classifier of format {FORMAT_VERSION}")
        try:
            state = st_load((directory / WEIGHTS).read_bytes())
        except Exception as e:
            raise CiganError(f"{str(directory / WEIGHTS)!r} is corrupted ({type(e).__name__}: {e})") from None
        model = cls(width)
        try:
            model.load_state_dict(state)
        except RuntimeError as e:
            raise CiganError(f"{str(directory / WEIGHTS)!r} does not match width {width} ({e})") from None
        model.eval()
        model.meta = info.get("meta", {})
        return model


def _t(x: Tensor | np.ndarray) -> Tensor:
    return x.float() if isinstance(x, Tensor) else torch.as_tensor(np.asarray(x, dtype=np.float32))


# ---------------------------------------------------------------------------------------------- data
class RopeData(Protocol):
    frames: np.ndarray
    run: np.ndarray
    step: np.ndarray

    def pairs(self, k: int = 1, *, moved_only: bool = False) -> np.ndarray: ...


def split_runs(run: np.ndarray, held_out: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train run ids, held-out run ids), a random split of the distinct runs; ≥ 1 held out if held_out > 0."""
    runs = np.unique(run)
    rng = np.random.default_rng(seed)
    rng.shuffle(runs)
    n_out = int(round(held_out * len(runs)))
    if held_out > 0:
        n_out = min(max(n_out, 1), len(runs) - 1)
    return np.sort(runs[n_out:]), np.sort(runs[:n_out])


class PairSampler:
    """Labelled pairs (o, o', y) of the runs `runs` of `data`: positives one poke apart (moved only), negatives of
    the kinds in `shares`. Frame indices only (no image copies) until a batch is drawn."""

    def __init__(self, data: RopeData, runs: np.ndarray, *, far_min: int = 4, shares: dict[str, float] | None = None
                 ) -> None:
        self.frames = as_images(_t(data.frames), "frames")[:, 0]
        run, step = np.asarray(data.run), np.asarray(data.step)
        keep = np.isin(run, runs)
        self.idx = np.flatnonzero(keep)  # frames of these runs
        if len(np.unique(run[keep])) < 2:
            raise CiganError("the classifier needs at least two runs on each side of the split")
        pos = np.asarray(data.pairs(1, moved_only=True))
        self.pos = pos[keep[pos[:, 0]]] if len(pos) else pos
        if len(self.pos) == 0:
            raise CiganError("no one-poke (moved) pairs in these runs")
        self.run, self.step, self.far_min = run, step, far_min
        self.shares = shares or dict(zip(NEGATIVE_KINDS, (0.4, 0.25, 0.2, 0.15)))
        # same-run frames at least far_min apart: for each frame, the frames of its run
        order = self.idx[np.lexsort((step[self.idx], run[self.idx]))]
        self._order = order
        r = run[order]
        starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
        self._run_start = dict(zip(r[starts].tolist(), starts.tolist()))
        self._run_len = dict(zip(r[starts].tolist(), np.diff(np.r_[starts, len(r)]).tolist()))
        self._pos_in_run = np.empty(len(run), dtype=np.int64)
        for rid, s0 in self._run_start.items():
            self._pos_in_run[order[s0:s0 + self._run_len[rid]]] = np.arange(self._run_len[rid])

    def different_runs(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        i = rng.choice(self.idx, n)
        j = rng.choice(self.idx, n)
        same = self.run[i] == self.run[j]
        while same.any():
            j[same] = rng.choice(self.idx, int(same.sum()))
            same = self.run[i] == self.run[j]
        return i, j

    def same_run(self, n: int, k_min: int, rng: np.random.Generator, k_max: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """n pairs (i, j) of one run with k_min ≤ |pokes between| ≤ k_max (None: any); runs too short are skipped."""
        ok = [rid for rid, ln in self._run_len.items() if ln > k_min]
        if not ok:
            raise CiganError(f"no run has more than {k_min} frames")
        rids = rng.choice(ok, n)
        i, j = np.empty(n, np.int64), np.empty(n, np.int64)
        for t, rid in enumerate(rids):
            ln, s0 = self._run_len[rid], self._run_start[rid]
            hi = ln - 1 if k_max is None else min(k_max, ln - 1)
            k = rng.integers(k_min, hi + 1)
            a = rng.integers(0, ln - k)
            if rng.random() < 0.5:
                i[t], j[t] = self._order[s0 + a], self._order[s0 + a + k]
            else:
                i[t], j[t] = self._order[s0 + a + k], self._order[s0 + a]
        return i, j

    def batch(self, n: int, rng: np.random.Generator) -> tuple[Tensor, Tensor, Tensor]:
        """(o, o', y): n // 2 positives (either order? no: forward in time) and n - n // 2 negatives."""
        n_pos = n // 2
        n_neg = n - n_pos
        p = self.pos[rng.integers(0, len(self.pos), n_pos)]
        o, o2 = [self.frames[p[:, 0]]], [self.frames[p[:, 1]]]
        counts = rng.multinomial(n_neg, [self.shares[k] for k in NEGATIVE_KINDS])
        for kind, c in zip(NEGATIVE_KINDS, counts):
            if c == 0:
                continue
            if kind == "runs":
                i, j = self.different_runs(c, rng)
                a, b = self.frames[i], self.frames[j]
            elif kind == "far":
                i, j = self.same_run(c, self.far_min, rng)
                a, b = self.frames[i], self.frames[j]
            elif kind == "crossfade":
                i, j = self.different_runs(c, rng) if rng.random() < 0.5 else self.same_run(c, 2, rng)
                fa, fb = self.frames[i], self.frames[j]
                alpha = torch.as_tensor(rng.uniform(0, 0.9, c), dtype=torch.float32)[:, None, None]
                step = torch.as_tensor(rng.uniform(0.05, 0.35, c), dtype=torch.float32)[:, None, None]
                beta = (alpha + step).clamp(max=1.0)
                real_first = torch.as_tensor(rng.random(c) < 0.3)[:, None, None]
                alpha = torch.where(real_first, torch.zeros_like(alpha), alpha)
                a = (1 - alpha) * fa + alpha * fb
                b = (1 - beta) * fa + beta * fb
            else:  # static: a frame with itself, or with a slightly noised copy
                i = rng.choice(self.idx, c)
                a = self.frames[i]
                noise = torch.as_tensor(rng.normal(0, 1, a.shape), dtype=torch.float32)
                amp = torch.as_tensor(rng.uniform(0, 0.05, c) * (rng.random(c) < 0.5), dtype=torch.float32)
                b = (a + amp[:, None, None] * noise).clamp(-1, 1)
            if rng.random() < 0.5:
                a, b = b, a
            o.append(a)
            o2.append(b)
        y = torch.cat([torch.ones(n_pos), torch.zeros(n_neg)])
        return torch.cat(o), torch.cat(o2), y


# ---------------------------------------------------------------------------------------------- training
def _recalibrate_bn(model: CausalClassifier, sampler: PairSampler, rng: np.random.Generator, batches: int = 20,
                    n: int = 128) -> None:
    """Re-estimate the BN running statistics as a plain average over mixed batches (train-mode forward only)."""
    bns = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    old = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None
    model.train()
    with torch.no_grad():
        for _ in range(batches):
            o, o2, _ = sampler.batch(n, rng)
            model(o, o2)
    for m, mom in zip(bns, old):
        m.momentum = mom
    model.eval()


def train_classifier(data: RopeData, config: ClassifierConfig | None = None, *, progress: bool = False,
                     log_every: int = 100) -> tuple[CausalClassifier, dict]:
    """Train on the training runs of `data`; returns (classifier in eval mode, report) where the report holds the
    split, the loss history, `held_out_accuracy` and `score_vs_distance` on the held-out runs."""
    config = (config or ClassifierConfig()).validate()
    train_runs, test_runs = split_runs(np.asarray(data.run), config.held_out, config.seed)
    tr = PairSampler(data, train_runs, far_min=config.far_min, shares=config.shares)
    rng = np.random.default_rng(config.seed)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.num_threads)
    torch.manual_seed(config.seed)
    model = CausalClassifier(config.width)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, betas=(0.5, 0.999))
    hist: dict[str, list[float]] = {"iteration": [], "loss": [], "accuracy": []}
    acc_loss, acc_acc, n_acc = 0.0, 0.0, 0
    try:
        model.train()
        for it in range(config.iterations):
            o, o2, y = tr.batch(config.batch, rng)
            perm = torch.as_tensor(rng.permutation(len(y)))
            logits = model(o[perm], o2[perm])
            loss = F.binary_cross_entropy_with_logits(logits, y[perm])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            acc_loss += float(loss.detach())
            acc_acc += float(((logits > 0).float() == y[perm]).float().mean())
            n_acc += 1
            if (it + 1) % log_every == 0 or it + 1 == config.iterations:
                hist["iteration"].append(it + 1)
                hist["loss"].append(acc_loss / n_acc)
                hist["accuracy"].append(acc_acc / n_acc)
                if progress:
                    print(f"classifier {it + 1}/{config.iterations}: loss {acc_loss / n_acc:.4f} "
                          f"train acc {acc_acc / n_acc:.3f}", flush=True)
                acc_loss, acc_acc, n_acc = 0.0, 0.0, 0
        _recalibrate_bn(model, tr, rng)
        report = {"config": asdict(config), "train_runs": train_runs.tolist(), "held_out_runs": test_runs.tolist(),
                  "history": hist}
        if len(test_runs) >= 2:
            te = PairSampler(data, test_runs, far_min=config.far_min, shares=config.shares)
            report["held_out"] = held_out_accuracy(model, te, seed=config.seed + 1)
            report["score_vs_pokes"] = score_vs_distance(model, te, seed=config.seed + 2)
        report["train"] = held_out_accuracy(model, tr, seed=config.seed + 3)
    finally:
        torch.set_num_threads(old_threads)
    return model, report


def held_out_accuracy(model: CausalClassifier, sampler: PairSampler, *, n: int = 2048, seed: int = 0) -> dict:
    """Accuracy (threshold 0.5, eval mode) on n fresh labelled pairs of the sampler's runs: overall (the training
    mixture), positives only, each negative kind alone, and the paper's task (positives vs different runs)."""
    rng = np.random.default_rng(seed)
    o, o2, y = sampler.batch(n, rng)
    sc = model.pair_scores(o, o2)
    pred = sc > 0.5
    out = {"accuracy": float((pred == y.numpy().astype(bool)).mean()), "positives": float(pred[y.numpy() == 1].mean())}
    for kind in NEGATIVE_KINDS:
        one = PairSampler.__new__(PairSampler)
        one.__dict__.update(sampler.__dict__)
        one.shares = {k: float(k == kind) for k in NEGATIVE_KINDS}
        a, b, yy = one.batch(n // 2, rng)
        s = model.pair_scores(a[yy == 0], b[yy == 0])
        out[f"negatives_{kind}"] = float((s <= 0.5).mean())
    out["paper_task"] = 0.5 * (out["positives"] + out["negatives_runs"])
    return out


def score_vs_distance(model: CausalClassifier, sampler: PairSampler, *, ks: tuple[int, ...] = (1, 2, 4, 8, 16),
                      n: int = 512, seed: int = 0) -> dict[str, float]:
    """Mean score of held-out pairs k pokes apart (forward in time, misses included for k > 1; k = 1 moved only)
    and of pairs from different runs. It should fall as k grows."""
    rng = np.random.default_rng(seed)
    out: dict[str, float] = {}
    for k in ks:
        if k == 1:
            p = sampler.pos[rng.integers(0, len(sampler.pos), n)]
            i, j = p[:, 0], p[:, 1]
        else:
            try:
                i, j = sampler.same_run(n, k, rng, k_max=k)
            except CiganError:
                continue
            swap = sampler.step[i] > sampler.step[j]
            i, j = np.where(swap, j, i), np.where(swap, i, j)
        out[str(k)] = float(model.pair_scores(sampler.frames[i], sampler.frames[j]).mean())
    i, j = sampler.different_runs(n, rng)
    out["different_runs"] = float(model.pair_scores(sampler.frames[i], sampler.frames[j]).mean())
    return out


def config_from_dict(d: dict) -> ClassifierConfig:
    known = {f.name for f in fields(ClassifierConfig)}
    return ClassifierConfig(**{k: v for k, v in d.items() if k in known}).validate()
