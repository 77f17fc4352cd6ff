"""Augmentation of sparse anomaly classes by DTW barycentre averaging (book 5.4, Fig. 5.3).

Anomalies are rare and uneven (some, like wall collisions, may damage the robot), so a
class with fewer than ``min_count`` windows gets synthetic ones: barycentres, under
dynamic time warping, of groups of its own windows, plus a little Gaussian jitter.

Fig. 5.3, per class with N_c windows, K = ceil(N_c / N_b) (N_b: ``windows_per_centroid``):
each round picks K of the windows at random as centroids, assigns every window of the
class to its nearest centroid in DTW, drops the centroids left with one window (their
"average" would be a copy), moves every other centroid to the DTW barycentre (DBA,
``tslearn.barycenters.dtw_barycenter_averaging``, started from the centroid) of the
windows assigned to it, and keeps the moved centroids as synthetic windows. Rounds
repeat until the class has ``min_count`` windows. (The figure's loop decrements its
counter as "N_k = 1"; it means N_k <- N_k - 1; we loop until the count is reached.)
``method="kmeans"`` instead runs ``tslearn.clustering.TimeSeriesKMeans(metric="dtw")``
to convergence from a new seed each round and keeps the barycentres of the clusters
of two or more windows.

Variety: the barycentre of the same group is the same window; each DBA therefore
weights the group's windows by a Dirichlet(``weight_concentration``) draw (None: equal
weights, the book's plain DBA) and the jitter adds N(0, (``jitter`` x the class's
per-channel std)^2) noise per sample. A class with a single window has nothing to
average: its synthetic windows are jittered copies of it.

**Synthetic windows are for training only.** They are built from the windows they
resemble, so testing on one (or on a real window whose class was augmented from it
before the split) measures memory, not diagnosis. ``augment_sparse_classes`` marks them
(``synthetic``); ``cross_validation.cross_validate_diagnosis`` augments inside each training fold
only and never puts a synthetic window in a test fold.
"""
from __future__ import annotations

import math
import warnings
from typing import Literal, NamedTuple

import numpy as np

from .windows import as_window_list, to_time_series_array


class Augmented(NamedTuple):
    """The real windows first (in their order), then the synthetic ones;
    ``synthetic[i]`` is True for a synthetic window."""
    X: list[np.ndarray]
    y: np.ndarray
    synthetic: np.ndarray


def _tslearn():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="h5py not installed")
        from tslearn.barycenters import dtw_barycenter_averaging
        from tslearn.clustering import TimeSeriesKMeans
        from tslearn.metrics import cdist_dtw
    return dtw_barycenter_averaging, TimeSeriesKMeans, cdist_dtw


def augment_sparse_classes(X, y, min_count: int, random_state=None, *,
                           method: Literal["random_centroids", "kmeans"] = "random_centroids",
                           windows_per_centroid: int = 2, dba_iter: int = 10,
                           kmeans_iter: int = 10, weight_concentration: float | None = 1.0,
                           jitter: float = 0.05, max_rounds: int = 1000) -> Augmented:
    """Give every class at least ``min_count`` windows (see the module docstring).

    ``X``: windows (list of (L, d) arrays, lengths may differ); ``y``: their labels.
    Classes with ``min_count`` windows or more are left alone. Returns
    :class:`Augmented` ``(X, y, synthetic)``; a synthetic window has the length of the
    window its barycentre started from.
    """
    windows = as_window_list(X)
    y = np.asarray(y)
    if len(windows) != len(y):
        raise ValueError(f"{len(windows)} windows but {len(y)} labels")
    if method not in ("random_centroids", "kmeans"):
        raise ValueError(f"method must be 'random_centroids' or 'kmeans', got {method!r}")
    if windows_per_centroid < 2:
        raise ValueError("windows_per_centroid (the book's N_b) must be >= 2")
    if jitter < 0:
        raise ValueError("jitter must be >= 0")
    rng = np.random.default_rng(random_state)
    out_X, out_y = list(windows), list(y)
    for label in np.unique(y):
        members = [windows[i] for i in np.flatnonzero(y == label)]
        need = int(min_count) - len(members)
        if need <= 0:
            continue
        scale = jitter * np.concatenate(members).std(axis=0)
        made: list[np.ndarray] = []
        rounds = 0
        while len(made) < need:
            rounds += 1
            if rounds > max_rounds:
                raise RuntimeError(f"class {label!r}: no synthetic window after {max_rounds} rounds")
            if len(members) == 1:
                centres = [members[0].copy()]
            elif method == "kmeans":
                centres = _kmeans_round(members, windows_per_centroid, kmeans_iter, dba_iter,
                                        rng)
            else:
                centres = _random_centroid_round(members, windows_per_centroid, dba_iter,
                                                 weight_concentration, rng)
            for centre in centres:
                made.append(centre + rng.standard_normal(centre.shape) * scale)
        out_X.extend(made[:need])
        out_y.extend([label] * need)
    synthetic = np.zeros(len(out_X), dtype=bool)
    synthetic[len(windows):] = True
    return Augmented(out_X, np.asarray(out_y, dtype=y.dtype if len(y) else None), synthetic)


def _random_centroid_round(members, per_centroid, dba_iter, concentration, rng):
    """One round of Fig. 5.3: K random centroids, DTW assignment, DBA update."""
    dba, _, cdist_dtw = _tslearn()
    data = to_time_series_array(members)
    k = math.ceil(len(members) / per_centroid)
    chosen = rng.choice(len(members), size=k, replace=False)
    distances = cdist_dtw(data, data[chosen])
    distances[chosen, np.arange(k)] = -1.0  # a centroid is its own nearest (ties)
    nearest = distances.argmin(axis=1)
    centres = []
    for j, index in enumerate(chosen):
        group = np.flatnonzero(nearest == j)
        if len(group) < 2:
            continue  # "remove CENTROIDS with only one data-point"
        weights = (None if concentration is None
                   else rng.dirichlet(np.full(len(group), float(concentration))))
        centres.append(dba(data[group], init_barycenter=members[index], max_iter=dba_iter,
                           weights=weights))
    return centres


def _kmeans_round(members, per_centroid, kmeans_iter, dba_iter, rng):
    """TimeSeriesKMeans(metric="dtw") to convergence from a fresh seed; the barycentres
    of the clusters of >= 2 windows."""
    _, TimeSeriesKMeans, _ = _tslearn()
    data = to_time_series_array(members)
    k = math.ceil(len(members) / per_centroid)
    km = TimeSeriesKMeans(n_clusters=k, metric="dtw", max_iter=kmeans_iter,
                          max_iter_barycenter=dba_iter, random_state=int(rng.integers(2**31)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # empty-cluster resampling notices
        labels = km.fit_predict(data)
    return [km.cluster_centers_[j].copy() for j in range(k) if np.sum(labels == j) >= 2]
