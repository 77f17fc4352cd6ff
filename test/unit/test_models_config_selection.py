"""Model families from models.yaml (``models/config.py``) and k-fold model selection
with restarts (``models/selection.py``).

Tests whose comment starts with ``Regression:`` guard bugs these tests found (now fixed).
"""
from __future__ import annotations

import itertools
import logging
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from sklearn.exceptions import NotFittedError

from smach_introspection.models.config import (
    DEFAULT_CONFIG,
    ModelsConfig,
    SelectionConfig,
    load_model_config,
)
from smach_introspection.models.gaussian_hmm import GaussianHMM
from smach_introspection.models.selection import FitResult, ModelSelection
from smach_introspection.models.sticky_hdp import StickyHDPHMM, StickyHDPVARHMM
from smach_introspection.models.synthetic import SwitchingVAR

REPO = Path(__file__).resolve().parents[2]
CLASSES = {"hmm": GaussianHMM, "shdp": StickyHDPHMM, "shdp-var": StickyHDPVARHMM}


# --- the repository's config/models.yaml ------------------------------------------------
def _raw_repo_config():
    return yaml.safe_load((REPO / "config" / "models.yaml").read_text(encoding="utf-8"))


def test_default_config_is_the_repositorys_models_yaml():
    assert DEFAULT_CONFIG == REPO / "config" / "models.yaml"
    assert DEFAULT_CONFIG.is_file()


def test_repo_config_has_the_three_families_with_their_classes():
    config = load_model_config()
    assert isinstance(config, ModelsConfig)
    assert set(CLASSES) <= set(config.families)
    for family, cls in CLASSES.items():
        assert config.families[family][0] is cls, family


def test_repo_config_parameters_are_those_of_the_file():
    config = load_model_config()
    raw = _raw_repo_config()
    for family, entry in raw["families"].items():
        expected = {key: tuple(value) if isinstance(value, list) else value
                    for key, value in entry.items() if key != "class"}
        assert config.families[family][1] == expected, family
    assert config.selection == SelectionConfig(**raw["selection"])
    assert load_model_config(REPO / "config" / "models.yaml") == config


def test_make_applies_overrides_and_returns_an_unfitted_estimator():
    config = load_model_config()
    _, params = config.families["shdp-var"]
    model = config.make("shdp-var", n_iter=5)
    assert type(model) is StickyHDPVARHMM
    assert model.n_iter == 5
    assert params["n_iter"] != 5  # the override changed something
    for key, value in params.items():
        if key != "n_iter":
            assert model.get_params()[key] == value, key
    assert not hasattr(model, "emissions_")
    with pytest.raises(NotFittedError):
        model.score(np.zeros((10, 3)))
    # the override does not stick to the family, and each call is a new estimator
    again = config.make("shdp-var")
    assert again.n_iter == params["n_iter"] and again is not model
    assert config.families["shdp-var"][1]["n_iter"] == params["n_iter"]


def test_a_made_estimator_can_be_fitted():
    seqs, _ = SwitchingVAR.random(n_modes=2, n_features=3, seed=0).sample_many(3, 60, seed=1)
    model = load_model_config().make("shdp-var", n_iter=5, n_states=3, random_state=0)
    model.fit(seqs)
    assert model.n_states_ == 3 and np.isfinite(model.score(seqs))


def test_make_unknown_family_names_the_known_ones():
    config = load_model_config()
    with pytest.raises(KeyError, match=r"unknown model family 'shdp_var' \(configured: "
                                       r"\[.*'hmm'.*'shdp'.*'shdp-var'.*\]\)"):
        config.make("shdp_var")


# --- errors from a models.yaml ----------------------------------------------------------
@pytest.fixture
def write(tmp_path):
    def write_yaml(text: str) -> Path:
        path = tmp_path / "models.yaml"
        path.write_text(text, encoding="utf-8")
        return path
    return write_yaml


def _file(path: Path) -> str:
    return re.escape(str(path))


def test_invalid_yaml(write):
    path = write("families: [\n  hmm: {\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: invalid YAML"):
        load_model_config(path)


def test_top_level_list(write):
    path = write("- hmm\n- shdp\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: expected a mapping at the top"):
        load_model_config(path)


def test_unknown_section(write):
    path = write("familes:\n  hmm:\n    class: GaussianHMM\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: unknown sections \['familes'\]"):
        load_model_config(path)


@pytest.mark.parametrize("entry", ["\n    n_states: 3", " GaussianHMM", " null"])
def test_family_without_class(write, entry):
    path = write(f"families:\n  base:{entry}\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: families\.base: needs a 'class' "
                                         r"\(\['GaussianHMM'"):
        load_model_config(path)


def test_unknown_class(write):
    path = write("families:\n  base:\n    class: GausianHMM\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: families\.base: unknown class "
                                         r"'GausianHMM' \(known: \['GaussianHMM'"):
        load_model_config(path)


def test_unknown_parameter_names_file_family_and_parameter(write):
    path = write("families:\n  shdp:\n    class: StickyHDPHMM\n    kapa: 50.0\n")
    with pytest.raises(ValueError) as caught:
        load_model_config(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: families.shdp: unknown parameters ['kapa'] for "
                              f"StickyHDPHMM")
    assert "'kappa'" in message  # the known ones are listed, so the typo is obvious


def test_a_parameter_of_another_class_is_unknown(write):
    path = write("families:\n  hmm:\n    class: GaussianHMM\n    order: 2\n")
    with pytest.raises(ValueError, match=r"families\.hmm: unknown parameters \['order'\] "
                                         r"for GaussianHMM"):
        load_model_config(path)


@pytest.mark.parametrize("cls", ["StickyHDPHMM", "StickyHDPVARHMM", "GaussianHMM"])
def test_invalid_value(write, cls):
    # Regression (GaussianHMM): config.py validates values only through the class's _validate,
    # which GaussianHMM does not have, so `n_states: 0` for a GaussianHMM family loads
    # fine and only fails later in fit(), without naming the file or the family.
    path = write(f"families:\n  fam:\n    class: {cls}\n    n_states: 0\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: families\.fam: n_states must be "
                                         r"a positive integer, got 0"):
        load_model_config(path)


def test_invalid_var_order(write):
    # Regression: StickyHDPHMM._validate (sticky_hdp.py) does not check the VAR order (that is
    # done by _ar_order, only at fit time), so `order: 0` for a StickyHDPVARHMM family
    # is accepted by load_model_config and fails only in fit().
    path = write("families:\n  var:\n    class: StickyHDPVARHMM\n    order: 0\n")
    with pytest.raises(ValueError, match=rf"{_file(path)}: families\.var: order must be"):
        load_model_config(path)


def test_invalid_burn_in_names_the_family(write):
    path = write("families:\n  s:\n    class: StickyHDPHMM\n    n_iter: 10\n    burn_in: 10\n")
    with pytest.raises(ValueError, match=r"families\.s: burn_in must be in \[0, n_iter\)"):
        load_model_config(path)


def test_families_must_be_a_mapping(write):
    # Regression: config.py load_model_config calls raw.get("families").items(): a list of
    # families raises AttributeError ('list' object has no attribute 'items') instead
    # of a ValueError naming the file.
    path = write("families:\n  - hmm\n  - shdp\n")
    with pytest.raises(ValueError, match=_file(path)):
        load_model_config(path)


@pytest.mark.parametrize("section, pattern", [
    ("n_folds: 1", r"n_folds >= 2"),
    ("n_restarts: 0", r"n_restarts >= 1"),
    ("nfolds: 3", r"selection: .*nfolds"),
])
def test_invalid_selection(write, section, pattern):
    path = write(f"selection:\n  {section}\n")
    with pytest.raises(ValueError, match=pattern):
        load_model_config(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(FileNotFoundError, match=rf"model config {_file(path)} does not exist"):
        load_model_config(path)


def test_empty_file_gives_no_families_and_default_selection(write):
    config = load_model_config(write("# nothing yet\n"))
    assert config.families == {}
    assert config.selection == SelectionConfig(n_folds=3, n_restarts=3, n_jobs=1)


def test_prior_lists_become_tuples(write):
    path = write("families:\n  s:\n    class: StickyHDPVARHMM\n    order: 2\n"
                 "    alpha_kappa_prior: [2.0, 0.5]\n    gamma_prior: [3.0, 0.1]\n"
                 "    rho_prior: [5, 1]\n    kappa: null\n"
                 "selection:\n  n_folds: 4\n  n_restarts: 1\n  n_jobs: 2\n")
    config = load_model_config(path)
    cls, params = config.families["s"]
    assert cls is StickyHDPVARHMM
    assert params == {"order": 2, "alpha_kappa_prior": (2.0, 0.5), "gamma_prior": (3.0, 0.1),
                      "rho_prior": (5, 1), "kappa": None}
    model = config.make("s")
    for key in ("alpha_kappa_prior", "gamma_prior", "rho_prior"):
        assert isinstance(getattr(model, key), tuple), key
    assert config.selection == SelectionConfig(n_folds=4, n_restarts=1, n_jobs=2)


# --- model selection --------------------------------------------------------------------
@pytest.fixture(scope="module")
def var_data():
    seqs, _ = SwitchingVAR.random(n_modes=2, n_features=3, seed=0).sample_many(4, 100, seed=1)
    return seqs


def _candidates():
    return {"hmm": GaussianHMM(n_states=3), "shdp-var": StickyHDPVARHMM(n_iter=30)}


def _run(data, n_jobs=1, random_state=0, candidates=None, n_folds=2, n_restarts=2):
    return ModelSelection(candidates or _candidates(), n_folds=n_folds, n_restarts=n_restarts,
                          n_jobs=n_jobs, random_state=random_state).fit(data)


@pytest.fixture(scope="module")
def selection(var_data):
    return _run(var_data)


def _summary(results):
    return [(r.candidate, r.fold, r.restart, r.seed, r.heldout_per_sample, r.error)
            for r in results]


def test_selection_picks_the_var_model_on_autoregressive_data(selection):
    assert selection.best_candidate_ == "shdp-var"
    assert selection.scores_["shdp-var"] > selection.scores_["hmm"]
    for name in ("hmm", "shdp-var"):
        mean = np.mean([r.heldout_per_sample for r in selection.results_
                        if r.candidate == name])
        assert selection.scores_[name] == pytest.approx(mean, rel=1e-12), name


def test_results_hold_every_candidate_fold_and_restart_with_distinct_seeds(selection):
    results = selection.results_
    assert len(results) == 2 * 2 * 2
    assert all(isinstance(r, FitResult) for r in results)
    assert {(r.candidate, r.fold, r.restart) for r in results} == set(
        itertools.product(["hmm", "shdp-var"], [0, 1], [0, 1]))
    assert len({r.seed for r in results}) == len(results)
    assert all(0 <= r.seed < 2**31 for r in results)
    assert all(r.error is None and np.isfinite(r.heldout_per_sample) for r in results)
    assert all(r.train_seconds > 0 for r in results)


def test_best_estimator_is_the_best_fit_of_the_winner(selection, var_data):
    best = selection.best_result_
    assert best.candidate == "shdp-var"
    assert best.heldout_per_sample == max(r.heldout_per_sample for r in selection.results_
                                          if r.candidate == "shdp-var")
    model = selection.best_estimator_
    assert type(model) is StickyHDPVARHMM and model.n_iter == 30
    assert hasattr(model, "emissions_") and len(model.loglik_trace_) == 30
    assert model.random_state == best.seed  # the fit of that result, with its seed
    # its held-out score is that of the result: exactly one half of the sequences (in
    # order, as a KFold test set) gives that score, the other half was trained on
    matches = [test for test in itertools.combinations(range(len(var_data)), 2)
               if model.score_per_sample([var_data[i] for i in test])
               == best.heldout_per_sample]
    assert len(matches) == 1
    # the candidates themselves are left unfitted (each fit is on a clone)
    assert selection.best_estimator_ is not selection.candidates["shdp-var"]
    assert not hasattr(selection.candidates["shdp-var"], "emissions_")


def test_parallel_and_serial_runs_are_identical(selection, var_data):
    parallel = _run(var_data, n_jobs=2)
    assert _summary(parallel.results_) == _summary(selection.results_)
    assert parallel.scores_ == selection.scores_
    assert parallel.best_candidate_ == selection.best_candidate_
    np.testing.assert_array_equal(parallel.best_estimator_.transmat_,
                                  selection.best_estimator_.transmat_)


def _cheap():
    return GaussianHMM(n_states=2, n_iter=5)


def test_same_random_state_same_results_different_one_different_seeds(var_data):
    first = _run(var_data, candidates={"g": _cheap()}, random_state=7)
    again = _run(var_data, candidates={"g": _cheap()}, random_state=7)
    other = _run(var_data, candidates={"g": _cheap()}, random_state=8)
    assert _summary(first.results_) == _summary(again.results_)
    seeds, other_seeds = [r.seed for r in first.results_], [r.seed for r in other.results_]
    assert seeds != other_seeds
    assert not set(seeds) & set(other_seeds)


def test_generator_random_state_is_reproducible(var_data):
    first = _run(var_data, candidates={"g": _cheap()}, random_state=np.random.default_rng(3))
    again = _run(var_data, candidates={"g": _cheap()}, random_state=np.random.default_rng(3))
    assert _summary(first.results_) == _summary(again.results_)


def test_a_single_estimator_is_a_candidate_named_after_its_class(var_data):
    result = _run(var_data, candidates=_cheap(), n_restarts=1)
    assert result.best_candidate_ == "GaussianHMM"
    assert {r.candidate for r in result.results_} == {"GaussianHMM"}
    assert type(result.best_estimator_) is GaussianHMM


@pytest.mark.parametrize("sequences", ["one array", "list of one"])
def test_fewer_than_two_sequences(var_data, sequences):
    data = var_data[0] if sequences == "one array" else [var_data[0]]
    with pytest.raises(ValueError, match="at least 2 sequences, got 1"):
        ModelSelection(_cheap(), random_state=0).fit(data)


@pytest.mark.parametrize("kwargs", [{"n_folds": 1}, {"n_restarts": 0}])
def test_invalid_folds_or_restarts(var_data, kwargs):
    with pytest.raises(ValueError, match="n_folds >= 2 and n_restarts >= 1"):
        ModelSelection(_cheap(), random_state=0, **kwargs).fit(var_data)


def test_no_candidates(var_data):
    with pytest.raises(ValueError, match="no candidate models"):
        ModelSelection({}, random_state=0).fit(var_data)


def test_more_folds_than_sequences_is_clipped(var_data):
    result = _run(var_data[:3], candidates={"g": _cheap()}, n_folds=10, n_restarts=2)
    assert len(result.results_) == 3 * 2
    assert {r.fold for r in result.results_} == {0, 1, 2}
    for fold in range(3):  # leave-one-out: 3 folds of n_restarts fits each
        runs = [r for r in result.results_ if r.fold == fold]
        assert len(runs) == 2 and all(r.error is None for r in runs)


class FlakyHMM(GaussianHMM):
    """A GaussianHMM whose fit raises ValueError for the seeds in ``fail_seeds`` (or
    for every seed if it is "all")."""

    def __init__(self, n_states: int = 2, covariance_type: str = "full", n_iter: int = 5,
                 tol: float = 1e-3, min_covar: float = 1e-3, random_state=None,
                 fail_seeds=()):
        super().__init__(n_states=n_states, covariance_type=covariance_type, n_iter=n_iter,
                         tol=tol, min_covar=min_covar, random_state=random_state)
        self.fail_seeds = fail_seeds

    def fit(self, sequences, y=None):
        if self.fail_seeds == "all" or self.random_state in self.fail_seeds:
            raise ValueError(f"planned failure at seed {self.random_state}")
        return super().fit(sequences, y)


def test_failed_fits_are_recorded_and_skipped(var_data, caplog):
    clean = _run(var_data, candidates={"flaky": FlakyHMM()}, random_state=5)
    assert all(r.error is None for r in clean.results_)
    seeds = [r.seed for r in clean.results_]
    failing = (seeds[0], seeds[3])

    with caplog.at_level(logging.WARNING, logger="smach_introspection.models.selection"):
        result = _run(var_data, candidates={"flaky": FlakyHMM(fail_seeds=failing)},
                      random_state=5)
    assert [r.seed for r in result.results_] == seeds  # the same fits were attempted
    for r, c in zip(result.results_, clean.results_):
        if r.seed in failing:
            assert r.error == f"ValueError: planned failure at seed {r.seed}"
            assert r.heldout_per_sample == -np.inf
        else:
            assert r.error is None and r.heldout_per_sample == c.heldout_per_sample
    ok = [r.heldout_per_sample for r in result.results_ if r.error is None]
    assert result.scores_["flaky"] == pytest.approx(np.mean(ok), rel=1e-12)
    assert result.best_result_.error is None
    assert result.best_result_.heldout_per_sample == max(ok)
    assert result.best_estimator_.random_state == result.best_result_.seed
    warned = [rec.getMessage() for rec in caplog.records if rec.levelno == logging.WARNING]
    assert len(warned) == 2 and all("planned failure" in message for message in warned)


def test_a_candidate_that_always_fails_loses(var_data):
    result = _run(var_data, candidates={"broken": FlakyHMM(fail_seeds="all"),
                                        "good": FlakyHMM()}, random_state=0)
    assert result.scores_["broken"] == -np.inf
    assert result.best_candidate_ == "good"
    assert all(r.error for r in result.results_ if r.candidate == "broken")


def test_every_fit_failing_raises_the_first_error(var_data):
    first_seed = _run(var_data, candidates={"flaky": FlakyHMM()}, random_state=9).results_[0].seed
    with pytest.raises(RuntimeError, match=rf"every fit failed; first error: ValueError: "
                                           rf"planned failure at seed {first_seed}$"):
        _run(var_data, candidates={"flaky": FlakyHMM(fail_seeds="all")}, random_state=9)
