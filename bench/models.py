"""Skill models on one core: online filter cost per sample, and fitting, against peers.

How to run: ``.venv/bin/python bench/models.py`` (about a minute; ``--quick``: small
sizes, a few seconds, for the test).

    .venv/bin/python bench/models.py [--quick] [--seed S] [--length N] [--iters I]
                                     [--repeats R] [--fit-repeats F]

(a) Online filtering of one VAR(1) HMM with K = 10 states and d = 18 channels, built
    with ``HMMBase._set_fitted`` from random stable parameters (``SwitchingVAR.random``'s
    modes, spectral radii 0.3-0.9, with random full noise covariances; sticky transitions,
    uniform start); the stream is drawn from the switching process with those parameters.
    Our ``OnlineFilter`` is timed per sample against two peers on the same stream:
      1. what the original framework did: re-score the growing prefix with hmmlearn at
         every sample (an ``hmmlearn.hmm.GaussianHMM``, K = 10, d = 18, full covariance,
         parameters set directly: each mode's stationary mean and covariance). It costs
         O(t) at sample t, so it is run on the first few hundred samples only and its
         per-sample cost is printed at t ~ 100 and at the end. Our filter run on that same
         Gaussian model (``GaussianHMM.from_hmmlearn``) checks the log-likelihoods agree.
      2. a straightforward numpy/scipy forward step written here: per state
         ``scipy.stats.multivariate_normal.logpdf`` of the VAR residual (one frozen
         distribution per state, so scipy factors each covariance once, not per sample),
         then ``scipy.special.logsumexp`` over the K x K transition in log space. It
         computes the same L_t as our filter; the largest difference is printed.
    Flatness: our filter's mean cost per sample over samples [0, 1000) against
    [N - 1000, N) of one long stream (N = ``--length``); ~1.0 means O(1) per sample.
    A ``FilterBank`` of 10 such models (different random parameters) stepping the stream
    together is timed against 10 separate ``OnlineFilter`` s stepped one after another,
    and its cost per sample per model is checked against the project's 20 us target.
(b) Fitting ``StickyHDPVARHMM`` (default hyper-parameters, order 1, n_states 10,
    ``--iters`` Gibbs sweeps, and by variational inference with at most as many
    iterations) against hmmlearn's ``GaussianHMM`` (10 states, full
    covariance, EM with our ``GaussianHMM`` wrapper's settings: n_iter 100, tol 1e-3,
    min_covar 1e-3 x the data's mean variance) on the same 10 x 300 x 18 training
    sequences of ``SwitchingVAR.random(n_modes=4, n_features=18, noise_scale=0.3)``;
    held-out log-likelihood per sample on 5 more sequences of the same process, both
    conditional on each sequence's first sample (the VAR model's convention), beside the
    true process's own. hmmlearn is called directly, so that its own fit is what is timed.

Every figure printed is measured in this run: times are medians over ``--repeats`` runs
(``--fit-repeats`` for (b)), printed as ratios against a peer timed in the same run, with
absolute microseconds beside them. Each timed code path is warmed up first: numba
compiles (or loads from its disk cache) the kernels on their first call, and that time is
excluded (it is printed). Pinned to one core, one BLAS thread.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: one BLAS thread on the one core

import numpy as np  # noqa: E402
from hmmlearn import hmm  # noqa: E402
from scipy.linalg import solve_discrete_lyapunov  # noqa: E402
from scipy.special import logsumexp  # noqa: E402
from scipy.stats import multivariate_normal  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from smach_introspection.models import (  # noqa: E402
    EmissionParams,
    FilterBank,
    HMMBase,
    OnlineFilter,
    StickyHDPVARHMM,
)
from smach_introspection.models.gaussian_hmm import GaussianHMM  # noqa: E402
from smach_introspection.models.synthetic import SwitchingVAR  # noqa: E402

N_STATES, N_FEATURES, BANK_SIZE = 10, 18, 10
TARGET_US = 20.0  # the project's target: online filter cost per sample per model
WINDOW = 1000     # samples per flatness window
CLOCK = time.perf_counter


# --- models and data -----------------------------------------------------------------
def random_var_model(seed: int, noise_scale: float = 0.3) -> tuple[HMMBase, SwitchingVAR]:
    """A fitted-looking VAR(1) HMM from random stable parameters, and the switching
    process with the same parameters (to draw a stream the model explains)."""
    rng = np.random.default_rng(seed + 7919)
    process = SwitchingVAR.random(n_modes=N_STATES, n_features=N_FEATURES, order=1,
                                  noise_scale=noise_scale, seed=seed)
    w = rng.standard_normal((N_STATES, N_FEATURES, N_FEATURES)) / np.sqrt(N_FEATURES)
    process.noise = noise_scale ** 2 * (0.5 * np.eye(N_FEATURES) + 0.5 * w @ w.transpose(0, 2, 1))
    coef = np.concatenate([process.coefs[:, 0], process.biases[:, :, None]], axis=2)
    model = HMMBase()
    model._set_fitted(np.full(N_STATES, 1.0 / N_STATES), process.transmat,
                      EmissionParams(coef, process.noise))
    return model, process


def true_model(process: SwitchingVAR) -> HMMBase:
    """The switching process itself as an HMM (its sequences start in a uniform mode)."""
    coefs = process.coefs
    n_modes, order, dim, _ = coefs.shape
    lags = coefs.transpose(0, 2, 1, 3).reshape(n_modes, dim, order * dim)
    model = HMMBase()
    model._set_fitted(np.full(n_modes, 1.0 / n_modes), process.transmat,
                      EmissionParams(np.concatenate([lags, process.biases[:, :, None]], axis=2),
                                     process.noise))
    return model


def hmmlearn_peer(process: SwitchingVAR) -> hmm.GaussianHMM:
    """hmmlearn's GaussianHMM with its parameters set directly: each mode's stationary
    mean and covariance, the process's transitions."""
    dim = process.coefs.shape[2]
    peer = hmm.GaussianHMM(n_components=process.n_modes, covariance_type="full")
    peer.startprob_ = np.full(process.n_modes, 1.0 / process.n_modes)
    peer.transmat_ = process.transmat.copy()
    peer.means_ = np.stack([np.linalg.solve(np.eye(dim) - a[0], b)
                            for a, b in zip(process.coefs, process.biases)])
    peer.covars_ = np.stack([solve_discrete_lyapunov(a[0], s)
                             for a, s in zip(process.coefs, process.noise)])
    return peer


class NumpyForward:
    """The straightforward peer: one forward step per sample with numpy and scipy."""

    def __init__(self, model: HMMBase):
        em = model.emissions_
        dim = em.n_features
        self.log_start = np.log(model.startprob_)
        self.log_trans = np.log(model.transmat_)
        self.lag_coef = em.coef[:, :, :-1]          # (K, d, d): VAR(1)
        self.intercept = em.coef[:, :, -1]          # (K, d)
        self.dists = [multivariate_normal(mean=np.zeros(dim), cov=c) for c in em.covars]
        self.previous = None
        self.log_alpha = None
        self.loglik = 0.0

    def step(self, y: np.ndarray) -> float:
        if self.previous is None:  # a VAR(1) model conditions on its first sample
            self.previous = y
            return self.loglik
        residual = y - self.lag_coef @ self.previous - self.intercept
        log_b = np.array([dist.logpdf(r) for dist, r in zip(self.dists, residual)])
        if self.log_alpha is None:
            log_alpha = self.log_start + log_b
        else:
            log_alpha = logsumexp(self.log_alpha[:, None] + self.log_trans, axis=0) + log_b
        norm = logsumexp(log_alpha)
        self.log_alpha = log_alpha - norm
        self.loglik += norm
        self.previous = y
        return self.loglik


# --- timing helpers ------------------------------------------------------------------
BLOCK = 100  # samples per timed block: a burst of machine noise spoils one block of one run


def run_stream(step, rows: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Feed ``rows`` to ``step`` one at a time: (seconds per sample of each block of
    BLOCK samples, step's return value per sample)."""
    out = np.empty(len(rows))
    per_sample = []
    for start in range(0, len(rows), BLOCK):
        stop = min(start + BLOCK, len(rows))
        t0 = CLOCK()
        for t in range(start, stop):
            out[t] = step(rows[t])
        per_sample.append((CLOCK() - t0) / (stop - start))
    return np.array(per_sample), out


def timed(make_step, rows: list[np.ndarray], repeats: int) -> tuple[np.ndarray, np.ndarray]:
    """``repeats`` runs over ``rows``, each with a fresh ``make_step()``: per block, the
    median over the runs of the seconds per sample; and the last run's outputs."""
    runs = []
    for _ in range(repeats):
        per_block, out = run_stream(make_step(), rows)
        runs.append(per_block)
    return np.median(np.array(runs), axis=0), out


def mean_cost(per_block: np.ndarray, start: int, stop: int) -> float:
    """Mean seconds per sample over samples [start, stop) (block-aligned)."""
    return float(per_block[start // BLOCK:-(-stop // BLOCK)].mean())


def filter_maker(model: HMMBase):
    def make():
        f = OnlineFilter(model)
        return lambda y: f.step(y).loglik
    return make


def us(seconds: float) -> str:
    return f"{seconds * 1e6:.1f} us"


# --- (a) -----------------------------------------------------------------------------
def bench_online(args: argparse.Namespace) -> None:
    model, process = random_var_model(args.seed)
    stream, _ = process.sample(args.length, np.random.default_rng(args.seed + 1))
    rows = list(stream)
    print(f"(a) online filter, K = {N_STATES} states, d = {N_FEATURES} channels, VAR(1), "
          f"built with _set_fitted from random stable parameters; stream of {args.length} "
          f"samples from the same process")

    # warm-up: the kernel's first call compiles it (or loads numba's disk cache)
    t0 = CLOCK()
    warm = OnlineFilter(model)
    warm.step(rows[0])
    warm.step(rows[1])
    first = CLOCK() - t0
    for y in rows[2:2000]:
        warm.step(y)
    print(f"    first 2 samples of the first filter (numba compile or cache load): "
          f"{first * 1e3:.1f} ms, excluded from every figure below")

    # our filter on the long stream
    ours_blocks, ours_loglik = timed(filter_maker(model), rows, args.repeats)
    ours_mean = mean_cost(ours_blocks, 0, args.length)
    head = mean_cost(ours_blocks, 0, WINDOW)
    tail = mean_cost(ours_blocks, args.length - WINDOW, args.length)

    # peer 2: numpy/scipy forward step on the first --peer-samples samples
    n_np = min(args.peer_samples, args.length)
    run_stream(NumpyForward(model).step, rows[:200])        # warm-up
    numpy_blocks, numpy_loglik = timed(lambda: NumpyForward(model).step, rows[:n_np],
                                       args.repeats)
    numpy_cost = mean_cost(numpy_blocks, 0, n_np)
    ours_np = mean_cost(ours_blocks, 0, n_np)
    diff = float(np.max(np.abs(ours_loglik[:n_np] - numpy_loglik)))
    rel = diff / max(float(np.max(np.abs(numpy_loglik))), 1e-300)

    # peer 1: hmmlearn re-scoring the growing prefix at every sample
    peer = hmmlearn_peer(process)
    n_h = min(args.prefix_samples, args.length)
    prefix = np.ascontiguousarray(stream[:n_h])
    for t in (10, 50, 100):                                 # warm-up
        peer.score(prefix[:t])
    costs = np.empty((args.repeats, n_h))
    for r in range(args.repeats):
        for t in range(1, n_h + 1):
            t0 = CLOCK()
            peer.score(prefix[:t])
            costs[r, t - 1] = CLOCK() - t0
    cost_t = np.median(costs, axis=0)                       # per prefix length t
    early = (max(1, min(100, n_h) - 10), min(100, n_h) + 10)
    at_100 = float(np.median(cost_t[early[0] - 1:early[1]]))
    at_end = float(np.median(cost_t[n_h - 20:]))
    ours_h = mean_cost(ours_blocks, 0, n_h)
    gauss = GaussianHMM.from_hmmlearn(peer)
    run_stream(filter_maker(gauss)(), rows[:200])           # warm-up (order 0 path)
    gauss_blocks, gauss_loglik = timed(filter_maker(gauss), rows[:n_h], args.repeats)
    ours_gauss = mean_cost(gauss_blocks, 0, n_h)
    gauss_diff = abs(gauss_loglik[-1] - peer.score(prefix))

    print(f"    our OnlineFilter: {us(ours_mean)} per sample (mean over {args.length} samples; "
          f"per block of {BLOCK}, median of {args.repeats} runs)")
    print(f"    vs peer 1, hmmlearn GaussianHMM (K = {N_STATES}, d = {N_FEATURES}, full) "
          f"re-scoring the prefix at every sample, first {n_h} samples (ours there: "
          f"{us(ours_h)} per sample):")
    print(f"        at t ~ 100 ({early[0]}..{early[1]}): {us(at_100)} per sample = "
          f"{at_100 / ours_h:.1f}x our filter")
    print(f"        at t ~ {n_h} ({n_h - 19}..{n_h}): {us(at_end)} per sample = "
          f"{at_end / ours_h:.1f}x our filter; growth t ~ {n_h} / t ~ 100 = "
          f"{at_end / at_100:.2f}")
    print(f"        whole prefix 1..{n_h}: {cost_t.sum() * 1e3:.1f} ms, ours "
          f"{ours_h * n_h * 1e3:.2f} ms: {cost_t.sum() / (ours_h * n_h):.0f}x")
    print(f"        our filter on hmmlearn's own Gaussian model: {us(ours_gauss)} per sample "
          f"= {ours_gauss / ours_h:.2f}x our VAR(1) filter; |L_{n_h}(ours) - "
          f"hmmlearn score| = {gauss_diff:.2e}")
    print(f"    vs peer 2, numpy/scipy forward step (multivariate_normal.logpdf per state + "
          f"logsumexp), first {n_np} samples: {us(numpy_cost)} per sample = "
          f"{numpy_cost / ours_np:.1f}x our filter ({us(ours_np)} per sample on the same "
          f"samples)")
    print(f"    numpy peer agreement: max |L_t(ours) - L_t(numpy)| = {diff:.3e} over {n_np} "
          f"samples (relative {rel:.1e}; |L_t| up to {np.max(np.abs(numpy_loglik)):.0f})")
    print(f"    flatness: mean per sample over [0, {WINDOW}) {us(head)}, over "
          f"[{args.length - WINDOW}, {args.length}) {us(tail)}: ratio late/early = "
          f"{tail / head:.3f}")

    # FilterBank of 10 models against 10 separate filters
    models = [model] + [random_var_model(args.seed + 1 + i)[0] for i in range(BANK_SIZE - 1)]
    n_b = min(args.bank_samples, args.length)
    bank_rows = rows[:n_b]
    last: dict = {}

    def make_bank():
        bank = last["bank"] = FilterBank(models)
        return lambda y: bank.step(y)[0]

    def make_separate():
        filters = last["separate"] = [OnlineFilter(m) for m in models]

        def step(y):
            for f in filters:
                f.step(y)
            return 0.0
        return step

    run_stream(make_bank(), rows[:200])                     # warm-up
    run_stream(make_separate(), rows[:200])
    bank_blocks, _ = timed(make_bank, bank_rows, args.repeats)
    sep_blocks, _ = timed(make_separate, bank_rows, args.repeats)
    bank_t, sep_t = mean_cost(bank_blocks, 0, n_b), mean_cost(sep_blocks, 0, n_b)
    bank_diff = float(np.max(np.abs(last["bank"].loglik
                                    - np.array([f.loglik for f in last["separate"]]))))
    per_model = bank_t / BANK_SIZE
    ours_b = mean_cost(ours_blocks, 0, n_b)
    print(f"    FilterBank of {BANK_SIZE} models stepped together, {n_b} samples: "
          f"{us(bank_t)} per sample vs {us(sep_t)} for {BANK_SIZE} separate OnlineFilters "
          f"one after another: ratio bank/separate = {bank_t / sep_t:.3f} "
          f"(bank {sep_t / bank_t:.1f}x faster); max |L(bank) - L(separate)| = {bank_diff:.1e}")
    print(f"    bank cost per sample per model: {us(per_model)} = {per_model / ours_b:.2f}x "
          f"one OnlineFilter's per sample ({us(ours_b)} on the same samples)")
    verdict = "met" if per_model <= TARGET_US * 1e-6 else "NOT met"
    single = "met" if ours_mean <= TARGET_US * 1e-6 else "NOT met"
    print(f"    target <= {TARGET_US:.0f} us per sample per model: {verdict} by the bank "
          f"({per_model * 1e6 / TARGET_US:.2f} of the target), {single} by one "
          f"OnlineFilter ({ours_mean * 1e6 / TARGET_US:.2f} of the target)")


# --- (b) -----------------------------------------------------------------------------
def bench_fit(args: argparse.Namespace) -> None:
    process = SwitchingVAR.random(n_modes=4, n_features=N_FEATURES, noise_scale=0.3,
                                  seed=args.seed)
    train, _ = process.sample_many(10, 300, seed=args.seed + 1)
    test, _ = process.sample_many(5, 300, seed=args.seed + 2)
    data = np.concatenate(train)
    lengths = [len(s) for s in train]
    level = float(np.mean(np.var(data, axis=0)))
    print(f"(b) fitting on {len(train)} x {len(train[0])} x {N_FEATURES} samples of "
          f"SwitchingVAR.random(n_modes=4, noise_scale=0.3, seed={args.seed}); held out "
          f"{len(test)} x {len(test[0])}")

    def sticky_fit(n_iter: int, seqs, inference: str = "gibbs") -> StickyHDPVARHMM:
        return StickyHDPVARHMM(n_states=10, order=1, n_iter=n_iter, inference=inference,
                               random_state=args.seed).fit(seqs)

    def hmmlearn_fit(n_iter: int, x: np.ndarray, lens) -> hmm.GaussianHMM:
        return hmm.GaussianHMM(n_components=10, covariance_type="full", n_iter=n_iter,
                               tol=1e-3, min_covar=1e-3 * level,
                               random_state=args.seed).fit(x, lengths=lens)

    t0 = CLOCK()
    sticky_fit(2, train[:2])                                # warm-up (numba kernels)
    hmmlearn_fit(2, data[:600], lengths[:2])
    print(f"    warm-up fits (2 sweeps / 2 EM iterations, numba compile or cache load): "
          f"{CLOCK() - t0:.2f} s, excluded")
    sticky_s, hmm_s, vb_s = [], [], []
    for _ in range(args.fit_repeats):  # same seed: the same fit, only the time varies
        t0 = CLOCK()
        sticky = sticky_fit(args.iters, train)
        sticky_s.append(CLOCK() - t0)
        t0 = CLOCK()
        vb = sticky_fit(args.iters, train, "variational")
        vb_s.append(CLOCK() - t0)
        t0 = CLOCK()
        peer = hmmlearn_fit(args.em_iters, data, lengths)
        hmm_s.append(CLOCK() - t0)
    sticky_s, hmm_s, vb_s = (float(np.median(v)) for v in (sticky_s, hmm_s, vb_s))
    n_modelled = sum(len(s) - 1 for s in test)
    ll_sticky = sticky.score_per_sample(test)
    ll_hmm = sum(peer.score(s) - peer.score(s[:1]) for s in test) / n_modelled
    ll_hmm_all = sum(peer.score(s) for s in test) / sum(len(s) for s in test)
    ll_true = true_model(process).score_per_sample(test)
    history = list(peer.monitor_.history)
    stop = ("converged: gain < tol" if len(history) >= 2 and history[-1] - history[-2] < 1e-3
            else "stopped at --em-iters")
    print(f"    fit time (median of {args.fit_repeats}): StickyHDPVARHMM ({args.iters} Gibbs "
          f"sweeps) {sticky_s:.2f} s, hmmlearn GaussianHMM ({peer.monitor_.iter} EM "
          f"iterations, {stop}) {hmm_s:.2f} s: ratio "
          f"sticky/hmmlearn = {sticky_s / hmm_s:.2f}")
    print(f"    per sweep {sticky_s / args.iters * 1e3:.1f} ms, per EM iteration "
          f"{hmm_s / max(peer.monitor_.iter, 1) * 1e3:.1f} ms: ratio "
          f"{sticky_s / args.iters / (hmm_s / max(peer.monitor_.iter, 1)):.2f}")
    print(f"    held-out log-likelihood per sample (given each sequence's first sample): "
          f"sticky {ll_sticky:.3f}, hmmlearn {ll_hmm:.3f}, difference sticky - hmmlearn "
          f"{ll_sticky - ll_hmm:.3f}; true process {ll_true:.3f} (hmmlearn unconditional "
          f"{ll_hmm_all:.3f})")
    ll_vb = vb.score_per_sample(test)
    print(f"    the same model by variational inference ({len(vb.loglik_trace_)} iterations, "
          f"{'converged' if vb.converged_ else 'not converged'}): {vb_s:.2f} s = "
          f"{vb_s / sticky_s:.2f}x the Gibbs fit; held out {ll_vb:.3f} (Gibbs - variational "
          f"{ll_sticky - ll_vb:.3f}); active states {vb.n_active_states_}")
    occupancy = np.bincount(peer.predict(data, lengths), minlength=10) / len(data)
    print(f"    active states of the sticky model: {sticky.n_active_states_} of 10 "
          f"(true modes: {process.n_modes}); hmmlearn states with >= 1 % of the training "
          f"samples (Viterbi): {int((occupancy >= 0.01).sum())}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (< 20 s), for the test")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--length", type=int, default=None,
                        help="stream length N for flatness (default 20000; quick 3000)")
    parser.add_argument("--iters", type=int, default=None,
                        help="Gibbs sweeps for (b) (default 300; quick 20)")
    parser.add_argument("--em-iters", type=int, default=None,
                        help="max EM iterations of hmmlearn in (b) (default 100; quick 10)")
    parser.add_argument("--repeats", type=int, default=None, help="timing repeats (9; quick 3)")
    parser.add_argument("--fit-repeats", type=int, default=None, help="fit repeats (3; quick 1)")
    parser.add_argument("--prefix-samples", type=int, default=None,
                        help="samples re-scored by the hmmlearn peer (500; quick 150)")
    parser.add_argument("--peer-samples", type=int, default=None,
                        help="samples run by the numpy peer (2000; quick 500)")
    parser.add_argument("--bank-samples", type=int, default=None,
                        help="samples run by the bank comparison (5000; quick 1000)")
    args = parser.parse_args()
    defaults = dict(length=(20000, 3000), iters=(300, 20), em_iters=(100, 10), repeats=(9, 3),
                    fit_repeats=(3, 1), prefix_samples=(500, 150), peer_samples=(2000, 500),
                    bank_samples=(5000, 1000))
    for name, (full, quick) in defaults.items():
        if getattr(args, name) is None:
            setattr(args, name, quick if args.quick else full)
    if args.length < 2 * WINDOW:
        parser.error(f"--length must be at least {2 * WINDOW} (two flatness windows)")
    if args.prefix_samples < 40:
        parser.error("--prefix-samples must be at least 40")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    print(f"one core (pid {os.getpid()}), {os.environ['OPENBLAS_NUM_THREADS']} BLAS thread, "
          f"seed {args.seed}{', quick' if args.quick else ''}")
    t0 = CLOCK()
    bench_online(args)
    bench_fit(args)
    print(f"total {CLOCK() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
