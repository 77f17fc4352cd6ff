# The experiment `make demo` runs (smach-introspection demo) before the live runs, when
# its folder has no models yet: the phases of config/experiment.yaml on fewer runs, sized to
# fit the demo's 10 minutes on 2 cores (about 2.5 of them). Its numbers are noisier than
# the default config's, which are the ones to compare with the book.
name: demo
task: kitting
jobs: 2
record:
  objects: 3
  nominal: {runs: 12, seed: 3000}    # 6 flagged 7.1 % of held-out nominal executions, 12 flag 4.1 % (+30 s)
  anomalous: {runs: 18, seed: 4000, anomaly_rate: 0.35}
  diagnosis: {runs: 0}               # no runs for the diagnoser alone
train:
  set: {n_iter: 80}
evaluate:
  folds: 2
  diagnosis_methods: [features]
recovery:
  objects: 3
  accidental: {runs: 5, seed: 1000, anomaly_rate: 0.1}
  persistent: {runs: 4, seed: 2000}
timing:
  executions: 8
  repeats: 1
  long_run: 5000
