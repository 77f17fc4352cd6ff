# A small assembly experiment (`make demo TASK=assembly QUICK=1`): config/kitting_quick.yaml
# with the task changed, the default config's phases on a few runs, to see everything
# work. The assembly scene holds one peg per run: `objects` does not change it. Its
# numbers are noisy; the default config's are the ones to compare.
name: assembly-quick
task: assembly
jobs: 2
record:
  objects: 2
  nominal: {runs: 4, seed: 3000}
  anomalous: {runs: 8, seed: 4000, anomaly_rate: 0.35}
  diagnosis: {runs: 0}               # no runs for the diagnoser alone
train:
  set: {n_iter: 40}
evaluate:
  folds: 2
  diagnosis_methods: [features]
  diagnosis_learning_curve: []       # a few seconds of the three minutes
recovery:
  objects: 2
  accidental: {runs: 2, seed: 1000, anomaly_rate: 0.2}
  persistent: {runs: 2, seed: 2000}
timing:
  executions: 4
  repeats: 1
  long_run: 2000
