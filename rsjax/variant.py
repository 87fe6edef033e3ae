"""What an algorithm is to the core: a declared ``Variant`` whose hooks ``rsjax.sac`` and
``rsjax.train`` call at trace time (docs/baselines.md, "Adding an algorithm").

Every hook is optional; ``None`` means SAC's behaviour, and a hook left out is
not traced at all, so SAC and RS-SAC compile exactly the code they need. The
hooks receive the static ``Networks``, the config (whose tunable leaves may be
traced in a sweep) and explicit keys; they are pure functions of pytrees.

    context_sampler(cfg, env) -> sample(key, params) -> params
        per-episode context-process parameters (used at every reset)
    init_extra(nets, key, cfg) -> extra
        the algorithm's own state (``TrainState.extra``), e.g. a second agent
    behaviour(nets, extra, obs, action, key, cfg) -> (action, stats)
        the executed action given the agent's sampled one; stats: per-iteration sums
    target_obs(nets, agent, next_obs, key, cfg) -> next_obs
        the input at which E7's nominal next value is taken (``key``: the target's key)
    mix_target(nets, agent, extra, batch, key, cfg, y) -> y
        the critic target after E7
    actor_obs(nets, actor, critic, obs, key, cfg) -> obs
        the input of the actor loss (the temperature still sees the data's inputs)
    update_extra(nets, extra, agent, batch, key, cfg, update_index) -> (extra, metrics)
        after every agent update
    chunk_metrics(stats, env_steps) -> dict
        the algorithm's chunk metrics from the chunk's per-iteration stats
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping, Optional


@dataclasses.dataclass(frozen=True, eq=False)     # hashed by identity (a jit static)
class Variant:
    name: str
    summary: str                                   # one line: what it is (CLI help, docs)
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)   # config defaults it sets
    check: Optional[Callable] = None               # check(cfg): raise ValueError naming the problem
    robust: bool = False                           # build E7's K perturbed term (when cfg.K > 0)
    fields: tuple = ()                             # config fields only this algorithm reads
    context_sampler: Optional[Callable] = None
    init_extra: Optional[Callable] = None
    behaviour: Optional[Callable] = None
    target_obs: Optional[Callable] = None
    mix_target: Optional[Callable] = None
    actor_obs: Optional[Callable] = None
    update_extra: Optional[Callable] = None
    summed: tuple = ()                             # per-update metrics summed (not averaged) per iteration
    chunk_metrics: Optional[Callable] = None
