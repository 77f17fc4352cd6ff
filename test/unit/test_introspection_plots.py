"""The one-pass ROC of the mu - c sigma detector, and the signal figure."""
import numpy as np

from smach_introspection.introspection.evaluation import Execution, HeldOutTrace
from smach_introspection.introspection.plots import roc_over_c

TIMES = np.arange(0.0, 5.0, 0.1)


def _trace(z_peak_at, peak, anomaly=()):
    z = np.zeros(len(TIMES))
    z[int(round(z_peak_at * 10))] = peak
    return HeldOutTrace("s", Execution(TIMES, np.zeros((len(TIMES), 1)), tuple(anomaly)),
                        np.zeros(len(TIMES)), z, {}, {})


def test_roc_counts_an_execution_as_flagged_exactly_below_its_peak_z():
    traces = [_trace(2.0, 1.5), _trace(2.0, 4.0),                  # nominal: peaks 1.5, 4
              _trace(3.0, 6.0, (3.0,)), _trace(0.5, 9.0, (3.0,))]   # caught; only early
    roc = roc_over_c(traces, tolerance=1.0, constants=np.array([0.0, 2.0, 5.0, 7.0]))
    np.testing.assert_allclose(roc["false_positive_rate"], [1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(roc["recall"], [0.5, 0.5, 0.5, 0.0])   # the early one never


def test_the_signal_figure_is_written_and_its_figure_closed(tmp_path):
    from smach_introspection.introspection.plots import plot_signals

    def anomalous(label, onset):
        force = np.where(TIMES > onset, 20.0, 1.0)[:, None]
        flags = {"gradient": TIMES > onset + 0.05}
        return HeldOutTrace("reach", Execution(TIMES, force, (onset,), (label,)),
                            np.zeros(len(TIMES)), np.zeros(len(TIMES)), flags, {})
    traces = [anomalous("human_collision", 1.0), anomalous("human_collision", 2.0),
              anomalous("tool_collision", 3.0), _trace(2.0, 1.0)]
    path = plot_signals(traces, "gradient", ["wrench.force.norm"], tmp_path / "s.png", 4)
    assert path.stat().st_size > 5000 and path.read_bytes()[:4] == b"\x89PNG"
    import matplotlib.pyplot as plt
    assert not plt.get_fignums()      # closed: a long experiment does not pile up figures
