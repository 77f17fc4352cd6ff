"""Saving and loading fitted models (``models/persistence.py``).

A saved model is ``NAME.json`` (class, format version, hyper-parameters, fitted
scalars, sha256 of the arrays) beside ``NAME.npz`` (the arrays, read without pickle).
Round trips must give back the very same model (bit for bit), every kind of damaged
file must raise ModelFileError with a message saying what is wrong, and a save that
fails half-way must never let a mixed model load silently.

Tests whose comment starts with ``Regression:`` guard bugs these tests found (now fixed).
"""
from __future__ import annotations

import hashlib
import io
import json
import os

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

import smach_introspection
from smach_introspection.models import persistence
from smach_introspection.models.base import HMMBase
from smach_introspection.models.emissions import EmissionParams
from smach_introspection.models.gaussian_hmm import GaussianHMM
from smach_introspection.models.persistence import ModelFileError, load_model, save_model
from smach_introspection.models.sticky_hdp import StickyHDPHMM, StickyHDPVARHMM
from smach_introspection.models.synthetic import SwitchingVAR

PROCESS = SwitchingVAR.random(n_modes=2, n_features=3, seed=0)


@pytest.fixture(scope="module")
def data():
    train, _ = PROCESS.sample_many(4, 100, seed=1)
    test, _ = PROCESS.sample_many(2, 60, seed=2)
    return train, test


def _bare_model() -> HMMBase:
    """An HMMBase built by hand. The probabilities are chosen so that normalising them a
    second time changes their last bits (their sum is not exactly 1 in floating point):
    a loader that re-normalises cannot give them back exactly."""
    start = np.array([2.0, 33.0, 7.0]) / 42.0
    trans = np.array([[2.0, 33.0, 7.0], [1.0, 1.0, 1.0], [5.0, 3.0, 2.0]])
    trans /= trans.sum(axis=1, keepdims=True)
    rng = np.random.default_rng(5)
    coef = 0.2 * rng.standard_normal((3, 3, 3 + 1))      # VAR(1), 3 channels, intercept
    covars = np.stack([np.diag(rng.uniform(0.5, 2.0, 3)) for _ in range(3)])
    model = HMMBase()
    model._set_fitted(start, trans, EmissionParams(coef, covars))
    assert model.order_ == 1
    return model


FACTORIES = {
    "gaussian-full": lambda: GaussianHMM(n_states=3, n_iter=20, random_state=0),
    "gaussian-diag": lambda: GaussianHMM(n_states=3, covariance_type="diag", n_iter=20,
                                         random_state=0),
    # kappa=None: learned through rho, so kappa_ is a fitted value, not the parameter
    "shdp": lambda: StickyHDPHMM(n_states=4, n_iter=20, kappa=None, random_state=0),
    "shdp-var1-full": lambda: StickyHDPVARHMM(n_states=4, n_iter=20, random_state=0),
    "shdp-var1-diag": lambda: StickyHDPVARHMM(n_states=4, n_iter=20, covariance_type="diag",
                                              random_state=0),
    "shdp-var2-full": lambda: StickyHDPVARHMM(n_states=4, order=2, n_iter=20,
                                              alpha_kappa_prior=(2.0, 0.5), random_state=0),
    "shdp-var2-diag": lambda: StickyHDPVARHMM(n_states=4, order=2, n_iter=20,
                                              covariance_type="diag", random_state=0),
}


@pytest.fixture(scope="module")
def models(data):
    train, _ = data
    fitted = {name: make().fit(train) for name, make in FACTORIES.items()}
    fitted["bare"] = _bare_model()
    return fitted


FITTED_SCALARS = ("alpha_", "kappa_", "gamma_", "n_active_states_", "train_loglik_",
                  "fit_time_")
TRACES = ("loglik_trace_", "state_occupancy_")


def _filter_run(model, sequence):
    online = model.online_filter()
    return [online.step(sample) for sample in sequence]


# --- round trips ------------------------------------------------------------------------
@pytest.mark.parametrize("name", [*FACTORIES, "bare"])
def test_round_trip_gives_back_the_same_model(models, data, tmp_path, name):
    # Regression: load_model rebuilds the model with HMMBase._set_fitted, which divides
    # startprob/transmat by their sums again (base.py, _set_fitted). Division by a sum
    # that is 1 +- 1 ulp changes the last bits, so the loaded probabilities (and then
    # the scores) are not exactly those saved. It hits fitted models (here the VAR(2)
    # ones) as well as the hand-made "bare" one, whose probabilities are chosen to hit it.
    model = models[name]
    _, test = data
    save_model(model, tmp_path / "model")
    loaded = load_model(tmp_path / "model")

    assert type(loaded) is type(model)
    assert loaded.get_params() == model.get_params()
    assert (loaded.n_features_in_, loaded.order_, loaded.n_states_) == \
        (model.n_features_in_, model.order_, model.n_states_)
    for attr in ("startprob_", "transmat_"):
        assert getattr(loaded, attr).dtype == np.float64
        np.testing.assert_array_equal(getattr(loaded, attr), getattr(model, attr),
                                      err_msg=attr)
    np.testing.assert_array_equal(loaded.emissions_.coef, model.emissions_.coef)
    np.testing.assert_array_equal(loaded.emissions_.covars, model.emissions_.covars)

    np.testing.assert_array_equal(loaded.log_likelihood(test), model.log_likelihood(test))
    assert loaded.score_per_sample(test) == model.score_per_sample(test)
    np.testing.assert_array_equal(loaded.predict_proba(test[0]), model.predict_proba(test[0]))
    logprob, path = model.decode(test[0])
    loaded_logprob, loaded_path = loaded.decode(test[0])
    assert loaded_logprob == logprob
    np.testing.assert_array_equal(loaded_path, path)

    for step, expected in zip(_filter_run(loaded, test[1]), _filter_run(model, test[1]),
                              strict=True):
        assert (step.loglik, step.increment, step.state, step.ready) == \
            (expected.loglik, expected.increment, expected.state, expected.ready)
        np.testing.assert_array_equal(step.probs, expected.probs)

    for attr in FITTED_SCALARS:
        assert hasattr(loaded, attr) == hasattr(model, attr), attr
        if hasattr(model, attr):
            assert getattr(loaded, attr) == getattr(model, attr), attr
            assert type(getattr(loaded, attr)) is type(getattr(model, attr)), attr
    for attr in TRACES:
        assert hasattr(loaded, attr) == hasattr(model, attr), attr
        if hasattr(model, attr):
            np.testing.assert_array_equal(getattr(loaded, attr), getattr(model, attr))


def test_the_models_under_test_are_really_fitted_and_distinct(models):
    sticky = [m for name, m in models.items() if name.startswith("shdp")]
    assert all(hasattr(m, "alpha_") and len(m.loglik_trace_) == 20 for m in sticky)
    assert models["shdp-var2-full"].order_ == 2 and models["shdp"].order_ == 0
    diag = models["shdp-var1-diag"].emissions_.covars
    assert np.all(diag[:, ~np.eye(3, dtype=bool)] == 0)
    assert not np.all(models["shdp-var1-full"].emissions_.covars[:, 0, 1] == 0)


def test_load_does_not_renormalise_the_probabilities(tmp_path):
    # Regression: minimal reproduction of the inexact round trip. startprob = [2, 33, 7] / 42
    # sums to 1 - 1 ulp; _set_fitted (base.py) divides by the sum when the model is
    # built and load_model divides again, so startprob_ changes by up to 2.2e-16.
    model = _bare_model()
    save_model(model, tmp_path / "m")
    loaded = load_model(tmp_path / "m")
    assert np.array_equal(loaded.startprob_, model.startprob_), \
        loaded.startprob_ - model.startprob_
    assert np.array_equal(loaded.transmat_, model.transmat_), \
        loaded.transmat_ - model.transmat_


def test_tuple_parameters_come_back_as_tuples(models, tmp_path):
    save_model(models["shdp-var2-full"], tmp_path / "m")
    loaded = load_model(tmp_path / "m")
    for key in ("alpha_kappa_prior", "gamma_prior", "rho_prior"):
        assert isinstance(getattr(loaded, key), tuple), key
    assert loaded.alpha_kappa_prior == (2.0, 0.5)
    assert loaded.kappa == 50.0 and loaded.order == 2


def test_learned_kappa_round_trips_as_none_with_its_fitted_value(models, tmp_path):
    save_model(models["shdp"], tmp_path / "m")
    loaded = load_model(tmp_path / "m")
    assert loaded.kappa is None
    assert loaded.kappa_ == models["shdp"].kappa_ and loaded.kappa_ > 0


def test_a_model_fitted_with_a_generator_seed_can_be_saved(data, tmp_path):
    train, test = data
    model = StickyHDPVARHMM(n_states=3, n_iter=10,
                            random_state=np.random.default_rng(0)).fit(train)
    json_path = save_model(model, tmp_path / "m")
    assert json.loads(json_path.read_text())["params"]["random_state"] is None
    loaded = load_model(tmp_path / "m")
    assert loaded.random_state is None
    expected = {**model.get_params(), "random_state": None}
    assert loaded.get_params() == expected
    np.testing.assert_array_equal(loaded.transmat_, model.transmat_)
    assert loaded.score(test) == model.score(test)


@pytest.mark.parametrize("given", ["m", "m.json", "m.npz"])
def test_the_path_may_end_in_json_npz_or_neither(models, tmp_path, given):
    json_path = save_model(models["gaussian-full"], tmp_path / given)
    assert json_path == tmp_path / "m.json"
    assert sorted(os.listdir(tmp_path)) == ["m.json", "m.npz"]
    for form in ("m", "m.json", "m.npz", str(tmp_path / "m.json")):
        loaded = load_model(tmp_path / form)
        np.testing.assert_array_equal(loaded.emissions_.coef,
                                      models["gaussian-full"].emissions_.coef)


def test_a_dotted_name_keeps_its_dots(models, tmp_path):
    save_model(models["gaussian-full"], tmp_path / "skill.v2")
    assert sorted(os.listdir(tmp_path)) == ["skill.v2.json", "skill.v2.npz"]
    assert type(load_model(tmp_path / "skill.v2")) is GaussianHMM


def test_save_creates_the_directory(models, tmp_path):
    save_model(models["shdp"], tmp_path / "a" / "b" / "m")
    assert type(load_model(tmp_path / "a" / "b" / "m.json")) is StickyHDPHMM


def test_the_json_is_human_readable(models, tmp_path):
    model = models["shdp-var2-full"]
    json_path = save_model(model, tmp_path / "m")
    text = json_path.read_text(encoding="utf-8")
    assert text.count("\n") > 20 and '\n  "class": "StickyHDPVARHMM"' in text  # indented
    meta = json.loads(text)
    assert meta["format"] == "smach_introspection.model"
    assert meta["version"] == persistence.VERSION == 1
    assert meta["library_version"] == smach_introspection.__version__
    assert meta["class"] == "StickyHDPVARHMM"
    assert (meta["n_features"], meta["order"], meta["n_states"]) == (3, 2, 4)
    assert meta["params"]["n_states"] == 4 and meta["params"]["n_iter"] == 20
    assert meta["params"]["alpha_kappa_prior"] == {"__tuple__": [2.0, 0.5]}
    assert meta["fitted"]["n_active_states_"] == model.n_active_states_
    assert meta["fitted"]["train_loglik_"] == model.train_loglik_
    payload = (tmp_path / "m.npz").read_bytes()
    assert meta["arrays"] == {"file": "m.npz", "sha256": hashlib.sha256(payload).hexdigest()}
    with np.load(io.BytesIO(payload), allow_pickle=False) as arrays:
        assert {"startprob", "transmat", "coef", "covars"} <= set(arrays.files)
        assert arrays["coef"].shape == (4, 3, 3 * 2 + 1)


def test_saving_an_unfitted_model_raises_and_writes_nothing(tmp_path):
    with pytest.raises(NotFittedError, match="not fitted"):
        save_model(StickyHDPVARHMM(), tmp_path / "m")
    with pytest.raises(NotFittedError):
        save_model(HMMBase(), tmp_path / "m")
    assert os.listdir(tmp_path) == []


# --- damaged files ----------------------------------------------------------------------
def _rewrite_meta(json_path, change):
    meta = json.loads(json_path.read_text())
    change(meta)
    json_path.write_text(json.dumps(meta))


def _write_npz(json_path, arrays, **savez_kwargs):
    """Replace the npz beside ``json_path`` by one made of ``arrays`` and patch the
    JSON's checksum to match, so that the loader gets past the checksum."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays, **savez_kwargs)
    _write_npz_bytes(json_path, buffer.getvalue())


def _write_npz_bytes(json_path, payload):
    json_path.with_suffix(".npz").write_bytes(payload)
    _rewrite_meta(json_path, lambda meta: meta["arrays"].__setitem__(
        "sha256", hashlib.sha256(payload).hexdigest()))


def _arrays(json_path):
    with np.load(json_path.with_suffix(".npz"), allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


@pytest.fixture
def saved(models, tmp_path):
    """A good save of a 4-state VAR(1) model: its JSON path."""
    return save_model(models["shdp-var1-full"], tmp_path / "m")


def test_model_file_error_is_a_value_error():
    assert issubclass(ModelFileError, ValueError)


def test_missing_json(tmp_path):
    with pytest.raises(ModelFileError, match=r"m\.json: no such model file"):
        load_model(tmp_path / "m")


@pytest.mark.parametrize("content", [b"{not json", b"", b"\xff\xfe garbage"])
def test_json_that_is_not_json(saved, content):
    saved.write_bytes(content)
    with pytest.raises(ModelFileError, match="not a readable model file"):
        load_model(saved)


@pytest.mark.parametrize("content", ['{"format": "something.else", "version": 1}', "[1, 2]",
                                     '"smach_introspection.model"', "{}"])
def test_json_of_another_format(saved, content):
    saved.write_text(content)
    with pytest.raises(ModelFileError, match=r"not a smach_introspection\.model file|expected a JSON object"):
        load_model(saved)


def test_newer_format_version_says_to_upgrade(saved):
    _rewrite_meta(saved, lambda meta: meta.__setitem__("version", 2))
    with pytest.raises(ModelFileError, match=r"format version 2 is not supported.*upgrade "
                                             r"smach_introspection"):
        load_model(saved)


@pytest.mark.parametrize("version", [0, "1", None])
def test_invalid_format_version(saved, version):
    _rewrite_meta(saved, lambda meta: meta.__setitem__("version", version))
    with pytest.raises(ModelFileError, match="format version"):
        load_model(saved)


def test_unknown_class(saved):
    _rewrite_meta(saved, lambda meta: meta.__setitem__("class", "MysteryHMM"))
    with pytest.raises(ModelFileError, match=r"unknown model class 'MysteryHMM' \(known: "
                                             r".*StickyHDPVARHMM"):
        load_model(saved)


@pytest.mark.parametrize("key", ["params", "n_features", "order", "n_states", "arrays",
                                 "arrays.file"])
def test_missing_keys(saved, key):
    def drop(meta):
        *parents, last = key.split(".")
        node = meta
        for parent in parents:
            node = node[parent]
        del node[last]
    _rewrite_meta(saved, drop)
    last = key.split(".")[-1]
    with pytest.raises(ModelFileError,
                       match=rf"incomplete or invalid model file \(bad or missing .*{last}"):
        load_model(saved)


def test_missing_checksum_is_a_mismatch(saved):
    _rewrite_meta(saved, lambda meta: meta["arrays"].pop("sha256"))
    with pytest.raises(ModelFileError, match="does not match"):
        load_model(saved)


def test_unknown_parameter_in_the_json(saved):
    _rewrite_meta(saved, lambda meta: meta["params"].__setitem__("kapa", 3.0))
    with pytest.raises(ModelFileError, match="invalid model .*kapa"):
        load_model(saved)


def test_array_file_outside_the_directory(saved):
    # Regression: persistence.py load_model calls json_path.with_name(arrays_meta["file"])
    # before its own "array file must be beside it" check; with_name raises a plain
    # ValueError("Invalid name ...") for any name with a "/", so that check is dead
    # code and the error is not a ModelFileError. Repro: edit m.json so that
    # "arrays": {"file": "../m.npz", ...} and call load_model -> ValueError.
    _rewrite_meta(saved, lambda meta: meta["arrays"].__setitem__("file", "../m.npz"))
    with pytest.raises(ModelFileError, match="must be beside it"):
        load_model(saved)


@pytest.mark.parametrize("field, value", [("fitted", [1.0]), ("n_features", "3"),
                                          ("class", ["StickyHDPVARHMM"])])
def test_fields_of_the_wrong_type(saved, field, value):
    # Regression: a JSON field of the wrong type escapes as a bare exception instead of a
    # ModelFileError (persistence.py load_model): "fitted": [1.0] -> AttributeError
    # ('list' has no 'items'), "n_features": "3" -> TypeError (str * int + 1),
    # "class": [...] -> TypeError (unhashable, MODEL_CLASSES.get).
    _rewrite_meta(saved, lambda meta: meta.__setitem__(field, value))
    with pytest.raises(ModelFileError):
        load_model(saved)


def test_missing_npz(saved):
    saved.with_suffix(".npz").unlink()
    with pytest.raises(ModelFileError, match=r"m\.npz: cannot read the model's arrays"):
        load_model(saved)


def test_truncated_npz(saved):
    npz = saved.with_suffix(".npz")
    payload = npz.read_bytes()
    npz.write_bytes(payload[:len(payload) // 2])
    with pytest.raises(ModelFileError, match=r"m\.npz does not match m\.json \(corrupt, "
                                             r"truncated"):
        load_model(saved)


def test_one_byte_flipped_in_the_npz(saved):
    npz = saved.with_suffix(".npz")
    payload = bytearray(npz.read_bytes())
    payload[len(payload) // 2] ^= 0x01
    npz.write_bytes(bytes(payload))
    with pytest.raises(ModelFileError, match="does not match"):
        load_model(saved)


def test_npz_of_another_save(models, saved, tmp_path):
    other = save_model(models["shdp-var1-diag"], tmp_path / "other")  # same shapes
    saved.with_suffix(".npz").write_bytes(other.with_suffix(".npz").read_bytes())
    assert type(load_model(other)) is StickyHDPVARHMM  # the copied arrays are valid
    with pytest.raises(ModelFileError, match="from another save"):
        load_model(saved)


def test_npz_that_is_not_a_zip_with_matching_checksum(saved):
    _write_npz_bytes(saved, b"this is not a zip archive" * 10)
    with pytest.raises(ModelFileError, match="corrupt array file"):
        load_model(saved)


def test_truncated_npz_with_matching_checksum(saved):
    payload = saved.with_suffix(".npz").read_bytes()
    _write_npz_bytes(saved, payload[:len(payload) // 2])
    with pytest.raises(ModelFileError, match="corrupt array file"):
        load_model(saved)


@pytest.mark.parametrize("name, shape", [("transmat", (4, 5)), ("startprob", (3,)),
                                         ("coef", (4, 3, 3)), ("covars", (4, 3, 3, 1))])
def test_array_of_the_wrong_shape(saved, name, shape):
    arrays = _arrays(saved)
    expected = arrays[name].shape
    arrays[name] = np.ones(shape)
    _write_npz(saved, arrays)
    with pytest.raises(ModelFileError, match=rf"array {name} has shape "
                                             rf"{re_tuple(shape)}, expected {re_tuple(expected)}"):
        load_model(saved)


def re_tuple(shape):
    return str(tuple(shape)).replace("(", r"\(").replace(")", r"\)")


@pytest.mark.parametrize("name", ["startprob", "transmat", "coef", "covars"])
def test_missing_array(saved, name):
    arrays = _arrays(saved)
    del arrays[name]
    _write_npz(saved, arrays)
    with pytest.raises(ModelFileError, match=rf"missing arrays \['{name}'\]"):
        load_model(saved)


UNPICKLED = []


def _record_unpickling(tag):
    UNPICKLED.append(tag)
    return tag


class _Trap:
    """Unpickling this object calls _record_unpickling: proof that pickle ran."""

    def __reduce__(self):
        return _record_unpickling, ("unpickled!",)


def test_pickled_object_array_is_refused_without_unpickling(saved):
    arrays = _arrays(saved)
    trap = np.empty(2, dtype=object)
    trap[:] = [_Trap(), _Trap()]
    arrays["loglik_trace"] = trap
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    # the trap works: loading with pickle allowed does run it
    UNPICKLED.clear()
    with np.load(io.BytesIO(buffer.getvalue()), allow_pickle=True) as data:
        data["loglik_trace"]
    assert UNPICKLED == ["unpickled!", "unpickled!"]
    UNPICKLED.clear()

    _write_npz_bytes(saved, buffer.getvalue())
    with pytest.raises(ModelFileError, match="corrupt array file.*allow_pickle"):
        load_model(saved)
    assert UNPICKLED == []


def test_object_array_in_place_of_a_required_one(saved):
    arrays = _arrays(saved)
    arrays["transmat"] = arrays["transmat"].astype(object)
    _write_npz(saved, arrays)
    with pytest.raises(ModelFileError, match="corrupt array file"):
        load_model(saved)


def test_transmat_rows_that_do_not_sum_to_one(saved):
    arrays = _arrays(saved)
    arrays["transmat"] = arrays["transmat"] * 1.5
    _write_npz(saved, arrays)
    with pytest.raises(ModelFileError, match=r"invalid model \(startprob and the rows of "
                                             r"transmat must be probability vectors\)"):
        load_model(saved)


def test_non_finite_emissions(saved):
    arrays = _arrays(saved)
    arrays["coef"][0, 0, 0] = np.nan
    _write_npz(saved, arrays)
    with pytest.raises(ModelFileError, match="invalid model .*NaN"):
        load_model(saved)


def test_a_hand_made_but_valid_npz_loads(saved):
    """The patching helpers themselves work: a hand-made npz with a matching checksum
    and sane arrays loads, with exactly those arrays."""
    arrays = _arrays(saved)
    arrays["transmat"] = np.full((4, 4), 0.25)
    _write_npz(saved, arrays)
    np.testing.assert_array_equal(load_model(saved).transmat_, np.full((4, 4), 0.25))


# --- atomicity --------------------------------------------------------------------------
def test_saving_over_a_model_replaces_both_files(models, data, tmp_path):
    _, test = data
    first, second = models["shdp-var2-diag"], models["gaussian-full"]
    json_path = save_model(first, tmp_path / "m")
    old_json, old_npz = json_path.read_bytes(), json_path.with_suffix(".npz").read_bytes()
    save_model(second, tmp_path / "m")
    assert json_path.read_bytes() != old_json
    assert json_path.with_suffix(".npz").read_bytes() != old_npz
    assert sorted(os.listdir(tmp_path)) == ["m.json", "m.npz"]
    loaded = load_model(tmp_path / "m")
    assert type(loaded) is GaussianHMM and loaded.order_ == 0
    assert loaded.score(test) == second.score(test)


def test_no_temporary_files_are_left(models, tmp_path):
    for name in ("shdp", "shdp-var1-full", "gaussian-diag"):
        save_model(models[name], tmp_path / "m")
        assert sorted(os.listdir(tmp_path)) == ["m.json", "m.npz"]  # includes dotfiles


def _failing_atomic_write(monkeypatch, fail_on_call):
    real = persistence.atomic_write
    calls = []

    def flaky(path, data):
        calls.append(path)
        if len(calls) == fail_on_call:
            raise OSError(f"disk full writing {path}")
        return real(path, data)

    monkeypatch.setattr(persistence, "atomic_write", flaky)
    return calls


def test_failed_json_write_never_loads_a_mixed_model(models, data, monkeypatch, tmp_path):
    _, test = data
    old, new = models["shdp-var1-full"], models["shdp-var1-diag"]  # same shapes
    save_model(old, tmp_path / "m")
    calls = _failing_atomic_write(monkeypatch, fail_on_call=2)
    with pytest.raises(OSError, match="disk full"):
        save_model(new, tmp_path / "m")
    assert [p.name for p in calls] == ["m.npz", "m.json"]  # arrays first, JSON last
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["m.json", "m.npz"]

    # The new arrays are in place but the JSON is the old one, which carries the old
    # checksum: the pair is detected as mismatched. Loading either gives the old model
    # intact or raises ModelFileError, never old metadata over new arrays.
    try:
        loaded = load_model(tmp_path / "m")
    except ModelFileError as error:
        outcome, message = "error", str(error)
    else:
        outcome, message = "old model", ""
        assert type(loaded) is type(old)
        np.testing.assert_array_equal(loaded.emissions_.covars, old.emissions_.covars)
        assert loaded.score(test) == old.score(test)
    assert outcome in ("error", "old model")
    # With the npz written first under the same name, it is the error that happens
    # (the module docstring: "the previous pair or a detectable mismatch").
    assert outcome == "error"
    assert "does not match m.json" in message


def test_failed_npz_write_keeps_the_old_model(models, data, monkeypatch, tmp_path):
    _, test = data
    old = models["shdp-var1-full"]
    save_model(old, tmp_path / "m")
    _failing_atomic_write(monkeypatch, fail_on_call=1)
    with pytest.raises(OSError, match="disk full"):
        save_model(models["gaussian-full"], tmp_path / "m")
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["m.json", "m.npz"]
    loaded = load_model(tmp_path / "m")
    assert type(loaded) is StickyHDPVARHMM
    assert loaded.score(test) == old.score(test)


def test_a_write_failing_inside_atomic_write_leaves_no_temporary_file(models, monkeypatch,
                                                                      tmp_path):
    from smach_introspection import storage

    def refuse(src, dst):
        raise OSError("rename refused")

    save_model(models["shdp"], tmp_path / "m")
    before = {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)}
    monkeypatch.setattr(storage.os, "replace", refuse)
    with pytest.raises(OSError, match="rename refused"):
        save_model(models["gaussian-full"], tmp_path / "m")
    monkeypatch.undo()
    assert {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)} == before
    assert type(load_model(tmp_path / "m")) is StickyHDPHMM
