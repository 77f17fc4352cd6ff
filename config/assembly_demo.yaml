# The assembly experiment `make demo TASK=assembly` runs (smach-introspection demo)
# before the live runs, when its folder has no models yet: config/kitting_demo.yaml with
# the task changed (the default config's phases on fewer runs). The assembly scene holds
# one peg per run: `objects` does not change it. Its numbers are noisier than the
# default config's.
name: assembly-demo
task: assembly
jobs: 2
record:
  objects: 3
  nominal: {runs: 12, seed: 3000}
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
