"""A trained introspection bundle in memory, and the one diagnosis rule of the project.

    bundle = IntrospectionBundle(pipeline, {"pick": introspector, ...}, diagnoser, window=0.2)
    verdict = bundle.diagnose(times, model_input, t_flag)    # Verdict(label, probability, ...)

:meth:`IntrospectionBundle.diagnose` is what every diagnosis of a live flag runs: the
in-process skill monitor (``skills/monitor.py``) on the samples it buffered, the
diagnosis node (``ros/diagnosis_node.py``) on the samples it read from Redis. Training
cuts its windows with the same :attr:`IntrospectionBundle.window_spec`, so a diagnoser
always reads windows of the length and span it was fitted on. Storing a bundle is
``model_store``'s job.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from smach_introspection.features.feature_pipeline import FeaturePipeline

from .classifiers import FeatureDiagnoser, HMMDiagnoser
from .identification import SkillIdentifier
from .introspector import SkillIntrospector
from .windows import WindowSpec


class BundleError(ValueError):
    """A bundle directory that is missing, incomplete, corrupt or from another version."""


class DiagnosisUnavailable(ValueError):
    """A window the bundle cannot diagnose (no diagnoser, no window); the message says why."""


@dataclass(frozen=True)
class Verdict:
    """A diagnosis: the most probable ``label``, its ``probability``, and every class's
    probability in the diagnoser's class order. ``Verdict()`` is "no diagnosis"."""
    label: str = ""
    probability: float = 0.0
    probabilities: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, labels, probabilities) -> Verdict:
        """The verdict of one row of ``predict_proba`` over ``labels`` (argmax: the first
        of equally probable classes)."""
        labels = [str(c) for c in labels]
        p = np.asarray(probabilities, dtype=float)
        best = int(np.argmax(p))
        return cls(labels[best], float(p[best]), dict(zip(labels, (float(x) for x in p))))


@dataclass
class IntrospectionBundle:
    """What ``train`` produces: the features, one introspector per skill, a diagnoser.

    ``window``: the +- seconds of the diagnoser's training windows (None without one);
    ``metadata``: a JSON-able summary of the training (datasets, model family, counts).
    The diagnoser reads unscaled features in physical units (its contact features need
    newtons): see :meth:`diagnosis_window`.
    """

    pipeline: FeaturePipeline
    introspectors: dict[str, SkillIntrospector]
    diagnoser: HMMDiagnoser | FeatureDiagnoser | None = None
    window: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.introspectors:
            raise BundleError("a bundle needs at least one skill")
        for skill, intro in self.introspectors.items():
            if not isinstance(skill, str) or not skill:
                raise BundleError(f"skill names must be non-empty strings, got {skill!r}")
            model = getattr(intro, "model_", None)
            if model is None:
                raise BundleError(f"skill {skill!r}: the introspector is not fitted")
            if model.n_features_in_ != self.pipeline.n_features:
                raise BundleError(f"skill {skill!r}: its model has {model.n_features_in_} "
                                  f"features, the pipeline gives {self.pipeline.n_features}")
        if self.diagnoser is not None:
            channels = diagnoser_channels(self.diagnoser)
            if channels != self.pipeline.n_features:
                raise BundleError(f"the diagnoser has {channels} channels, the "
                                  f"pipeline gives {self.pipeline.n_features}")
            if self.window is None or not (math.isfinite(self.window) and self.window > 0):
                raise BundleError(f"a diagnoser needs its window (s > 0), got {self.window!r}")

    @property
    def skills(self) -> list[str]:
        return list(self.introspectors)

    @property
    def rate_hz(self) -> float | None:
        return self.pipeline.rate_hz

    @property
    def feature_names(self) -> tuple[str, ...]:
        return self.pipeline.feature_names

    @property
    def classes(self) -> list[str]:
        """The diagnoser's anomaly labels ([] without a diagnoser)."""
        return [] if self.diagnoser is None else [str(c) for c in self.diagnoser.classes_]

    @property
    def window_spec(self) -> WindowSpec | None:
        """The diagnoser's training window (+-``window`` s at the pipeline's rate), derived
        from what every stored bundle holds; None without a window or a rate."""
        if self.window is None or self.rate_hz is None:
            return None
        return WindowSpec.symmetric(self.window, self.rate_hz)

    def diagnosis_window(self, model_input) -> np.ndarray:
        """A window of the scaled model input (what the multimodal node streams) as the
        diagnoser reads it: unscaled."""
        window = np.asarray(model_input, dtype=float)
        if self.pipeline.scaler is None:
            return window
        return self.pipeline.scaler.inverse_transform(window)

    def diagnose(self, times, values, t: float, spec: WindowSpec | None = None) -> Verdict:
        """The diagnosis of the window around the flag at ``t`` of the model-input samples
        ``values`` (T, d) taken at ``times`` (T,).

        ``spec``: the window (default :attr:`window_spec`; another ``before``/``after``
        must keep the training rate, or the diagnoser reads another grid). The samples are
        resampled onto the spec's grid; a window reaching past the samples repeats the
        edge sample (``partial="pad"``): a live flag is always answered, also one close
        to the skill's start. Raises :class:`DiagnosisUnavailable` without a diagnoser,
        a window, or two samples."""
        if self.diagnoser is None:
            raise DiagnosisUnavailable("no diagnoser was trained with these models (it needs "
                                       "windows of at least two anomaly classes): retrain "
                                       "with more anomalies")
        spec = spec if spec is not None else self.window_spec
        if spec is None:
            raise DiagnosisUnavailable("the models have no diagnosis window (no rate)")
        if len(times) < 2:
            raise DiagnosisUnavailable(f"{len(times)} samples: a window needs two")
        cut = spec.cut(times, values, t, partial="pad")
        if cut.skipped:
            raise DiagnosisUnavailable(f"cannot cut the window: {cut.reason}")
        p = self.diagnoser.predict_proba([self.diagnosis_window(cut.values)])[0]
        return Verdict.of(self.diagnoser.classes_, p)

    def identifier(self, method: str = "loglik", smoothing: float = 0.0) -> SkillIdentifier:
        """A SkillIdentifier over every skill's model."""
        return SkillIdentifier({s: i.model_ for s, i in self.introspectors.items()}, method, smoothing)


def diagnoser_channels(diagnoser: Any) -> int:
    """How many feature channels a fitted diagnoser's windows have."""
    if isinstance(diagnoser, HMMDiagnoser) and hasattr(diagnoser, "models_"):
        return len(diagnoser.mean_)
    if isinstance(diagnoser, FeatureDiagnoser) and hasattr(diagnoser, "model_"):
        if diagnoser.features_ is not None:
            return int(diagnoser.features_.n_channels_)
        raise BundleError("a knn_dtw diagnoser (raw windows) cannot be stored in a bundle")
    raise BundleError(f"the diagnoser ({type(diagnoser).__name__}) is not fitted, or not an "
                      f"HMMDiagnoser or FeatureDiagnoser")


__all__ = ["BundleError", "DiagnosisUnavailable", "IntrospectionBundle", "Verdict",
           "diagnoser_channels"]
