"""End-to-end training on the cheap point_acc task: learning, reproducibility, sweeps, resume, errors."""
import json
import os

import jax
import numpy as np
import pytest

from rsjax import checkpoint
from rsjax.config import make_config, stack
from rsjax.run import TrainingDiverged, programs, run
from rsjax.sweep import population, run_sweep
from rsjax.train import make_train

from helpers import leaves_equal as _leaves_equal


@pytest.fixture(scope="module")
def learned_run(tmp_path_factory, small_kwargs):
    cfg = make_config(**{**small_kwargs, "total_steps": 6000})
    out = str(tmp_path_factory.mktemp("run"))
    return cfg, out, run(cfg, out, seed=0, quiet=True)


def test_training_improves_return(learned_run):
    cfg, out, res = learned_run
    ret = np.array([r["episode_return"] for r in res["metrics"]])
    assert len(ret) == cfg.num_chunks
    first, last = np.nanmean(ret[:2]), np.nanmean(ret[-2:])
    assert last > first + 100, f"return did not improve: {ret}"
    for name in ("config.json", "metrics.jsonl", "learning_curve.png"):
        assert os.path.exists(os.path.join(out, name))
    lines = open(os.path.join(out, "metrics.jsonl")).read().strip().splitlines()
    assert len(lines) == cfg.num_chunks and "alpha" in json.loads(lines[-1])


def test_full_jit_train_is_bit_reproducible(small_kwargs):
    cfg = make_config(**small_kwargs)
    train = jax.jit(make_train(cfg))
    a, b = train(jax.random.PRNGKey(3)), train(jax.random.PRNGKey(3))
    assert _leaves_equal(a["state"].agent, b["state"].agent)
    c = train(jax.random.PRNGKey(4))
    assert not _leaves_equal(a["state"].agent.actor, c["state"].agent.actor)


def test_sweep_compiles_once_and_members_equal_solo_runs(small_kwargs):
    # float32 target path: vmapped and solo runs then agree to 1e-4 after 1000 updates
    # (with bfloat16 perturbed targets the batched matmuls round differently: ~1e-3).
    base = make_config(**{**small_kwargs, "total_steps": 1500, "target_dtype": "float32"})
    configs, seeds = population(base, {"beta": [0.0, 0.3], "c": [0.1, 0.5]}, [0, 1])
    assert len(configs) == 8
    res = run_sweep(configs, seeds, quiet=True)
    train = make_train(base)
    init = jax.jit(train.init)
    chunk = jax.jit(train.run_chunk)
    # run_sweep's jitted functions are cached on their first (only) signature; re-running
    # a different population of the same static shape reuses the compiled executable:
    assert len(res["rows"]) == 8
    for j in (0, 5):
        ts = init(jax.random.PRNGKey(seeds[j]), configs[j])
        for _ in range(base.num_chunks):
            ts, m = chunk(ts, configs[j])
        member = jax.tree_util.tree_map(lambda x: x[j], res["state"].agent.actor)
        for x, y in zip(jax.tree_util.tree_leaves(member), jax.tree_util.tree_leaves(ts.agent.actor)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(res["metrics"]["episode_return"][-1, j], float(m["episode_return"]),
                                   rtol=1e-3)
    assert chunk._cache_size() == 1, "one compile serves every config value"


def test_vmapped_population_is_one_compile(small_kwargs):
    base = make_config(**{**small_kwargs, "total_steps": 1000, "learning_starts": 500})
    train = make_train(base)
    f = jax.jit(jax.vmap(train))
    for betas in ([0.0, 0.1, 0.2], [0.3, 0.4, 0.5]):
        cfgs = stack([base.replace(beta=b) for b in betas])
        out = f(jax.random.split(jax.random.PRNGKey(0), 3), cfgs)
        assert out["metrics"]["critic_loss"].shape == (3, base.num_chunks)
    assert f._cache_size() == 1


def test_resume_equals_uninterrupted(tmp_path, small_kwargs):
    cfg = make_config(**small_kwargs)
    full = run(cfg, str(tmp_path / "full"), seed=7, quiet=True)
    part = str(tmp_path / "part")
    run(cfg, part, seed=7, quiet=True, stop_after_chunks=2)
    assert checkpoint.latest_step(os.path.join(part, "checkpoints")) == 2
    resumed = run(cfg, part, seed=7, resume=True, quiet=True)
    assert int(resumed["state"].chunk) == cfg.num_chunks
    for field in ("agent", "buffer", "env_state", "key", "env_steps", "updates"):
        a, b = getattr(full["state"], field), getattr(resumed["state"], field)
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    rows = open(os.path.join(part, "metrics.jsonl")).read().strip().splitlines()
    assert [json.loads(r)["chunk"] for r in rows] == list(range(1, cfg.num_chunks + 1))
    # the three runs (and any other run of SMALL's static fields) shared one compile
    _, init, chunk = programs(cfg.replace(beta=0.1))
    assert init._cache_size() == 1 and chunk._cache_size() == 1
    with pytest.raises(ValueError, match="beta must be in"):     # a reused program still validates
        programs(cfg.replace(beta=1.5))


def test_checkpoint_of_other_config_or_corrupt_is_refused(learned_run, tmp_path):
    cfg, out, res = learned_run
    ckpt = os.path.join(out, "checkpoints")
    template = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(0))
    with pytest.raises(checkpoint.CheckpointError, match=r"another configuration: beta"):
        checkpoint.restore(ckpt, template, cfg.replace(beta=0.1), 0)
    with pytest.raises(checkpoint.CheckpointError, match="seed"):
        checkpoint.restore(ckpt, template, cfg, 1)
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.restore(str(tmp_path / "none"), template, cfg, 0)
    # corrupt: copy the run, then damage every array file of every step (the newest alone
    # falls back to the older one: tests/test_faults.py)
    import shutil
    bad = str(tmp_path / "bad")
    shutil.copytree(ckpt, bad)
    damaged = 0
    for root, _, files in os.walk(bad):
        for fn in files:
            p = os.path.join(root, fn)
            if os.path.getsize(p) > 64 and not fn.endswith((".json", "_METADATA")):
                with open(p, "r+b") as f:
                    f.truncate(os.path.getsize(p) // 3)
                damaged += 1
    assert damaged > 0
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.restore(bad, template, cfg, 0)


def test_fresh_run_refuses_to_overwrite_checkpoints(learned_run):
    cfg, out, _ = learned_run
    with pytest.raises(checkpoint.CheckpointError, match="--resume"):
        run(cfg, out, seed=0, quiet=True)


def test_auto_target_dtype_is_resolved_and_a_resume_keeps_the_recorded_one(tmp_path, small_kwargs):
    from rsjax.hardware import auto_target_dtype
    from rsjax.run import load_run_config
    assert auto_target_dtype("cpu", frozenset({"avx2", "fma", "avx512f"})) == "float32"
    assert auto_target_dtype("cpu", frozenset({"avx2", "avx512f", "avx512_bf16"})) == "bfloat16"
    assert auto_target_dtype("cpu", frozenset({"avx2", "amx_tile", "amx_bf16"})) == "bfloat16"
    assert auto_target_dtype("gpu") == "bfloat16" and auto_target_dtype("tpu") == "bfloat16"
    here = auto_target_dtype()
    kw = {**small_kwargs, "total_steps": 1500}
    assert make_config(**kw).target_dtype == here
    other = "float32" if here == "bfloat16" else "bfloat16"
    assert make_config(**kw, target_dtype=other).target_dtype == other        # an explicit dtype wins
    # a run folder records the resolved dtype even if handed an unresolved config
    run(make_config(**kw).replace(target_dtype="auto"), str(tmp_path / "a"), quiet=True, stop_after_chunks=1)
    assert json.load(open(tmp_path / "a" / "config.json"))["config"]["target_dtype"] == here
    # a run made where auto meant the other dtype resumes here with it, and says so in one line
    run(make_config(**kw, target_dtype=other), str(tmp_path / "b"), quiet=True, stop_after_chunks=1)
    cfg, seed = load_run_config(str(tmp_path / "b"))
    lines = []
    res = run(cfg, str(tmp_path / "b"), seed, resume=True, log=lines.append)
    assert int(res["state"].chunk) == cfg.num_chunks and cfg.target_dtype == other
    notes = [x for x in lines if x.startswith("note:")]
    assert len(notes) == 1 and f"target dtype {other} (recorded)" in notes[0] and f"'auto' is {here}" in notes[0]


def test_a_resume_on_other_numerics_says_so(tmp_path, small_kwargs):
    from rsjax.hardware import machine, same_numerics
    from rsjax.run import load_run_config
    here = machine()
    assert same_numerics(here, dict(here, cpu="renamed")) and not same_numerics(here, dict(here, cores=99))
    out = str(tmp_path / "r")
    run(make_config(**{**small_kwargs, "total_steps": 1500}), out, quiet=True, stop_after_chunks=1)
    path = os.path.join(out, "config.json")
    rec = json.load(open(path))
    assert rec["machine"] == here                       # a run folder records where it started
    cfg, seed = load_run_config(out)
    lines = []
    run(cfg, out, seed, resume=True, log=lines.append, stop_after_chunks=1)
    assert not [x for x in lines if "bit for bit" in x]             # same machine: no note
    json.dump(dict(rec, machine=dict(here, kind="AVX2", cores=99)), open(path, "w"))
    lines = []
    run(cfg, out, seed, resume=True, log=lines.append)
    notes = [x for x in lines if "bit for bit" in x]
    assert len(notes) == 1 and "started on AVX2 (99 cores)" in notes[0] and f"{here['cores']} cores" in notes[0]


def test_nan_loss_stops_with_a_clear_error(tmp_path, small_kwargs):
    cfg = make_config(**{**small_kwargs, "critic_lr": 1e30, "actor_lr": 1e30})   # shares SMALL's compile
    with pytest.raises(TrainingDiverged, match="non-finite"):
        run(cfg, str(tmp_path / "nan"), seed=0, quiet=True)
    assert os.path.exists(tmp_path / "nan" / "metrics.jsonl")


@pytest.mark.parametrize("kw, msg", [
    (dict(env="nope"), "unknown env"), (dict(algo="ppo"), "unknown algo"),
    (dict(beta=1.0), "beta must be in"), (dict(beta=-0.1), "beta must be in"),
    (dict(tau=0.0), "tau must be > 0"), (dict(c=-1.0), "c .noise clip. must be >= 0"),
    (dict(K=0, beta=0.3), "K must be >= 1"), (dict(algo="sac", beta=0.3), "beta = 0"),
    (dict(batch_size=512, learning_starts=100), "learning_starts"), (dict(tau=float("nan")), "finite"),
])
def test_bad_config_values_are_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        make_config(**kw)


def test_cli_errors_are_clear(capsys):
    import train as train_cli
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--env", "walker", "--out", "/tmp/x"])
    assert "unknown env 'walker'" in str(e.value)
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--tau", "-1"])
    assert "tau must be > 0" in str(e.value)
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--resume", "/nonexistent/run"])
    assert "not a run folder" in str(e.value)


def test_reward_scale_scales_the_buffer_not_the_reported_returns(small_kwargs):
    """The replay buffer holds reward x reward_scale; the episode returns a run reports stay in the
    task's units (same random prefill, one compiled program for both scales)."""
    cfg = make_config(**{**small_kwargs, "learning_starts": 300})
    _, init, _ = programs(cfg)
    a = init(jax.random.PRNGKey(4), cfg)
    b = init(jax.random.PRNGKey(4), cfg.replace(reward_scale=0.5))
    ra, rb = np.asarray(a.buffer.data["reward"]), np.asarray(b.buffer.data["reward"])
    assert np.any(ra != 0) and int(a.buffer.size) == 300
    np.testing.assert_array_equal(rb, 0.5 * ra)
    np.testing.assert_array_equal(np.asarray(a.ep_return), np.asarray(b.ep_return))


def test_obs_transform_is_what_every_network_sees():
    """``obs_transform = 'symlog'`` feeds sign(x) log(1 + |x|) to the actor, the twin critic and
    PR-SAC's adversary, and nothing else changes; inventory defaults to it, the others do not."""
    import jax.numpy as jnp
    from rsjax.algos import pr_sac
    from rsjax.networks import Networks
    assert make_config(env="inventory").obs_transform == "symlog"
    assert make_config(env="hopper_acc").obs_transform == make_config(env="point_acc").obs_transform == "identity"
    plain, sym = Networks(5, 1, (16, 16)), Networks(5, 1, (16, 16), "symlog")
    actor, critic = plain.init(jax.random.PRNGKey(0))
    obs, act = jnp.array([[-200.0, -1.0, 0.0, 1.0, 155.0]]), jnp.array([[0.3]])
    seen = jnp.array([[-np.log(201.0), -np.log(2.0), 0.0, np.log(2.0), np.log(156.0)]])
    np.testing.assert_allclose(sym.inputs(obs), seen, rtol=1e-6)
    np.testing.assert_allclose(sym.deterministic(actor, obs), plain.deterministic(actor, seen), rtol=1e-6)
    np.testing.assert_allclose(sym.q_twin(critic, obs, act), plain.q_twin(critic, seen, act), rtol=1e-6)
    k = jax.random.PRNGKey(1)
    np.testing.assert_allclose(sym.policy(actor, obs, k)[1], plain.policy(actor, seen, k)[1], rtol=1e-6)
    adv = pr_sac.init(plain, jax.random.PRNGKey(2)).actor
    np.testing.assert_allclose(pr_sac.action(sym, adv, obs), pr_sac.action(plain, adv, seen), rtol=1e-6)
    assert not np.allclose(sym.deterministic(actor, obs), plain.deterministic(actor, obs))
    # its input gradient is symlog's, 1 / (1 + |x|), also at 0 (SC-SAC's attack follows its sign)
    g = jax.grad(lambda x: jnp.sum(sym.inputs(x)))(jnp.array([0.0, 1.0, -3.0]))
    np.testing.assert_allclose(g, [1.0, 0.5, 0.25], rtol=1e-6)
    with pytest.raises(ValueError, match="unknown obs_transform 'Symlog': one of identity, symlog"):
        Networks(5, 1, (16,), "Symlog")
