"""What the explorer offers: its domains, the Causal InfoGAN checkpoints found on disk, each domain's methods, and
what the panel calls them.

Method ids: "kmeans", "temporal-kmeans", "spectral" (the clustering baselines), "replay-graph" (the no-learning
reference) and "cigan:LABEL" for a checkpoint folder (any folder holding `config.json` + `model.safetensors`) found
under `assets/` or the user's `--runs` folder, LABEL its path from the repository root (or its absolute path).

Domains and methods are looked up by name among those offered (`domain_names`: the shipped ones and those given on
the command line; `methods(domain)`): a name a client sends is never parsed as a path, so a tab can only open what
the server itself listed (see explorer.security).
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path

from cigan.domains import ASSETS, PAPER_DOMAINS, PlanarDomain, make_domain
from cigan.errors import CiganError
from cigan.names import BASELINES, DATA_REFERENCES, METHODS
from explorer.scores import REPO, Score, load_scores

__all__ = ["ASSETS", "CIGAN_PREFIX", "Catalogue", "Checkpoint", "discover_checkpoints", "shipped_domains"]

DEFAULT_CLUSTERS = 64
CIGAN_PREFIX = "cigan:"


def shipped_domains() -> list[str]:
    """The paper's domains and every maze shipped in assets/mazes."""
    mazes = sorted(p.stem for p in (ASSETS / "mazes").glob("*.txt"))
    return [*PAPER_DOMAINS, *(f"maze:{m}" for m in mazes)]


@dataclass(frozen=True)
class Checkpoint:
    path: Path
    domain: str
    """The domain named in its config.json."""
    label: str


def checkpoint_label(folder: Path) -> str:
    """A checkpoint folder's label: its path from the repository root, else its absolute path."""
    try:
        return str(folder.relative_to(REPO))
    except ValueError:
        return str(folder)


def discover_checkpoints(roots: list[Path]) -> list[Checkpoint]:
    """Every folder under `roots` holding config.json + model.safetensors (unreadable configs are skipped)."""
    found: dict[Path, Checkpoint] = {}
    for root in roots:
        if not root.is_dir():
            continue
        for cfg in sorted(root.rglob("config.json")):
            folder = cfg.parent.resolve()
            if folder in found or not (folder / "model.safetensors").is_file():
                continue
            try:
                domain = str(json.loads(cfg.read_text())["domain"])
            except (OSError, ValueError, KeyError, TypeError):
                continue
            found[folder] = Checkpoint(folder, domain, checkpoint_label(folder))
    return list(found.values())


class Catalogue:
    """The offered domains (each made once), checkpoints and methods, and the panel's names and scores for them
    (thread-safe)."""

    def __init__(self, *, runs: Path | None = None, n_clusters: int | None = None,
                 extra_domains: list[str] | None = None) -> None:
        self.n_clusters = n_clusters
        self.scores: dict[tuple[str, str], Score] = load_scores()
        self.checkpoints = discover_checkpoints([ASSETS] + ([runs] if runs is not None else []))
        self.domain_names = shipped_domains() + [d for d in (extra_domains or []) if d not in shipped_domains()]
        self._lock = threading.Lock()
        self._domains: dict[str, PlanarDomain] = {}

    def domain(self, name: str) -> PlanarDomain:
        """One of the offered domains (`domain_names`), made once; any other name is refused unopened."""
        if name not in self.domain_names:
            raise CiganError(f"domain {str(name)[:200]!r} is not offered by this explorer; expected one of "
                             f"{', '.join(self.domain_names)}")
        with self._lock:
            if name not in self._domains:
                self._domains[name] = make_domain(name)
            return self._domains[name]

    def made_domains(self) -> list[str]:
        """The names of the domains made so far."""
        with self._lock:
            return list(self._domains)

    def add_checkpoint(self, folder: Path, domain_name: str) -> str:
        """Register a checkpoint saved while the explorer runs (panel training); returns its method id."""
        folder = Path(folder).resolve()
        label = checkpoint_label(folder)
        with self._lock:
            if all(c.path != folder for c in self.checkpoints):
                self.checkpoints.append(Checkpoint(folder, domain_name, label))
        return CIGAN_PREFIX + label

    def checkpoint(self, label: str) -> Checkpoint:
        """The checkpoint registered under `label` (CiganError naming those found when there is none)."""
        match = [c for c in self.checkpoints if c.label == label]
        if not match:
            raise CiganError(f"no Causal InfoGAN checkpoint {label!r} (found: "
                             f"{', '.join(c.label for c in self.checkpoints) or 'none'})")
        return match[0]

    def methods(self, domain_name: str) -> list[str]:
        """Causal InfoGAN checkpoints of this domain first, then the baselines, then the replay graph."""
        return ([CIGAN_PREFIX + c.label for c in self.checkpoints if c.domain == domain_name] + list(BASELINES)
                + list(DATA_REFERENCES))

    def default_pair(self, domain_name: str) -> tuple[str, str]:
        """(left, right): Causal InfoGAN beside K-means when a checkpoint exists, else K-means beside temporal
        K-means."""
        m = self.methods(domain_name)
        return (m[0], "kmeans") if m[0].startswith(CIGAN_PREFIX) else ("kmeans", "temporal-kmeans")

    def label(self, method: str, domain_name: str | None = None) -> str:
        """What the panel calls a method: the checkpoint's folder name, or the method's label with its k."""
        if method.startswith(CIGAN_PREFIX):
            return f"Causal InfoGAN ({Path(method[len(CIGAN_PREFIX):]).name})"
        k = self.clusters(domain_name, method) if domain_name and method in BASELINES else None
        label = METHODS[method].label if method in METHODS else method
        return label + ("" if k is None else f" (k={k})")

    def clusters(self, domain_name: str, method: str) -> int:
        """A baseline's number of clusters: the one given, else the one chosen on dev, else 64."""
        if self.n_clusters is not None:
            return self.n_clusters
        s = self.scores.get((domain_name, method))
        return int(s.selected.get("n_clusters", DEFAULT_CLUSTERS)) if s else DEFAULT_CLUSTERS

    def score(self, domain_name: str, method: str) -> Score | None:
        return self.scores.get((domain_name, "cigan" if method.startswith(CIGAN_PREFIX) else method))
