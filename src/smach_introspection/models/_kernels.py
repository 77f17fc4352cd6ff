"""Compiled inner loops of the HMMs (numba, cached on disk after the first call).

Every recursion here is O(K^2) per sample. The batch ones work on a precomputed
(T, K) matrix of emission log-likelihoods; the online one computes its own emissions,
for several models at once, so that one call per sample serves a whole skill library.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_TINY = 1e-280
LOG_DENSITY_FLOOR = -1e300  # as emissions.LOG_DENSITY_FLOOR: an absurd sample stays finite


@njit(cache=True)
def _logsumexp(values):
    top = values.max()
    if top == -np.inf:
        return -np.inf
    total = 0.0
    for v in values:
        total += np.exp(v - top)
    return top + np.log(total)


@njit(cache=True)
def _log_step(log_prev, log_trans, log_b, out):
    """out[k] = logsumexp_j(log_prev[j] + log_trans[j, k]) + log_b[k]; returns the
    normaliser (the log-likelihood increment) and leaves ``out`` normalised."""
    n = log_prev.shape[0]
    buffer = np.empty(n)
    for k in range(n):
        for j in range(n):
            buffer[j] = log_prev[j] + log_trans[j, k]
        out[k] = _logsumexp(buffer) + log_b[k]
    norm = _logsumexp(out)
    for k in range(n):
        out[k] -= norm
    return norm


@njit(cache=True)
def forward(log_b, start, trans, alpha):
    """Scaled forward pass. Fills ``alpha`` (T, K) with the filtered distributions
    p(z_t | y_1..t) and returns log p(y_1..T). A step whose scaled mass underflows
    (an observation far from every reachable state) is redone in log space."""
    length, n = log_b.shape
    log_trans = np.log(trans)
    scratch = np.empty(n)
    log_prev = np.empty(n)
    total = 0.0
    for t in range(length):
        row = log_b[t]
        top = row.max()
        mass = 0.0
        for k in range(n):
            if t == 0:
                pred = start[k]
            else:
                pred = 0.0
                for j in range(n):
                    pred += alpha[t - 1, j] * trans[j, k]
            value = pred * np.exp(row[k] - top)
            alpha[t, k] = value
            mass += value
        if mass > _TINY and np.isfinite(mass):
            for k in range(n):
                alpha[t, k] /= mass
            total += np.log(mass) + top
        else:
            if t == 0:
                for k in range(n):
                    log_prev[k] = 0.0
                    scratch[k] = np.log(start[k]) + row[k]
                norm = _logsumexp(scratch)
                for k in range(n):
                    scratch[k] -= norm
            else:
                for k in range(n):
                    log_prev[k] = np.log(alpha[t - 1, k])
                norm = _log_step(log_prev, log_trans, row, scratch)
            for k in range(n):
                alpha[t, k] = np.exp(scratch[k])
            total += norm
    return total


@njit(cache=True)
def _draw(weights, u):
    total = weights.sum()
    target = u * total
    acc = 0.0
    for k in range(weights.shape[0]):
        acc += weights[k]
        if acc >= target and weights[k] > 0.0:
            return k
    for k in range(weights.shape[0] - 1, -1, -1):
        if weights[k] > 0.0:
            return k
    return weights.shape[0] - 1


@njit(cache=True)
def backward_sample(alpha, trans, uniforms, states):
    """Backward sampling of z_1..T given the forward pass (the FFBS second half)."""
    length, n = alpha.shape
    states[length - 1] = _draw(alpha[length - 1], uniforms[length - 1])
    weights = np.empty(n)
    for t in range(length - 2, -1, -1):
        nxt = states[t + 1]
        for k in range(n):
            weights[k] = alpha[t, k] * trans[k, nxt]
        states[t] = _draw(weights, uniforms[t])


@njit(cache=True)
def posteriors(log_b, start, trans, gamma):
    """Forward-backward entirely in log space (robust to observations that only an
    unreachable state explains): fills ``gamma`` (T, K) with p(z_t | y_1..T) and
    returns the log-likelihood."""
    n = log_b.shape[1]
    return expected_counts(log_b, np.log(start), np.log(trans), gamma, np.zeros((n, n)))


@njit(cache=True)
def viterbi(log_b, start, trans, path):
    """Most probable state path; returns its joint log-probability."""
    length, n = log_b.shape
    log_trans = np.log(trans)
    score = np.empty(n)
    new = np.empty(n)
    back = np.empty((length, n), dtype=np.int64)
    for k in range(n):
        score[k] = np.log(start[k]) + log_b[0, k]
    for t in range(1, length):
        for k in range(n):
            best = -np.inf
            arg = 0
            for j in range(n):
                value = score[j] + log_trans[j, k]
                if value > best:
                    best = value
                    arg = j
            new[k] = best + log_b[t, k]
            back[t, k] = arg
        score[:] = new
    arg = 0
    for k in range(1, n):
        if score[k] > score[arg]:
            arg = k
    path[length - 1] = arg
    for t in range(length - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return score[path[length - 1]]


@njit(cache=True)
def bank_step(sample, lags, n_lags, coef, chol_inv, log_norm, log_start, log_trans,
              orders, n_states, log_alpha, started, loglik, increment, log_b):
    """Advance M models by one sample (all in log space, O(M K^2 + M K d^2)).

    ``lags`` (r_max, d) holds the last samples, newest first, ``n_lags`` how many are
    valid. Model m waits until it has ``orders[m]`` lags; its first ready sample
    starts the recursion from ``log_start``. Updates ``log_alpha`` (M, K, normalised),
    ``loglik`` and ``increment`` (M,) in place; returns the new ``n_lags``.
    """
    n_models = coef.shape[0]
    dim = sample.shape[0]
    r_max = lags.shape[0]
    width = coef.shape[3]
    x = np.zeros(width)
    for lag in range(min(n_lags, r_max)):
        for i in range(dim):
            x[lag * dim + i] = lags[lag, i]
    x[width - 1] = 1.0
    resid = np.empty(dim)
    for m in range(n_models):
        if n_lags < orders[m]:
            increment[m] = 0.0
            continue
        n = n_states[m]
        for k in range(n):
            quad = 0.0
            for i in range(dim):
                acc = sample[i]
                for j in range(width):
                    acc -= coef[m, k, i, j] * x[j]
                resid[i] = acc
            for i in range(dim):
                acc = 0.0
                for j in range(i + 1):
                    acc += chol_inv[m, k, i, j] * resid[j]
                quad += acc * acc
            value = log_norm[m, k] - 0.5 * quad
            log_b[m, k] = value if value > LOG_DENSITY_FLOOR else LOG_DENSITY_FLOOR
        if not started[m]:
            for k in range(n):
                log_alpha[m, k] = log_start[m, k] + log_b[m, k]
            norm = _logsumexp(log_alpha[m, :n])
            for k in range(n):
                log_alpha[m, k] -= norm
            started[m] = True
        else:
            norm = _log_step(log_alpha[m, :n].copy(), log_trans[m, :n, :n], log_b[m, :n],
                             log_alpha[m, :n])
        increment[m] = norm
        loglik[m] += norm
    if r_max > 0:
        for lag in range(r_max - 1, 0, -1):
            for i in range(dim):
                lags[lag, i] = lags[lag - 1, i]
        for i in range(dim):
            lags[0, i] = sample[i]
    return min(n_lags + 1, r_max)


@njit(cache=True)
def expected_counts(log_b, log_start, log_trans, gamma, xi):
    """Forward-backward in log space for variational inference: fills ``gamma`` (T, K)
    with p(z_t | Y) and adds sum_t p(z_t = j, z_t+1 = k | Y) to ``xi`` (K, K). The
    transition and start weights may be sub-stochastic (exp E[log pi]); returns log Z."""
    length, n = log_b.shape
    log_alpha = np.empty((length, n))
    for k in range(n):
        log_alpha[0, k] = log_start[k] + log_b[0, k]
    total = _logsumexp(log_alpha[0])
    for k in range(n):
        log_alpha[0, k] -= total
    for t in range(1, length):
        total += _log_step(log_alpha[t - 1], log_trans, log_b[t], log_alpha[t])
    log_beta = np.zeros(n)
    new = np.empty(n)
    buffer = np.empty(n)
    ahead = np.empty(n)
    pair = np.empty((n, n))
    for t in range(length - 1, -1, -1):
        if t < length - 1:
            top = -np.inf
            for k in range(n):
                ahead[k] = log_b[t + 1, k] + log_beta[k]
                top = max(top, ahead[k])
            for k in range(n):
                ahead[k] -= top
            # p(z_t = j, z_t+1 = k | Y) from alpha_t, the transition and beta_t+1
            peak = -np.inf
            for j in range(n):
                for k in range(n):
                    pair[j, k] = log_alpha[t, j] + log_trans[j, k] + ahead[k]
                    peak = max(peak, pair[j, k])
            mass = 0.0
            for j in range(n):
                for k in range(n):
                    pair[j, k] = np.exp(pair[j, k] - peak)
                    mass += pair[j, k]
            for j in range(n):
                for k in range(n):
                    xi[j, k] += pair[j, k] / mass
            for j in range(n):
                for k in range(n):
                    buffer[k] = log_trans[j, k] + ahead[k]
                new[j] = _logsumexp(buffer)
            top = new.max()
            for j in range(n):
                log_beta[j] = new[j] - top if top > -np.inf else 0.0
        for k in range(n):
            buffer[k] = log_alpha[t, k] + log_beta[k]
        norm = _logsumexp(buffer)
        for k in range(n):
            gamma[t, k] = np.exp(buffer[k] - norm)
    return total
