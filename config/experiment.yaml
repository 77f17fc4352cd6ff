# The default experiment of every task: `smach-introspection experiment --task NAME
# --out DIR` (pipeline/experiment.py; --task replaces task: below). Every key is optional (the
# defaults are the values below); an unknown key is an error. Changing a section redoes the phases that
# read it, and those after them that depend on them; the others are kept.
name: experiment
task: kitting                # a registered task name or package.module:attr; --task overrides it
jobs: 2                      # processes for recordings, folds and the two recovery runs

skills:                      # one scripted kinesthetic demonstration per skill -> DMP
  seed: 0

record:                      # executions of the task in simulation, a cell (seed) per run
  objects: 4                 # objects per run (1-6)
  nominal:
    runs: 16                 # 8 flagged 6.5 % of the held-out nominal executions (F1 0.907,
                             # accidental recovery 0.953, strict 0.837); 16 flag 3.4 % (F1
                             # 0.925, 0.977, strict 0.922), for about a minute more
    seed: 3000
    anomaly_rate: 0.0
  anomalous:
    runs: 48
    seed: 4000
    anomaly_rate: 0.35       # probability of an anomaly per skill execution
    anomalies: random        # every label of the task, accidental, or a comma list of them
                             # (see `record --help`)
  diagnosis:                 # more runs, kept for their anomalous executions only (the
    runs: 192                # diagnoser's windows): a run's nominal executions come before
    seed: 5000               # its first anomaly, so mostly the first object's, and 240
    anomaly_rate: 0.35       # runs of them skewed the skill models (7.0 % of nominal
    anomalies: random        # executions flagged instead of 3.4 %). Diagnosis with the 48
                             # anomalous runs' windows alone: 0.947, with these 0.977;
                             # runs 0 for none. Seeds must not overlap the other recordings'

train:                       # as `smach-introspection train`
  model: shdp-var            # a family of config/models.yaml
  set: {}                    # model parameter overrides; {n_iter: 100} trains 3x faster,
                             # measured here with ~10% more recovery attempts (false alarms)
  window: 0.2                # +- s of the diagnoser's windows
  channels: all
  detectors: [gradient, hidden_state, loglik]
  diagnoser: features        # window-feature ensemble; or hmm (one HMM per class)
  calibration_folds: 3
  seed: 0
  false_alarm: null          # the detectors' target share of nominal executions flagged
                             # (null: theirs, 0.01). Measured with 8 nominal runs: 0.001 flags 2.7 %
                             # of the held-out nominal executions instead of 6.2 % (F1 0.914
                             # vs 0.907) but misses more lid contacts: the persistent runs then
                             # completed 18 of 21 instead of 21, the accidental ones no better

evaluate:                    # folds over recorded runs
  folds: 3
  seed: 0
  identification_models: [shdp-var]
  detection_models: [shdp-var]          # e.g. [shdp-var, shdp, hmm] for Table 4.5 side by side
  detection_headline: gradient+level    # summary.json's detection_f1: the live detectors
  tolerance: 1.0                        # s around a labelled onset that a flag must fall in
  diagnosis_methods: [features, random_forest, gaussian_nb]   # the first is the headline
  diagnosis_folds: 5
  diagnosis_window: 0.2
  diagnosis_learning_curve: [0.25, 0.5, 0.75]   # shares of each training fold the headline
                                        # diagnoser is also trained on: the report's table
                                        # says whether more anomalous runs would still pay

recovery:                    # task runs with the recovery manager, learning run to run
  objects: 4
  accidental:                # random accidental anomalies, undone by reverse execution
    runs: 50
    seed: 1000
    anomaly_rate: 0.1
  persistent:                # the box's lid raised in every run: taught once, then passed
    runs: 21
    seed: 2000

timing:                      # the online path's cost, replayed on nominal executions
  executions: 20
  repeats: 3
