"""Training configuration: one frozen pytree dataclass whose fields are each declared once
(default, help, valid range) (rejax's config pytree, CleanRL's documented ``Args``).

Static fields (``static=True``: ``pytree_node=False``) fix shapes and code paths:
changing one recompiles. Tunable scalars are pytree LEAVES, so ``jax.vmap``
over a stacked batch of configs sweeps them in one compile; they are exactly
the sweepable fields. ``validate``, the CLI flags (``rsjax.cli``) and sweep's
list are generated from the declarations below.

Defaults are the paper's values (docs/method.md) except the budget fields
(``total_steps``, ``learning_starts``, ``buffer_size``), sized for a few
minutes on a 2-core CPU; ``paper_config`` (or the CLI's ``--paper``) gives the
paper's budget. The ``TASK_FIELDS`` left out (``mu``/``sigma``: the task's
nominal context process; ``reward_scale``, ``obs_transform``) take the task's
values, and the DR range the task's (``envs_mjx.spec``): ``make_config`` fills
a DR bound left out (NaN, written as null in JSON) with the task's for an
algorithm that reads the range, and ``validate`` refuses one still NaN there.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Tuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from rsjax.networks import OBS_TRANSFORMS

_NAN = float("nan")
TARGET_DTYPES = ("auto", "float32", "bfloat16")
ACTOR_CRITICS = ("updated", "previous")
DR_FIELDS = ("dr_mu_low", "dr_mu_high", "dr_sigma_low", "dr_sigma_high")
TASK_FIELDS = ("mu", "sigma", "reward_scale", "obs_transform")     # default: the task spec's attribute of the same name


def param(default, help, *, static=False, check=None, what=None, flag=None, low=None, range_flag=None,
          choices=None, later=False):
    """Declare a config field: ``check`` = (predicate on an array, "must be ..."); ``what``: a
    short gloss for error messages; ``low``: the least value of an integer field; ``flag``: the
    CLI name if not the field's; ``range_flag``: the two fields LOW HIGH of one CLI flag;
    ``choices``: the values a (static, string) field may take; ``later``: added after the
    checkpoint fingerprint was fixed, so left out of it while at its default (a run folder
    written before the field existed still resumes; ``rsjax.checkpoint.fingerprint``)."""
    return struct.field(pytree_node=not static, default=default,
                        metadata=dict(help=help, check=check, what=what, flag=flag, low=low,
                                      range_flag=range_flag, choices=choices, later=later))


_ge0 = (lambda a: a >= 0, "must be >= 0")
_gt0 = (lambda a: a > 0, "must be > 0")
_unit = (lambda a: (a >= 0) & (a < 1), "must be in [0, 1)")


@struct.dataclass
class Config:
    # --- static: shapes and code paths -----------------------------------------------
    env: str = param("hopper_acc", "task (envs_mjx registry)", static=True)
    algo: str = param("rs_sac", "algorithm (rsjax.algos registry)", static=True)
    K: int = param(16, "number of perturbed next contexts (E6)", static=True, low=0)
    hidden: Tuple[int, ...] = param((256, 256), "hidden layer sizes of actor and critics", static=True)
    batch_size: int = param(256, "minibatch size", static=True, low=1)
    num_envs: int = param(1, "parallel environments", static=True, low=1)
    updates_per_step: int = param(1, "gradient updates per vectorised env step", static=True, low=1)
    total_steps: int = param(10_000, "total env steps (all envs together)", static=True, low=1, flag="steps")
    learning_starts: int = param(1_000, "random-action env steps before updates begin", static=True, low=0)
    chunk_steps: int = param(1_000, "env steps per jitted chunk (one progress line and checkpoint grain)",
                             static=True, low=1)
    buffer_size: int = param(1_000_000, "replay capacity (allocated: at most the run's env steps)",
                             static=True, low=1)
    target_dtype: str = param("auto", "matmul input precision of the K perturbed target evaluations "
                              "(float32 accumulation); 'auto': bfloat16 on a GPU, a TPU or a CPU with AMX or AVX512-BF16, "
                              "float32 elsewhere (rsjax.hardware), resolved when the config is built, so "
                              "config.json and the checkpoint record the resolved dtype", static=True,
                              choices=TARGET_DTYPES)
    actor_critic: str = param("updated", "critic the actor loss reads: 'updated' (after this update's "
                              "critic step, as SB3 and CleanRL) or 'previous' (before it, as brax and the "
                              "original SAC: the two steps are then independent and XLA runs them side by "
                              "side; docs/method.md)", static=True, choices=ACTOR_CRITICS, later=True)
    obs_transform: str = param("identity", "what the networks see of an observation: 'identity', or "
                               "'symlog' = sign(x) log(1 + |x|) per entry, for unbounded entries such as "
                               "the inventory's stock (the env, buffer and perturbations keep raw "
                               "observations; docs/envs_tasks.md) (default: the task's)", static=True,
                               choices=OBS_TRANSFORMS, later=True)
    pr_ratio: int = param(10, "pr_sac: agent updates per adversary policy update (its critic learns "
                          "at every update)", static=True, low=1)
    sc_target: bool = param(True, "sc_sac: also take the critic's next value at the worst-case input",
                            static=True)
    # --- tunable leaves (sweepable) --------------------------------------------------
    beta: float = param(0.3, "weight of the robust softmin term (E7)", check=_unit)
    c: float = param(0.5, "noise clip: perturbed contexts z' + U(-c, c) (E6)", check=_ge0, what="noise clip")
    tau: float = param(0.01, "softmin temperature (E5)", check=_gt0)
    gamma: float = param(0.99, "discount", check=_unit)
    actor_lr: float = param(3e-4, "actor learning rate", check=_gt0)
    critic_lr: float = param(3e-4, "critic learning rate", check=_gt0)
    alpha_lr: float = param(3e-4, "temperature learning rate", check=_gt0)
    polyak: float = param(5e-3, "Polyak coefficient of the target critics",
                          check=(lambda a: (a > 0) & (a <= 1), "must be in (0, 1]"))
    init_alpha: float = param(1.0, "initial entropy temperature", check=_gt0)
    reward_scale: float = param(1.0, "the learner's reward multiplier: the replay buffer holds reward x "
                                "reward_scale and the RS softmin temperature is tau x reward_scale, so the "
                                "target is the unscaled one x reward_scale; reported returns are unscaled "
                                "(default: the task's)", check=_gt0, later=True)
    mu: float = param(0.0, "training context process: mean of the per-step context change "
                      "(default: the task's nominal)")
    sigma: float = param(0.2, "training context process: its standard deviation (default: the task's "
                         "nominal)", check=_ge0)
    dr_mu_low: float = param(_NAN, "dr_sac: range of the per-episode mu (default: the task's)",
                             range_flag="dr-mu")
    dr_mu_high: float = param(_NAN, "", range_flag="dr-mu")
    dr_sigma_low: float = param(_NAN, "dr_sac: range of the per-episode sigma (default: the task's)",
                                range_flag="dr-sigma")
    dr_sigma_high: float = param(_NAN, "", range_flag="dr-sigma")
    pr_prob: float = param(0.1, "pr_sac: probability that the adversary's action is executed",
                           check=(lambda a: (a >= 0) & (a <= 1), "must be in [0, 1]"), what="adversary probability")
    sc_epsilon: float = param(0.005, "sc_sac: radius of the L-inf ball of input perturbations", check=_ge0,
                              what="perturbation radius")

    # derived static quantities -------------------------------------------------------
    @property
    def prefill_iters(self) -> int:
        return math.ceil(self.learning_starts / self.num_envs)

    @property
    def chunk_iters(self) -> int:
        return max(1, self.chunk_steps // self.num_envs)

    @property
    def num_chunks(self) -> int:
        learn = max(0, self.total_steps - self.prefill_iters * self.num_envs)
        return math.ceil(learn / (self.chunk_iters * self.num_envs))

    @property
    def robust(self) -> bool:
        """Whether the perturbed-context term of E7 is built at all (static)."""
        from rsjax import algos
        return algos.get(self.algo).robust and self.K > 0


FIELDS = {f.name: f for f in dataclasses.fields(Config)}
STATIC_FIELDS = tuple(n for n, f in FIELDS.items() if not f.metadata.get("pytree_node", True))
TUNABLE_FIELDS = tuple(n for n, f in FIELDS.items() if f.metadata.get("pytree_node", True))


def _array(name, v):
    """v as a float array, or None when traced (a sweep: checked before stacking)."""
    if isinstance(v, jax.core.Tracer):
        return None
    if isinstance(v, (list, tuple, dict, str, bool)):      # (a population's stacked leaves are arrays)
        raise ValueError(f"{name} must be a number, got {v!r}")
    try:
        return np.asarray(v, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None


def validate(cfg: Config) -> Config:
    """Raise ValueError naming the problem for any out-of-range setting."""
    import envs_mjx
    from rsjax import algos

    if cfg.env not in envs_mjx.NAMES:
        raise ValueError(f"unknown env {cfg.env!r}; known envs: {', '.join(envs_mjx.NAMES)}")
    variant = algos.get(cfg.algo)
    for name, f in FIELDS.items():
        v = getattr(cfg, name)
        md = f.metadata
        if md["choices"] is not None and v not in md["choices"]:
            raise ValueError(f"{name} must be one of {', '.join(md['choices'])}, got {v!r}")
        if name in TUNABLE_FIELDS:
            arr = _array(name, v)
            if arr is None:
                continue
            if name in DR_FIELDS:       # NaN: "the task's", filled by make_config for an algorithm that reads it
                if np.any(np.isinf(arr)):
                    raise ValueError(f"{name} must be finite (or NaN for the task's default), got {v!r}")
                if name in variant.fields and np.any(np.isnan(arr)):
                    raise ValueError(f"{cfg.algo}: {name} is NaN; build the config with make_config (which "
                                     "fills the task's DR range) or give all four bounds")
                continue
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite, got {v!r}")
            if md["check"] is not None and not np.all(md["check"][0](arr)):
                gloss = f" ({md['what']})" if md["what"] else ""
                raise ValueError(f"{name}{gloss} {md['check'][1]}, got {v!r}")
        elif md["low"] is not None and (not isinstance(v, int) or isinstance(v, bool) or v < md["low"]):
            raise ValueError(f"{name} must be an integer >= {md['low']}, got {v!r}")
    dr = {n: a for n in DR_FIELDS if (a := _array(n, getattr(cfg, n))) is not None}
    for lo, hi in (("dr_mu_low", "dr_mu_high"), ("dr_sigma_low", "dr_sigma_high")):
        if lo in dr and hi in dr and np.any(dr[lo] > dr[hi]):
            raise ValueError(f"DR range: {lo} ({getattr(cfg, lo)!r}) must be <= {hi} ({getattr(cfg, hi)!r})")
    if "dr_sigma_low" in dr and np.any(dr["dr_sigma_low"] < 0):
        raise ValueError(f"DR range: dr_sigma_low must be >= 0, got {cfg.dr_sigma_low!r}")
    if not cfg.hidden or any((not isinstance(h, int)) or h < 1 for h in cfg.hidden):
        raise ValueError(f"hidden must be a non-empty tuple of positive ints, got {cfg.hidden!r}")
    if cfg.learning_starts < cfg.batch_size:
        raise ValueError(f"learning_starts ({cfg.learning_starts}) must be >= batch_size ({cfg.batch_size})")
    if cfg.total_steps <= cfg.learning_starts:
        raise ValueError(f"total_steps ({cfg.total_steps}) must exceed learning_starts ({cfg.learning_starts})")
    if cfg.buffer_size < cfg.batch_size:
        raise ValueError(f"buffer_size ({cfg.buffer_size}) must be >= batch_size ({cfg.batch_size})")
    if variant.check is not None:
        variant.check(cfg)
    return cfg


def resolve(cfg: Config) -> Config:
    """``cfg`` with ``target_dtype="auto"`` replaced by what it means on this machine
    (``rsjax.hardware.auto_target_dtype``); any other value is kept."""
    if cfg.target_dtype != "auto":
        return cfg
    from rsjax.hardware import auto_target_dtype
    return cfg.replace(target_dtype=auto_target_dtype())


def _is_nan(v) -> bool:
    try:
        return bool(math.isnan(float(v)))
    except (TypeError, ValueError):
        return False


def make_config(**kwargs) -> Config:
    """Build and validate a Config.

    The algorithm's declared defaults apply first (the SAC-type algorithms:
    beta = 0, K = 0). The ``TASK_FIELDS`` left out take the task's values (``mu``/``sigma``: its
    nominal context process; ``reward_scale``; ``obs_transform``); for ``dr_sac`` DR bounds left
    out (or NaN) become the task's range (other algorithms do not read them and keep NaN).
    """
    import envs_mjx
    from rsjax import algos

    algo = kwargs.get("algo", Config.algo)
    if algo in algos.REGISTRY:                 # (an unknown algo is reported by validate)
        for k, v in algos.get(algo).defaults.items():
            kwargs.setdefault(k, v)
    if "hidden" in kwargs:
        h = kwargs["hidden"]
        if isinstance(h, (str, bytes)) or not hasattr(h, "__iter__") \
                or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in h):
            raise ValueError(f"hidden must be a non-empty tuple of positive ints, got {h!r}")
        kwargs["hidden"] = tuple(int(x) for x in h)
    name = kwargs.get("env", Config.env)
    spec = envs_mjx.spec(name) if name in envs_mjx.NAMES else None    # (unknown: reported by validate)
    if spec is not None:
        for name in TASK_FIELDS:
            kwargs.setdefault(name, getattr(spec, name))
    cfg = resolve(Config(**kwargs))
    variant = algos.REGISTRY.get(cfg.algo)
    if spec is not None and variant is not None and "dr_mu_low" in variant.fields:
        (mu_lo, sig_lo), (mu_hi, sig_hi) = spec.dr_low, spec.dr_high
        task = dict(dr_mu_low=mu_lo, dr_mu_high=mu_hi, dr_sigma_low=sig_lo, dr_sigma_high=sig_hi)
        cfg = cfg.replace(**{n: float(task[n]) for n in DR_FIELDS if _is_nan(getattr(cfg, n))})
    return validate(cfg)


# The paper's budget (the CLI's --paper): everything else already defaults to the paper's values.
PAPER_BUDGET = dict(total_steps=1_000_000, learning_starts=10_000, buffer_size=1_000_000)


def paper_config(**kwargs) -> Config:
    """The paper's training setting: 1 env, 1 update per env step, 1M steps, 1e6 buffer."""
    base = dict(num_envs=1, updates_per_step=1, hidden=(256, 256), batch_size=256, **PAPER_BUDGET)
    base.update(kwargs)
    return make_config(**base)


def to_dict(cfg: Config) -> dict:
    """JSON-ready fields (NaN as null)."""
    out = {}
    for name in FIELDS:
        v = getattr(cfg, name)
        if isinstance(v, tuple):
            v = list(v)
        elif hasattr(v, "tolist"):
            v = v.tolist()
        if isinstance(v, float) and math.isnan(v):
            v = None          # JSON has no NaN; from_dict reads null back as NaN
        out[name] = v
    return out


def with_later_defaults(recorded: dict) -> dict:
    """A recorded config dict with every field declared ``later`` that it lacks filled in at its
    default (the value it had, in effect, before the field existed)."""
    defaults = to_dict(Config())
    return {**{n: defaults[n] for n, f in FIELDS.items() if f.metadata.get("later")}, **recorded}


def from_dict(d: dict) -> Config:
    unknown = set(d) - set(FIELDS)
    if unknown:
        raise ValueError(f"unknown config fields: {sorted(unknown)}")
    d = dict(d)
    if "hidden" in d:
        d["hidden"] = tuple(d["hidden"])
    for name in DR_FIELDS:
        if name in d and d[name] is None:
            d[name] = _NAN
    return validate(Config(**d))


def stack(configs) -> Config:
    """Stack configs that share their static fields into one batched Config (for vmap)."""
    statics = {tuple(getattr(c, n) for n in STATIC_FIELDS) for c in configs}
    if len(statics) != 1:
        raise ValueError("configs in one population must share every static field "
                         f"({', '.join(STATIC_FIELDS)})")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, jnp.float32) for x in xs]), *configs)
