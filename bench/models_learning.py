"""What the skill models learn from data with a known answer.

How to run: ``.venv/bin/python bench/models_learning.py [--seeds S] [--jobs J]``
(about a minute on 2 cores with the defaults).

For every number of modes (3, 4, 5) and seed, a switching VAR(1) process with 4 channels
(``SwitchingVAR.random(noise_scale=0.3)``) gives 8 training sequences of 250-400 samples
and 4 held-out ones of 300. On each it fits, with default hyper-parameters:
- the sticky HDP-VAR(1)-HMM by Gibbs sampling and by variational inference: samples
  labelled correctly after the best matching of states (training labels), states used
  against the true number of modes;
- sticky against plain (kappa = 0) HDP-VAR-HMM, both with a weak emission prior (0.1
  samples): mean state-switching rate of the posterior chain after burn-in, as a
  multiple of the true rate;
- VAR(1) against Gaussian emissions (sticky HDP-HMM) and hmmlearn's GaussianHMM (5
  states): held-out log-likelihood per sample.
Every figure is measured in this run; the summary lines aggregate the table.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from joblib import Parallel, delayed

from smach_introspection.models import StickyHDPHMM, StickyHDPVARHMM
from smach_introspection.models.gaussian_hmm import GaussianHMM
from smach_introspection.models.metrics import matched_accuracy, switch_rate
from smach_introspection.models.synthetic import SwitchingVAR


def one_case(modes: int, seed: int) -> dict:
    process = SwitchingVAR.random(n_modes=modes, n_features=4, seed=seed, noise_scale=0.3)
    train, truth = process.sample_many(8, (250, 400), seed=seed + 10)
    test, _ = process.sample_many(4, 300, seed=seed + 20)
    true_rate = switch_rate(truth)
    gibbs = StickyHDPVARHMM(random_state=0).fit(train)
    vb = StickyHDPVARHMM(inference="variational", random_state=0).fit(train)
    weak = dict(prior_strength=0.1, random_state=0)
    sticky = StickyHDPVARHMM(**weak).fit(train)
    plain = StickyHDPVARHMM(kappa=0.0, **weak).fit(train)
    burn_in = sticky.n_iter // 4
    gauss = StickyHDPHMM(random_state=0).fit(train)
    baseline = GaussianHMM(n_states=5, random_state=0).fit(train)
    return dict(
        modes=modes, seed=seed,
        gibbs_accuracy=matched_accuracy(truth, gibbs.labels_),
        gibbs_states=gibbs.n_active_states_, gibbs_seconds=gibbs.fit_time_,
        vb_accuracy=matched_accuracy(truth, vb.labels_), vb_states=vb.n_active_states_,
        vb_seconds=vb.fit_time_,
        sticky_switch=float(sticky.switch_trace_[burn_in:].mean() / true_rate),
        plain_switch=float(plain.switch_trace_[burn_in:].mean() / true_rate),
        var_heldout=gibbs.score_per_sample(test), gauss_heldout=gauss.score_per_sample(test),
        hmm_heldout=baseline.score_per_sample(test))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per number of modes")
    parser.add_argument("--jobs", type=int, default=2, help="parallel cases (joblib)")
    args = parser.parse_args()
    started = time.perf_counter()
    rows = Parallel(n_jobs=args.jobs)(delayed(one_case)(modes, seed)
                                      for modes in (3, 4, 5) for seed in range(args.seeds))
    print("modes seed | Gibbs: acc states | VB: acc states time/Gibbs | posterior switching "
          "x true: sticky plain | held out per sample: VAR Gauss hmmlearn")
    for r in rows:
        speed = r["vb_seconds"] / r["gibbs_seconds"]
        print(f"{r['modes']:5d} {r['seed']:4d} | {r['gibbs_accuracy']:.3f} {r['gibbs_states']:6d} "
              f"| {r['vb_accuracy']:.3f} {r['vb_states']:3d} {speed:5.2f}"
              f" | {r['sticky_switch']:5.2f} {r['plain_switch']:6.2f} | {r['var_heldout']:7.3f} "
              f"{r['gauss_heldout']:7.3f} {r['hmm_heldout']:7.3f}")
    accuracy = np.array([r["gibbs_accuracy"] for r in rows])
    found = sum(r["gibbs_states"] == r["modes"] for r in rows)
    vb_accuracy = np.array([r["vb_accuracy"] for r in rows])
    vb_found = sum(r["vb_states"] == r["modes"] for r in rows)
    sticky = np.array([r["sticky_switch"] for r in rows])
    plain = np.array([r["plain_switch"] for r in rows])
    var_gain = np.array([r["var_heldout"] - max(r["gauss_heldout"], r["hmm_heldout"])
                         for r in rows])
    print(f"Gibbs: accuracy min {accuracy.min():.3f}, median {np.median(accuracy):.3f}; "
          f">= 0.90 in {int((accuracy >= 0.9).sum())}/{len(rows)}; number of modes found in "
          f"{found}/{len(rows)}")
    print(f"variational: accuracy min {vb_accuracy.min():.3f}, median "
          f"{np.median(vb_accuracy):.3f}; modes found in {vb_found}/{len(rows)}; fit time "
          f"{np.median([r['vb_seconds'] / r['gibbs_seconds'] for r in rows]):.2f}x Gibbs (median)")
    print(f"posterior switching rate / true rate: sticky median {np.median(sticky):.2f} "
          f"(max {sticky.max():.2f}), plain median {np.median(plain):.2f} (max {plain.max():.2f});"
          f" plain faster than sticky in {int((plain > sticky).sum())}/{len(rows)}")
    print(f"held out, VAR minus the better Gaussian model: min {var_gain.min():.2f}, median "
          f"{np.median(var_gain):.2f} nats per sample; VAR better in "
          f"{int((var_gain > 0).sum())}/{len(rows)}")
    print(f"total {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
