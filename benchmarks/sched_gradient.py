"""What the learned graph's ``sched_gradient="marginal"`` costs against ``"masked"``: one MAGIC update's forward and
backward pass at the operating-point recipe's minibatch, the two rows alternating.

Usage::

    .venv/bin/python benchmarks/sched_gradient.py            # minibatch 1024 teams x 4 agents, hidden 128
    .venv/bin/python benchmarks/sched_gradient.py --repeats 5

The network is :class:`~sb3_trustcomm.policies.networks.MagicNetwork` as ``magic_op_learned.yml`` builds it (hidden /
latent / critic 128, messages 16, learned graph), in training mode, on random observations (90 features per agent,
4 pose features, 70 % of the pairs in range); the rows differ only in ``sched_gradient`` (same weights). Reports the
median CPU time (``time.process_time``: steadier than wall time on a shared machine) per forward + backward and that
the forward outputs are equal.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from sb3_trustcomm.policies.networks import CommObs, MagicNetwork


def _batch(b: int, n: int, obs_dim: int, pose_dim: int) -> CommObs:
    g = torch.Generator().manual_seed(0)
    pose = torch.rand(b, n, pose_dim, generator=g)
    comm = ((torch.rand(b, n, n, generator=g) < 0.7).float() * (1.0 - torch.eye(n))).contiguous()
    return CommObs(torch.randn(b, n, obs_dim, generator=g), pose, pose.unsqueeze(2).repeat(1, 1, 4, 1), comm,
                   torch.ones(b, n), torch.zeros(b, n))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    kwargs = dict(hidden_dim=128, msg_dim=16, latent_dim=128, critic_dim=128)
    torch.manual_seed(0)
    nets = {name: MagicNetwork(4, 90, 4, sched_gradient=name, **kwargs) for name in ("masked", "marginal")}
    nets["marginal"].load_state_dict(nets["masked"].state_dict())
    obs = _batch(args.batch, 4, 90, 4)
    times: dict[str, list[float]] = {name: [] for name in nets}
    outs = {}
    for _ in range(args.repeats):
        for name, net in nets.items():
            net.zero_grad()
            start = time.process_time()
            out = net(obs)
            (out.latent_pi.sum() + out.latent_vf.sum()).backward()
            times[name].append(time.process_time() - start)
            outs[name] = out.latent_pi.detach()
    for name, row in times.items():
        print(f"{name:9s} forward + backward: median {1e3 * statistics.median(row):.1f} ms CPU")
    print("forward outputs equal:", torch.equal(outs["masked"], outs["marginal"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
