"""Cost of the whole online introspection path per sample, on one core.

How to run: ``.venv/bin/python bench/introspection.py [--length N] [--skills S]``.

Per sample of an 83-channel raw stream: the feature pipeline (the book's 18-D vector,
the gripper width and the 7 external joint torques with their norm: 27-D,
standardised), skill identification over S skill models stepped together (one
``FilterBank``), and the running skill's monitor (its online filter with the gradient and
hidden-state detectors, and its level watch: a sticky HDP-HMM on the gripper and tactile
channels with its gradient and end-state detectors). The skill models are sticky
HDP-VAR(1)-HMMs (K = 5, the monitoring truncation of the book 4.6.3) fitted briefly on
synthetic raw streams: their cost does not depend on how well they fit.

Peer, measured on the same samples in the same run: the same path written plainly —
features by the vectorised ``transform`` on one row, one ``OnlineFilter`` per skill model
stepped one after another. Also printed: the cost over the first and the last 1000
samples of the stream (flat = O(1) per sample) and the share of the 10 ms period of a
100 Hz sensor that the path takes. Then ``bench/buffer.py`` (its short run; skip with
``--no-buffer``) gives the Redis buffer's sustained rate against a naive client. Every
figure is measured in this run.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from smach_introspection.features import FeatureExtractor, FeaturePipeline  # noqa: E402
from smach_introspection.features.raw import RAW_CHANNELS  # noqa: E402
from smach_introspection.pipeline.online_timing import online_step, plain_step  # noqa: E402
from smach_introspection.features.channel_sets import level_channels  # noqa: E402
from smach_introspection.introspection.introspector import (  # noqa: E402
    LevelWatch, SkillIntrospector)
from smach_introspection.models import StickyHDPHMM, StickyHDPVARHMM  # noqa: E402

CLOCK = time.perf_counter
WINDOW = 1000


def raw_stream(length: int, seed: int) -> np.ndarray:
    """Smooth random raw frames (a random walk per channel), every raw channel."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.05, (length, len(RAW_CHANNELS)))
    return np.cumsum(steps, axis=0) + rng.normal(0.0, 1.0, len(RAW_CHANNELS))


def build(n_skills: int, seed: int):
    pipeline = FeaturePipeline(FeatureExtractor())
    training = [raw_stream(300, seed + i) for i in range(6)]
    pipeline.fit(training)
    level = LevelWatch(level_channels("auto", pipeline.feature_names),
                       StickyHDPHMM(n_states=5, n_iter=20))
    introspectors = {}
    for s in range(n_skills):
        runs = [pipeline.transform(raw_stream(200, 100 * s + i)) for i in range(4)]
        introspectors[f"skill{s}"] = SkillIntrospector(
            StickyHDPVARHMM(n_states=5, n_iter=20), {"gradient": {}, "hidden_state": {}},
            calibration_folds=0, random_state=s, level=level).fit(runs)
    return pipeline, introspectors


def ours(pipeline, introspectors):
    return online_step(pipeline, introspectors, next(iter(introspectors)))


def plain(pipeline, introspectors):
    return plain_step(pipeline, introspectors, next(iter(introspectors)))


def per_sample(make_step, stream: np.ndarray, repeats: int) -> np.ndarray:
    """Per-sample cost (s) in blocks of 100 samples, median over ``repeats`` passes."""
    blocks = np.empty((repeats, len(stream) // 100))
    for r in range(repeats):
        step = make_step()
        for b in range(blocks.shape[1]):
            chunk = stream[b * 100:(b + 1) * 100]
            t0 = CLOCK()
            for raw in chunk:
                step(raw)
            blocks[r, b] = (CLOCK() - t0) / 100
    return np.median(blocks, axis=0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--length", type=int, default=20000, help="stream samples (20000)")
    parser.add_argument("--skills", type=int, default=6, help="skill models (6)")
    parser.add_argument("--repeats", type=int, default=5, help="timing passes (5)")
    parser.add_argument("--peer-samples", type=int, default=3000,
                        help="samples timed for the plain peer (3000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-buffer", action="store_true",
                        help="skip the Redis buffer's rate (bench/buffer.py --quick)")
    args = parser.parse_args()
    if args.length < 2 * WINDOW or args.peer_samples < 100:
        parser.error(f"--length must be >= {2 * WINDOW} and --peer-samples >= 100")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    started = CLOCK()
    pipeline, introspectors = build(args.skills, args.seed)
    stream = raw_stream(args.length, args.seed + 999)
    warm = ours(pipeline, introspectors)
    t0 = CLOCK()
    warm(stream[0])
    plain(pipeline, introspectors)(stream[0])
    print(f"one core, {args.skills} skill models (sticky HDP-VAR(1)-HMM, K = 5, "
          f"d = {pipeline.n_features}), "
          f"gradient + hidden-state detectors, level watch on "
          f"{len(level_channels('auto', pipeline.feature_names))} channels; "
          f"first sample (compile or cache load) "
          f"{(CLOCK() - t0) * 1e3:.0f} ms, excluded")
    cost = per_sample(lambda: ours(pipeline, introspectors), stream, args.repeats)
    peer = per_sample(lambda: plain(pipeline, introspectors), stream[:args.peer_samples],
                      max(1, args.repeats // 2))
    ours_on_peer = float(cost[:len(peer)].mean())
    mean = float(cost.mean())
    early = float(cost[:WINDOW // 100].mean())
    late = float(cost[-WINDOW // 100:].mean())
    print(f"whole path: {mean * 1e6:.1f} us per sample (mean over {args.length} samples)")
    print(f"vs plain peer on the first {args.peer_samples} samples: {peer.mean() * 1e6:.1f} us "
          f"per sample = {peer.mean() / ours_on_peer:.1f}x ours ({ours_on_peer * 1e6:.1f} us "
          f"there)")
    print(f"flatness: [0, {WINDOW}) {early * 1e6:.1f} us, [{args.length - WINDOW}, "
          f"{args.length}) {late * 1e6:.1f} us: ratio late/early = {late / early:.3f}")
    print(f"share of a 100 Hz period (10 ms): {mean / 0.01:.4f}; target <= 100 us per "
          f"sample: {'met' if mean <= 100e-6 else 'NOT met'} ({mean / 100e-6:.2f} of it)")
    if not args.no_buffer:
        run = subprocess.run([sys.executable, str(Path(__file__).with_name("buffer.py")),
                              "--quick"], capture_output=True, text=True, timeout=300)
        lines = [line for line in run.stdout.splitlines() if "sustained rate" in line]
        if run.returncode != 0 or not lines:
            print(f"Redis buffer bench failed ({run.returncode}): {run.stderr.strip()[-500:]}")
            return 1
        print(lines[-1].strip() + " (bench/buffer.py --quick)")
    print(f"total {CLOCK() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
