"""Model families from ``config/models.yaml``: which estimator class and which
hyper-parameters, overridable per experiment. Unknown classes or parameters are an
error naming the file and key, not a silently ignored typo."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .base import HMMBase
from .gaussian_hmm import GaussianHMM
from .sticky_hdp import StickyHDPHMM, StickyHDPVARHMM

DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "config" / "models.yaml"
ESTIMATORS: dict[str, type[HMMBase]] = {
    cls.__name__: cls for cls in (GaussianHMM, StickyHDPHMM, StickyHDPVARHMM)}
_TUPLE_PARAMS = ("alpha_kappa_prior", "gamma_prior", "rho_prior")


@dataclass
class SelectionConfig:
    n_folds: int = 3
    n_restarts: int = 3
    n_jobs: int = 1

    def __post_init__(self) -> None:
        if self.n_folds < 2 or self.n_restarts < 1:
            raise ValueError(f"selection needs n_folds >= 2 and n_restarts >= 1, got "
                             f"{self.n_folds} and {self.n_restarts}")


@dataclass
class ModelsConfig:
    families: dict[str, tuple[type[HMMBase], dict[str, Any]]] = field(default_factory=dict)
    selection: SelectionConfig = field(default_factory=SelectionConfig)

    def make(self, family: str, **overrides) -> HMMBase:
        """A fresh (unfitted) estimator of ``family`` with ``overrides`` applied."""
        if family not in self.families:
            raise KeyError(f"unknown model family {family!r} (configured: "
                           f"{sorted(self.families)})")
        cls, params = self.families[family]
        return cls(**{**params, **overrides})


def load_model_config(path: str | Path | None = None) -> ModelsConfig:
    """Read a models.yaml (default: the package's ``config/models.yaml``)."""
    source = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        raw = yaml.safe_load(source.read_text(encoding="utf-8")) or {}
    except FileNotFoundError:
        raise FileNotFoundError(f"model config {source} does not exist") from None
    except yaml.YAMLError as error:
        raise ValueError(f"{source}: invalid YAML ({error})") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{source}: expected a mapping at the top level")
    unknown = set(raw) - {"families", "selection"}
    if unknown:
        raise ValueError(f"{source}: unknown sections {sorted(unknown)}")
    families = {}
    entries = raw.get("families") or {}
    if not isinstance(entries, dict):
        raise ValueError(f"{source}: 'families' must be a mapping of name -> settings")
    for name, entry in entries.items():
        where = f"{source}: families.{name}"
        if not isinstance(entry, dict) or "class" not in entry:
            raise ValueError(f"{where}: needs a 'class' ({sorted(ESTIMATORS)})")
        params = dict(entry)
        cls = ESTIMATORS.get(params.pop("class"))
        if cls is None:
            raise ValueError(f"{where}: unknown class {entry['class']!r} "
                             f"(known: {sorted(ESTIMATORS)})")
        known = set(cls().get_params())
        bad = sorted(set(params) - known)
        if bad:
            raise ValueError(f"{where}: unknown parameters {bad} for {cls.__name__} "
                             f"(known: {sorted(known)})")
        for key in _TUPLE_PARAMS:
            if isinstance(params.get(key), list):
                params[key] = tuple(params[key])
        validate = getattr(cls(**params), "_validate", None)
        if validate is not None:
            try:
                validate()
            except ValueError as error:
                raise ValueError(f"{where}: {error}") from None
        families[name] = (cls, params)
    settings = raw.get("selection") or {}
    if not isinstance(settings, dict):
        raise ValueError(f"{source}: 'selection' must be a mapping")
    try:
        selection = SelectionConfig(**settings)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{source}: selection: {error}") from None
    return ModelsConfig(families, selection)
