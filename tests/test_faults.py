"""The fault matrix of docs/reliability.md: what a user sees after each fault, what is kept,
and that the resumed run equals the uninterrupted one. Signals are sent to real
``train.py`` subprocesses on the cheap point_acc task."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import jax
import pytest
from helpers import leaves_equal

from rsjax import checkpoint
from rsjax.config import make_config
from rsjax.run import load_run_config, run
from rsjax.train import make_train

pytestmark = pytest.mark.slow      # end to end: the fast loop (-m "not mjx and not slow") skips it
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# 16 chunks of 250 steps: long enough to be interrupted in the middle
ARGS = ["--env", "point_acc", "--algo", "rs_sac", "--steps", "4500", "--learning-starts", "500",
        "--chunk-steps", "250", "--hidden", "16", "16", "--batch-size", "32", "--K", "4", "--seed", "3",
        "--checkpoint-every", "4"]
KW = dict(env="point_acc", algo="rs_sac", total_steps=4500, learning_starts=500, chunk_steps=250,
          hidden=(16, 16), batch_size=32, K=4)


def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=_env(), capture_output=True, text=True,
                          timeout=timeout)


def _final_state(out):
    cfg, seed = load_run_config(out)
    template = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(seed))
    return checkpoint.restore(os.path.join(out, "checkpoints"), template, cfg, seed)[0]


def _resume_equals_reference(out, reference, expect_in_stdout):
    """``train.py --resume out`` succeeds, prints ``expect_in_stdout`` and ends in the reference's state."""
    r = _cli("train.py", "--resume", out)
    assert r.returncode == 0, r.stderr
    assert expect_in_stdout in r.stdout, r.stdout
    assert leaves_equal(_final_state(out), _final_state(reference))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run, in-process (same config and seed as ARGS)."""
    out = str(tmp_path_factory.mktemp("ref") / "run")
    run(make_config(**KW), out, seed=3, quiet=True, checkpoint_every=4)
    return out


def _interrupt(out, sig, after_lines=3):
    """Start train.py, send ``sig`` once ``after_lines`` progress lines have appeared; return (rc, stderr)."""
    p = subprocess.Popen([sys.executable, "train.py", *ARGS, "--out", out], cwd=ROOT, env=_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = 0
    for line in p.stdout:
        if "steps/s" in line:
            seen += 1
            if seen == after_lines:
                p.send_signal(sig)
                break
    out_rest, err = p.communicate(timeout=300)
    return p.returncode, err


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_saves_a_checkpoint_says_how_to_resume_and_resumes_exactly(tmp_path, reference, sig, code):
    out = str(tmp_path / "run")
    rc, err = _interrupt(out, sig)
    assert rc == code, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err                                  # one line, no traceback
    assert f"{signal.Signals(sig).name}: stopped at env step" in lines[0]
    assert f"resume with: python train.py --resume {out}" in lines[0]
    step = int(lines[0].split("env step ")[1].split("/")[0])
    assert step < 4500
    # the state at the end of the running chunk was saved (not only the last periodic one)
    latest = checkpoint.latest_step(os.path.join(out, "checkpoints"))
    assert 500 + latest * 250 == step
    _resume_equals_reference(out, reference, f"resumed {out} at env step {step}/4500")


def test_kill_9_mid_chunk_resumes_from_the_last_checkpoint_exactly(tmp_path, reference):
    out = str(tmp_path / "run")
    rc, _ = _interrupt(out, signal.SIGKILL, after_lines=6)
    assert rc == -signal.SIGKILL
    assert checkpoint.latest_step(os.path.join(out, "checkpoints")) == 4       # the periodic one
    _resume_equals_reference(out, reference, f"resumed {out} at env step 1500/4500")


def test_kill_9_mid_save_leaves_the_previous_checkpoint(tmp_path, reference):
    """A process killed (SIGKILL) inside the save of chunk 8, after orbax wrote its files and
    before the manifest: chunk 8 is not a checkpoint, chunk 4 is used, the result is exact."""
    out = str(tmp_path / "run")
    code = ("import os, signal, sys; sys.argv = ['train.py', *%r, '--out', %r]\n"
            "from rsjax import checkpoint\n"
            "orig = checkpoint.io.write_json\n"
            "def dying(path, obj, **k):\n"
            "    if path.endswith(checkpoint.MANIFEST) and obj['step'] == 8: os.kill(os.getpid(), signal.SIGKILL)\n"
            "    return orig(path, obj, **k)\n"
            "checkpoint.io.write_json = dying\n"
            "import runpy; runpy.run_path('train.py', run_name='__main__')\n") % (ARGS, out)
    r = _cli("-c", code)
    assert r.returncode == -signal.SIGKILL
    assert os.path.isdir(os.path.join(out, "checkpoints", "8"))                   # orbax's files are there
    assert checkpoint.latest_step(os.path.join(out, "checkpoints")) == 4
    _resume_equals_reference(out, reference, f"resumed {out} at env step 1500/4500")


def _damage(step_dir, how):
    """Damage one file of a checkpoint: the largest data file truncated or garbled, a file deleted,
    the orbax manifest garbled, the meta garbled, our manifest garbled."""
    files = [os.path.join(r, f) for r, _, fs in os.walk(step_dir) for f in fs]
    if how in ("truncate", "garble", "delete"):
        target = max((f for f in files if "/state/" in f), key=os.path.getsize)
    else:
        target = next(f for f in files if f.endswith({"ocdbt": "manifest.ocdbt", "meta": "meta/metadata",
                                                      "manifest": checkpoint.MANIFEST}[how]))
    if how == "truncate":
        with open(target, "r+b") as f:
            f.truncate(os.path.getsize(target) // 2)
    elif how == "delete":
        os.remove(target)
    else:
        with open(target, "r+b") as f:
            f.seek(os.path.getsize(target) // 3)
            f.write(b"\x00garbage\xff" * 4)
    return target


@pytest.mark.parametrize("how", ["truncate", "garble", "delete", "ocdbt", "meta", "manifest"])
def test_a_damaged_newest_checkpoint_falls_back_to_the_older_one(reference, tmp_path, how):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    ckpt = os.path.join(out, "checkpoints")
    old, new = checkpoint.steps(ckpt)
    target = _damage(os.path.join(ckpt, str(new)), how)
    cfg, seed = load_run_config(out)
    template = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(seed))
    state, meta = checkpoint.restore(ckpt, template, cfg, seed)
    assert int(state.chunk) == old
    assert len(meta["skipped"]) == 1 and os.path.join(ckpt, str(new)) in meta["skipped"][0]
    if how in ("truncate", "garble", "delete"):
        assert target in meta["skipped"][0]                        # the damaged file is named


def test_resume_and_evaluate_say_one_line_when_no_checkpoint_is_intact(reference, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    ckpt = os.path.join(out, "checkpoints")
    for s in checkpoint.steps(ckpt):
        _damage(os.path.join(ckpt, str(s)), "garble")
    for cmd in (["train.py", "--resume", out], ["-m", "rsjax.evaluate", out, "--episodes", "1"]):
        r = _cli(*cmd)
        assert r.returncode == 1
        lines = (r.stdout + r.stderr).strip().splitlines()
        assert lines[-1].startswith("error: no intact checkpoint in") and "is corrupt" in lines[-1], r.stderr
        assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr and len(r.stderr.splitlines()) == 1


def test_resume_falls_back_and_says_so(reference, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    ckpt = os.path.join(out, "checkpoints")
    old, new = checkpoint.steps(ckpt)
    target = _damage(os.path.join(ckpt, str(new)), "truncate")
    _resume_equals_reference(out, reference, f"warning: skipped a damaged checkpoint: {target} is truncated")


def test_corrupt_config_and_metrics_files(reference, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    with open(os.path.join(out, "metrics.jsonl"), "a") as f:
        f.write('{"chunk": 3, "env_st\n')
    r = _cli("train.py", "--resume", out)
    assert r.returncode == 0 and "is complete" in r.stdout
    assert "metrics.jsonl line 17 is corrupt; dropped" in r.stdout
    rows = open(os.path.join(out, "metrics.jsonl")).read().splitlines()
    assert len(rows) == 16 and all(json.loads(x) for x in rows)
    with open(os.path.join(out, "config.json"), "w") as f:
        f.write('{"config": {"env": "point_')
    r = _cli("train.py", "--resume", out)
    assert r.returncode == 1
    assert r.stderr.strip() == (f"error: {out}/config.json: not valid JSON (Unterminated string starting at: "
                                "line 1 column 20); the file is corrupt")


def test_resume_of_a_finished_run_says_it_is_complete(reference, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    t0 = time.time()
    r = _cli("train.py", "--resume", out)
    assert r.returncode == 0
    assert f"{out} is complete: env step 4500/4500; nothing to resume" in r.stdout
    assert time.time() - t0 < 120


def test_metrics_and_results_are_strict_json(reference):
    for line in open(os.path.join(reference, "metrics.jsonl")):
        json.loads(line, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


def test_a_save_after_a_fallback_replaces_the_damaged_newer_checkpoint(reference, tmp_path):
    """Resume from chunk 12 past a damaged chunk 16, stop after chunk 13: chunk 13 is a real
    checkpoint (orbax refuses to save behind a newer step, so the damaged one must go first)."""
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    ckpt = os.path.join(out, "checkpoints")
    _damage(os.path.join(ckpt, "16"), "garble")
    cfg, seed = load_run_config(out)
    run(cfg, out, seed=seed, resume=True, quiet=True, stop_after_chunks=1, checkpoint_every=4)
    assert checkpoint.steps(ckpt) == [12, 13]
    _resume_equals_reference(out, reference, f"resumed {out} at env step 3750/4500")


def test_fingerprint_is_stable_across_fields_added_later():
    """The checkpoint fingerprint of a config is what the version before ``actor_critic`` existed
    computed (values pinned from commit 43765b4), so its run folders still resume; a later field
    set away from its default does change it."""
    from rsjax.checkpoint import fingerprint
    # target_dtype as that version's run folders record it (its default then; "auto" resolves per machine now)
    old = dict(target_dtype="bfloat16")
    assert fingerprint(make_config(env="point_acc", algo="sac", **old), 0) == "9899cfc6baeec44d"
    assert fingerprint(make_config(env="hopper_acc", algo="rs_sac", **old), 3) == "960160f8e6d45008"
    assert fingerprint(make_config(env="point_acc", algo="sac", actor_critic="previous", **old), 0) \
        != "9899cfc6baeec44d"


@pytest.mark.parametrize("where", ["checkpoint", "metrics"])
def test_a_full_disk_says_one_line_keeps_the_last_checkpoint_and_resumes_exactly(reference, tmp_path, monkeypatch,
                                                                                where):
    """ENOSPC while sealing the second checkpoint (chunk 8) or appending a metrics line (chunk 10): a
    DiskFull naming the file, the free space and the last intact checkpoint; nothing older removed;
    once space is back (the patch undone) the resume equals the uninterrupted run."""
    import errno
    out = str(tmp_path / "run")
    calls = {"n": 0}
    if where == "checkpoint":
        real = checkpoint.write_manifest

        def full(step_dir, step, env_steps):
            if step == 8:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(step_dir, step, env_steps)
        monkeypatch.setattr(checkpoint, "write_manifest", full)
    else:
        from rsjax import io
        real = io.dumps_line

        def full(obj):
            calls["n"] += 1
            if calls["n"] == 10:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(obj)
        monkeypatch.setattr(io, "dumps_line", full)
    with pytest.raises(checkpoint.DiskFull) as e:
        run(make_config(**KW), out, seed=3, quiet=True, checkpoint_every=4)
    msg = str(e.value)
    ckpt = os.path.join(out, "checkpoints")
    target = os.path.join(ckpt, "8") if where == "checkpoint" else os.path.join(out, "metrics.jsonl")
    assert f"no space left on device writing {'checkpoint' if where == 'checkpoint' else 'the metrics'} {target}" in msg
    last = 4 if where == "checkpoint" else 8
    assert " MiB free); " in msg and msg.endswith(f"the last checkpoint {ckpt}/{last} is intact: free space, then resume")
    assert checkpoint.steps(ckpt) == ([4] if where == "checkpoint" else [4, 8])
    assert os.path.exists(os.path.join(ckpt, "8")) == (where == "metrics")     # the unsealed one is removed
    monkeypatch.undo()
    _resume_equals_reference(out, reference, f"resumed {out} at env step")


def test_old_checkpoints_go_only_after_a_newer_one_is_sealed(reference, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(reference, out)
    assert checkpoint.steps(os.path.join(out, "checkpoints")) == [12, 16]      # the newest two of 4, 8, 12, 16


def test_a_stalled_chunk_ends_the_run_with_one_line_naming_it(tmp_path):
    """A chunk that never returns (the third: a sleep standing in for a stalled XLA call): the
    watchdog ends the process within its limit, exit status 3, naming the chunk and the last checkpoint."""
    out = str(tmp_path / "run")
    code = ("import time\nimport rsjax.run as R\nfrom rsjax.config import make_config\n"
            "orig = R.programs\n"
            "def programs(cfg):\n"
            "    t, i, c = orig(cfg); n = [0]\n"
            "    def chunk(ts, cfg2):\n"
            "        n[0] += 1\n"
            "        if n[0] == 4:\n"
            "            time.sleep(300)\n"
            "        return c(ts, cfg2)\n"
            "    return t, i, chunk\n"
            "R.programs = programs\n"
            f"R.run(make_config(**{KW!r}), {out!r}, seed=3, quiet=True, checkpoint_every=2, stall=(5.0, 3.0))\n")
    t0 = time.time()
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=240)
    assert r.returncode == 3, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith(f"error: training chunk 4 of {out} stalled: no progress for ") and line.endswith(
        f"the last checkpoint is {out}/checkpoints/2; exiting"), line
    assert time.time() - t0 < 200
    assert checkpoint.steps(os.path.join(out, "checkpoints")) == [2]


@pytest.mark.slow
def test_a_soak_of_random_interruptions_ends_bit_equal(tmp_path):
    """Up to 20 interruptions at random times (kill -9, SIGTERM, SIGINT; some during a save, since
    every chunk saves here), each followed by a resume, within about 4 minutes; the run that finally
    completes equals the uninterrupted one bit for bit."""
    import random
    rng = random.Random(int(os.environ.get("RSJAX_SOAK_SEED", "1234")))
    steps = 12500                                     # 48 chunks: long enough for many interruptions
    ref = str(tmp_path / "ref")
    run(make_config(**dict(KW, total_steps=steps)), ref, seed=3, quiet=True, checkpoint_every=8)
    out = str(tmp_path / "run")
    args = [*ARGS[:ARGS.index("--steps") + 1], str(steps), *ARGS[ARGS.index("--steps") + 2:-1], "1"]
    t_end, kinds, started, ended = time.time() + 240, [], False, "20 interruptions or the time bound"
    while time.time() < t_end and len(kinds) < 20:
        cmd = [sys.executable, "train.py", *(["--resume", out] if started else args + ["--out", out])]
        p = subprocess.Popen(cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        t_start = time.time()
        chunks, seen, lines = rng.choice([0, 1, 1, 2]), 0, []   # chunk lines to let pass: 0 interrupts the start-up
        while seen < chunks:
            line = p.stdout.readline()
            if not line:
                break
            lines.append(line)
            seen += "] step " in line
        time.sleep(rng.uniform(0.0, 0.4))             # somewhere in the next chunk or its save
        if p.poll() is not None:                      # finished before the interruption (a chunk takes ~0.05 s)
            assert p.returncode == 0
            lines.append(p.stdout.read())
            ended = (f"a process finished the run after {seen} chunk lines and {time.time() - t_start:.1f} s: "
                     f"{''.join(lines)[-300:]!r}")
            break
        sig = rng.choice([signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
        p.send_signal(sig)
        p.wait(timeout=120)
        kinds.append(sig.name)
        started = started or checkpoint.latest_step(os.path.join(out, "checkpoints")) is not None
    r = _cli("train.py", *(["--resume", out] if started else args + ["--out", out]))
    assert r.returncode == 0, r.stderr
    assert leaves_equal(_final_state(out), _final_state(ref)), kinds
    print(f"{len(kinds)} interruptions ({ended}): {', '.join(kinds)}")
    assert len(kinds) >= 3, (kinds, ended)


def test_a_stalled_sweep_chunk_ends_with_one_line(tmp_path):
    """The sweep's chunks have the same watchdog: the fourth sleeps past its limit -> exit status 3."""
    code = ("import time\nimport rsjax.sweep as S\nfrom rsjax.config import make_config\n"
            "orig = S._chunk_and_gather\n"
            "def slow(chunk, ts, batched, i, n):\n"
            "    if i == 3:\n"
            "        time.sleep(300)\n"
            "    return orig(chunk, ts, batched, i, n)\n"
            "S._chunk_and_gather = slow\n"
            f"cfgs, seeds = S.population(make_config(**{KW!r}), {{'beta': [0.0, 0.3]}}, [0])\n"
            "S.run_sweep(cfgs, seeds, quiet=True, stall=(5.0, 3.0))\n")
    t0 = time.time()
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=240)
    assert r.returncode == 3, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: sweep chunk 4/") and " stalled: no progress for " in line and line.endswith(
        "the last checkpoint is none (a sweep keeps no checkpoints); exiting"), line
    assert time.time() - t0 < 200


def test_a_signal_during_start_up_is_not_lost(tmp_path):
    """SIGINT 0.5 s after launch (imports: a KeyboardInterrupt there used to be swallowed by JAX's gc
    callback and the run went on to its end): the run stops after its first chunk, exit 130."""
    out = str(tmp_path / "run")
    p = subprocess.Popen([sys.executable, "train.py", *ARGS, "--out", out], cwd=ROOT, env=_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("SIGINT: stopped at env step 750/4500, checkpoint saved in "), err


def test_an_early_signal_is_claimed_by_the_loop_or_delivered_at_release():
    from rsjax import signals
    signals.catch_early()
    os.kill(os.getpid(), signal.SIGINT)                  # recorded, not raised
    with signals.stop_on_signals() as flag:
        assert flag["signum"] == signal.SIGINT            # the training loop stops after its first chunk
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    signals.catch_early()
    os.kill(os.getpid(), signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):                # no loop claimed it: delivered at the end
        signals.release_early()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    signals.release_early()                               # nothing recorded: nothing happens
