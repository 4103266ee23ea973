"""The ToM predictor's LSTM: ``nn.LSTM`` against the unrolled ``torch.lstm_cell`` path, side by side in one run.

Usage::

    .venv/bin/python benchmarks/tom_unroll.py                   # module + TrustComm training on Intersection8-v1
    .venv/bin/python benchmarks/tom_unroll.py --timesteps 0     # the module only (seconds)

1. The module at the training shape (minibatch 2048 x 8 senders x 8 poses): forward + backward, then forward alone
   without autograd (what rollouts run), each as the median CPU time of ``--reps`` alternating repetitions.
2. ``trustcomm train`` of TrustComm on ``TrustComm/Intersection8-v1``, batched backend, large-batch learner (64
   worlds x 64 steps, minibatch 2048, 4 epochs) for ``--timesteps`` steps, once with each path (the same seed).

CPU time (``time.process_time``) is reported beside wall time: on a shared machine it is the steadier of the two.
``ToMPredictor.forward`` uses the unrolled cells under autograd and ``nn.LSTM`` otherwise; the reference row swaps
in a forward that always calls ``nn.LSTM`` (the code before the change).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from contextlib import contextmanager

import torch

from sb3_trustcomm.comm.tom import ToMPredictor


def _nn_lstm_forward(self: ToMPredictor, pose_history: torch.Tensor) -> torch.Tensor:
    b, n, t, p = pose_history.shape
    _, (h_last, _) = self.lstm(pose_history.reshape(b * n, t, p))
    return torch.tanh(self.fc(h_last[-1])).reshape(b, n, -1)


@contextmanager
def reference_path():
    """``ToMPredictor.forward`` as it was: ``nn.LSTM`` for both autograd and no-grad calls."""
    unrolled = ToMPredictor.forward
    ToMPredictor.forward = _nn_lstm_forward  # type: ignore[method-assign]
    try:
        yield
    finally:
        ToMPredictor.forward = unrolled  # type: ignore[method-assign]


def module_rows(reps: int) -> list[tuple[str, float, float]]:
    torch.manual_seed(0)
    tom = ToMPredictor(4, 16, 32)
    x = torch.rand(2048, 8, 8, 4) * 2 - 1
    times: dict[str, list[float]] = {"nn.LSTM": [], "unrolled": []}
    nograd: dict[str, list[float]] = {"nn.LSTM": [], "unrolled": []}
    for _ in range(reps):
        for name in times:
            ctx = reference_path() if name == "nn.LSTM" else _null()
            with ctx:
                tom.zero_grad()
                t0 = time.process_time()
                tom(x).sum().backward()
                times[name].append(time.process_time() - t0)
                with torch.no_grad():
                    t0 = time.process_time()
                    tom(x)
                    nograd[name].append(time.process_time() - t0)
    return [(n, statistics.median(times[n]), statistics.median(nograd[n])) for n in times]


@contextmanager
def _null():
    yield


def train_row(timesteps: int, reference: bool) -> tuple[float, float]:
    from sb3_trustcomm.config import load_config, validate_entry
    from sb3_trustcomm.experiment.training import train

    cfg = load_config("experiments/intersection_zero_shot/trustcomm_complete_ppo.yml", "TrustComm/Intersection8-v1", "ppo")
    large = {"backend": "batched", "n_envs": 64, "n_steps": 64, "batch_size": 2048, "n_epochs": 4}
    cfg = validate_entry({**cfg.raw, **large}, cfg.env_id, cfg.source, cfg.learner)
    with tempfile.TemporaryDirectory() as tmp, reference_path() if reference else _null():
        t0, c0 = time.perf_counter(), time.process_time()
        train(cfg, tmp, seed=0, total_timesteps=timesteps, checkpoint_freq=10**9, force=True)
        return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=7)
    parser.add_argument("--timesteps", type=int, default=8192, help="training steps per path (0: module only)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = module_rows(args.reps)
    print("ToM module, 2048 x 8 senders x 8 poses, median CPU ms over", args.reps, "reps")
    print("| path | forward + backward | forward, no autograd |\n|---|---|---|")
    for name, fb, fw in rows:
        print(f"| {name} | {1000 * fb:.0f} | {1000 * fw:.0f} |")
    ref, new = rows[0][1], rows[1][1]
    print(f"forward + backward: unrolled {ref / new:.2f}x faster\n")
    if args.timesteps > 0:
        print(f"TrustComm training, Intersection8-v1, batched, 64 x 64, minibatch 2048, 4 epochs, {args.timesteps} steps")
        print("| path | wall s | CPU s | steps per CPU s |\n|---|---|---|---|")
        out = {}
        for name, reference in (("nn.LSTM", True), ("unrolled", False)):
            wall, cpu = train_row(args.timesteps, reference)
            out[name] = cpu
            print(f"| {name} | {wall:.1f} | {cpu:.1f} | {args.timesteps / cpu:.0f} |")
        print(f"training: unrolled takes {100 * (1 - out['unrolled'] / out['nn.LSTM']):.0f} % less CPU time")


if __name__ == "__main__":
    main()
