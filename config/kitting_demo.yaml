# The experiment `make demo` runs (smach-introspection demo) before the live runs, when
# its folder has no models yet: the phases of config/kitting.yaml on fewer runs, sized to
# fit the demo's 10 minutes on 2 cores. Its numbers are noisier than the default
# config's, which are the ones to compare with the book.
name: kitting-demo
jobs: 2
record:
  objects: 4
  nominal: {runs: 6, seed: 3000}
  anomalous: {runs: 20, seed: 4000, anomaly_rate: 0.35}
train:
  set: {n_iter: 100}
evaluate:
  diagnosis_methods: [features]
recovery:
  objects: 4
  accidental: {runs: 6, seed: 1000, anomaly_rate: 0.1}
  persistent: {runs: 5, seed: 2000}
timing:
  executions: 8
  repeats: 1
  long_run: 5000
