# Model families for skill introspection and their hyper-parameters.
# Each family names an estimator class of smach_introspection.models; every other key
# is a constructor argument of that class (see its docstring). Anything left out takes
# the class default, and the emission priors always come from the training data
# (nu = d + 2, Delta from the empirical / VAR-residual covariance, M = 0; see
# models/emissions.py:prior_from_data). Load with models.config.load_model_config().
families:
  hmm:                       # parametric baseline, EM (the book's hmmlearn baseline)
    class: GaussianHMM
    n_states: 5
    covariance_type: full
    n_iter: 100
  shdp:                      # sticky HDP-HMM, Gaussian emissions
    class: StickyHDPHMM
    n_states: 5              # weak-limit truncation K (book 4.6.3: 5 for monitoring)
    n_iter: 300              # Gibbs sweeps; the best draw after burn-in is kept
    kappa: 50.0              # sticky bias (book 4.6.3); null = learn it through rho
    alpha_kappa_prior: [1.0, 0.01]   # Gamma(shape, rate) on alpha (book 3.5)
    gamma_prior: [1.0, 0.01]         # Gamma(shape, rate) on gamma
    scale_factor: 1.0        # s_F: E[Sigma] = s_F x empirical covariance
    prior_strength: 1.0      # weight of the prior mean, in samples (NIW kappa_0)
  shdp-var:                  # sticky HDP-VAR(r)-HMM
    class: StickyHDPVARHMM
    order: 1                 # r (book 3.5 used 2, chapter 4 used 1)
    n_states: 5
    n_iter: 300
    kappa: 50.0
    alpha_kappa_prior: [1.0, 0.01]
    gamma_prior: [1.0, 0.01]
    scale_factor: 1.0
    prior_strength: 1.0      # book 3.5's K = 10 I is 10: better on tiny data (few, short runs)
    # covariance_type: diag  # held out, diag beat full on the real 16-D Baxter skill

# Model selection (book 5.5 Alg. 1): k-fold over sequences, restarts per fold, keep the
# fit with the best held-out log-likelihood per sample.
selection:
  n_folds: 3
  n_restarts: 3
  n_jobs: -1                 # joblib: -1 = all cores
