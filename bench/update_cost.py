"""XLA's own count of one update's work: flops, bytes, dot ops and fusions of the compiled SAC and
RS-SAC K=16 updates (Hopper-acc, 2x256, batch 256) and of brax's own SAC update (its
``make_losses`` + ``gradient_update_fn``, the body of brax's ``sgd_step``, at the same sizes),
against the floor model's 16 matmuls of 256^3.

    python bench/update_cost.py      # compiles only; prints one line per update
"""
import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from rsjax import replay, sac  # noqa: E402
from rsjax.config import make_config  # noqa: E402
from rsjax.train import make_train  # noqa: E402


def report(name, compiled):
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    lines = compiled.as_text().splitlines()
    print(f"{name:7s} {ca.get('flops', 0) / 1e9:.3f} GFLOP | {ca.get('bytes accessed', 0) / 1e6:.1f} MB accessed "
          f"| {sum(' dot(' in ln for ln in lines)} dots | {sum(' fusion(' in ln for ln in lines)} fusions")


def brax_update(obs_size, action_size, batch=256):
    """brax's sgd_step body (alpha, critic, actor updates and the Polyak step) as
    ``(step, state, transitions)`` with ``step(state, transitions, key) -> state``."""
    import optax
    from brax.training import gradients
    from brax.training.agents.sac import losses, networks
    from brax.training.types import Transition

    net = networks.make_sac_networks(obs_size, action_size, hidden_layer_sizes=(256, 256))
    al, cl, pl = losses.make_losses(net, reward_scaling=1.0, discounting=0.99, action_size=action_size)
    opt = optax.adam(3e-4)
    au, cu, pu = (gradients.gradient_update_fn(f, opt, pmap_axis_name=None) for f in (al, cl, pl))
    k = jax.random.PRNGKey(0)
    pp, qp, ap = net.policy_network.init(k), net.q_network.init(k), jnp.zeros(())
    s = dict(pp=pp, qp=qp, tq=qp, ap=ap, po=opt.init(pp), qo=opt.init(qp), ao=opt.init(ap))
    tr = Transition(observation=jnp.zeros((batch, obs_size)), action=jnp.zeros((batch, action_size)),
                    reward=jnp.zeros(batch), discount=jnp.ones(batch), next_observation=jnp.zeros((batch, obs_size)),
                    extras={"state_extras": {"truncation": jnp.zeros(batch)}, "policy_extras": {}})

    def step(s, tr, key):
        ka, kc, kp = jax.random.split(key, 3)
        _, ap, ao = au(s["ap"], s["pp"], None, tr, ka, optimizer_state=s["ao"])
        alpha = jnp.exp(s["ap"])
        _, qp, qo = cu(s["qp"], s["pp"], None, s["tq"], alpha, tr, kc, optimizer_state=s["qo"])
        _, pp, po = pu(s["pp"], None, s["qp"], alpha, tr, kp, optimizer_state=s["po"])
        tq = jax.tree_util.tree_map(lambda x, y: x * 0.995 + y * 0.005, s["tq"], qp)
        return dict(pp=pp, qp=qp, tq=tq, ap=ap, po=po, qo=qo, ao=ao)

    return step, s, tr


def main():
    for algo, kw in (("sac", {}), ("rs_sac", dict(K=16))):
        cfg = make_config(env="hopper_acc", algo=algo, hidden=(256, 256), batch_size=256, learning_starts=1000,
                          total_steps=2000, **kw)
        train = make_train(cfg)
        ts = jax.eval_shape(train.init, jax.random.PRNGKey(0))
        batch = jax.eval_shape(lambda b: replay.sample(b, jax.random.PRNGKey(1), 256), ts.buffer)
        f = jax.jit(lambda agent, batch, key: sac.update(train.nets, train.variant, agent, batch, key, cfg,
                                                         train.env, None)[0])
        report(algo, f.lower(ts.agent, batch, jax.random.PRNGKey(2)).compile())
    step, s, tr = brax_update(train.env.obs_size, train.env.action_size)
    report("brax", jax.jit(step).lower(s, tr, jax.random.PRNGKey(0)).compile())
    print(f"floor model: 16 matmuls of 256^3 = {16 * 2 * 256 ** 3 / 1e9:.3f} GFLOP")


if __name__ == "__main__":
    main()
