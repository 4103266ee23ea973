"""Named pretraining recipes: learner settings a zoo entry selects with ``recipe: <name>``.

A recipe is a set of zoo keys (PPO hyper-parameters, the rollout shape, network widths) that the entry's own keys
override, the way rl-zoo's ``default`` entry works: an entry with ``recipe: operating_point`` and nothing else about
the learner trains with the recipe; an entry that also writes ``n_epochs: 4`` trains with 4 epochs. ``policy_kwargs``
are merged key by key (the entry's win). The expansion happens when the entry is validated, and the run's saved
``config.yml`` holds the expanded keys beside ``recipe``, so a run folder keeps meaning what it trained with even if a
recipe's definition changes later.

Recipes (the measurements behind them: ``benchmarks/time_to_target.py`` and ``docs/notes/operating_point.md``):

* ``baseline`` -- the large-batch learner of the batched backend's pretraining (64 worlds x 64 steps, minibatch 2048,
  4 epochs: 8 gradient steps per 4096-sample rollout, widths 64).
* ``operating_point`` -- the same rollout with 5x the gradient steps (minibatch 1024, 10 epochs: 40 per rollout) and
  twice the width (encoder, actor and critic latents 128).
* ``operating_point_anneal`` -- ``operating_point`` with the learning rate decaying linearly from 1e-4 to 0 over the
  run (rl-zoo's ``lin_1e-4``). Meant as a warm-started second stage (a campaign's ``pretrain.init_from``, or
  ``trustcomm train --init-from``) for cells that reach 96-98 % with ``operating_point`` and then swing by a few points
  between evaluations at its fixed rate of 3e-4; the decay runs over the stage's own budget.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RECIPES", "Recipe", "apply_recipe"]


@dataclass(frozen=True)
class Recipe:
    """One pretraining recipe: the zoo keys it sets (``policy_kwargs`` separately, merged key by key)."""

    name: str
    n_envs: int = 64
    n_steps: int = 64
    batch_size: int = 2048
    n_epochs: int = 4
    learning_rate: float | str = 3e-4  # a float or rl-zoo's 'lin_<x>' schedule
    gamma: float = 0.97
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    policy_kwargs: Mapping[str, Any] = field(default_factory=dict)
    summary: str = ""

    def entry(self) -> dict[str, Any]:
        """The zoo keys of this recipe, as a plain dict (``policy_kwargs`` included)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("name", "summary")}
        out["policy_kwargs"] = dict(self.policy_kwargs)
        return out


RECIPES: dict[str, Recipe] = {
    r.name: r
    for r in (
        Recipe("baseline", summary="64 x 64 rollout, minibatch 2048, 4 epochs, widths 64"),
        Recipe(
            "operating_point",
            batch_size=1024,
            n_epochs=10,
            policy_kwargs={"hidden_dim": 128, "latent_dim": 128, "critic_dim": 128},
            summary="64 x 64 rollout, minibatch 1024, 10 epochs, widths 128",
        ),
        Recipe(
            "operating_point_anneal",
            batch_size=1024,
            n_epochs=10,
            learning_rate="lin_1e-4",
            policy_kwargs={"hidden_dim": 128, "latent_dim": 128, "critic_dim": 128},
            summary="operating_point with the learning rate decaying linearly 1e-4 -> 0 (a warm-started second stage)",
        ),
    )
}


def apply_recipe(entry: Mapping[str, Any]) -> dict[str, Any]:
    """``entry`` with its ``recipe`` expanded under its own keys (a copy; an entry without ``recipe`` is unchanged).

    :raises KeyError: for an unknown recipe name (the caller turns it into a ConfigError naming the key).
    """
    out = copy.deepcopy(dict(entry))
    name = out.get("recipe")
    if name is None:
        return out
    recipe = RECIPES[name]
    merged = recipe.entry()
    own_kwargs = out.get("policy_kwargs") or {}
    for key, value in out.items():
        if key != "policy_kwargs":
            merged[key] = value
    merged["policy_kwargs"] = {**merged["policy_kwargs"], **dict(own_kwargs)}
    return merged
