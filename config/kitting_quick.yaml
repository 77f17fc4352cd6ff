# A small kitting experiment (`make demo QUICK=1`, and the tests): the same phases as
# config/kitting.yaml on a few runs, to see everything work in minutes. Its numbers
# are noisy; the default config's are the ones to compare with the book.
name: kitting-quick
jobs: 2
record:
  objects: 3
  nominal: {runs: 4, seed: 3000}
  anomalous: {runs: 8, seed: 4000, anomaly_rate: 0.35}
train:
  set: {n_iter: 40}
evaluate:
  diagnosis_methods: [features]
recovery:
  objects: 3
  accidental: {runs: 3, seed: 1000, anomaly_rate: 0.2}
  persistent: {runs: 3, seed: 2000}
timing:
  executions: 6
  repeats: 1
