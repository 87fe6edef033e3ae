"""The multi-host path on one machine: two real processes (coordinator on 127.0.0.1, gloo
collectives) run one `point_acc` sweep and write what the single-process sweep writes, one of
them 35 s late at the first gather; a peer killed mid-run gives the survivor one line and a
non-zero exit within a bounded time."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow      # three real processes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = ["--env", "point_acc", "--algo", "rs_sac", "--hidden", "32", "32", "--batch-size", "64", "--K", "4",
         "--learning-starts", "500", "--chunk-steps", "250", "--target-dtype", "float32",
         "--beta", "0", "0.3", "0.5", "--seeds", "0"]          # 3 members: padded to 4 over 2 processes


def _port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# sweep.py whose first chunk takes LATE_S seconds longer (as a slow compile on a loaded machine),
# so it reaches the first gather late: gloo alone gives up after 30 s (rsjax.distributed.barrier)
LATE_PEER = """import runpy, sys, time
import rsjax.sweep as s
late_s, real = float(sys.argv.pop(1)), s._chunk_and_gather
def chunk_and_gather(chunk, ts, batched, i, n_runs):
    if i == 0:
        time.sleep(late_s)
    return real(chunk, ts, batched, i, n_runs)
s._chunk_and_gather = chunk_and_gather
sys.argv[0] = sys.argv.pop(1)
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def _start(args, out, log, late_s=0.0, **kw):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    env.pop("XLA_FLAGS", None)
    late = ["-c", LATE_PEER, str(late_s)] if late_s else []
    return subprocess.Popen([sys.executable, *late, os.path.join(ROOT, "sweep.py"), *SMALL, *args, "--out", out],
                            stdout=log, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT, **kw)


def _pair(tmp_path, steps, name, late_s=0.0):
    """Two processes of one sweep; process 1 ``late_s`` seconds late at its first gather."""
    port = _port()
    out = str(tmp_path / name)
    logs = [open(tmp_path / f"{name}_{i}.log", "w") for i in range(2)]
    procs = [_start(["--steps", str(steps), "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                     "--process-id", str(i)], out, logs[i], late_s=late_s * i) for i in range(2)]
    return procs, logs, out


def _curves(out):
    with open(os.path.join(out, "results.json")) as f:
        return {k: np.asarray(v, float) for k, v in json.load(f)["curves"].items()}


def test_two_processes_equal_one(tmp_path):
    procs, logs, out = _pair(tmp_path, 1000, "two", late_s=35.0)       # a peer late past gloo's 30 s
    with open(tmp_path / "one.log", "w") as log:
        single = _start(["--steps", "1000"], str(tmp_path / "one"), log)
        assert single.wait(timeout=600) == 0, (tmp_path / "one.log").read_text()[-3000:]
    for p, log in zip(procs, logs):
        assert p.wait(timeout=600) == 0, open(log.name).read()[-3000:]
    text = (tmp_path / "two_0.log").read_text()
    assert "3 runs (3 beta x 1 seeds) in one jit" in text and "(2 processes)" in text, text
    assert "sharded over 2 devices" in text, text
    assert "final return" not in (tmp_path / "two_1.log").read_text()     # only process 0 reports
    two, one = _curves(out), _curves(str(tmp_path / "one"))
    assert two["critic_loss"].shape == one["critic_loss"].shape and one["critic_loss"].shape[1] == 3
    np.testing.assert_array_equal(two["env_steps"], one["env_steps"])
    # the same computation on 2 x 2 members instead of 1 x 3: rounding differs in the last bit and
    # 500 updates amplify it (as in tests/test_sharding.py): equal to float tolerance.
    rel = np.abs(two["critic_loss"] - one["critic_loss"]) / np.abs(one["critic_loss"])
    assert rel[0].max() <= 1e-5 and rel.max() <= 1e-3, rel


def test_a_killed_peer_ends_the_other_with_one_line(tmp_path):
    procs, logs, out = _pair(tmp_path, 200_000, "killed")       # far longer than the test waits
    try:
        deadline = time.time() + 300
        while "chunk 2/" not in (tmp_path / "killed_0.log").read_text():
            assert time.time() < deadline and procs[0].poll() is None, (tmp_path / "killed_0.log").read_text()[-3000:]
            time.sleep(0.5)
        procs[1].send_signal(signal.SIGKILL)
        t_kill = time.time()
        rc = procs[0].wait(timeout=120)
        waited = time.time() - t_kill
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for log in logs:
            log.close()
    text = (tmp_path / "killed_0.log").read_text()
    errors = [line for line in text.splitlines() if line.startswith("error:")]
    assert rc == 4 and waited < 120, (rc, waited, text[-3000:])
    assert len(errors) == 1 and "sweep process 0 of 2: lost contact with the other processes" in errors[0], text[-3000:]
    assert "Check failure stack trace" not in text       # ended before JAX's shutdown barrier aborts
    assert not os.path.exists(os.path.join(out, "results.json"))


def test_bad_process_flags_give_one_line(tmp_path):
    for args, msg in [(["--num-processes", "2"], "--num-processes and --process-id need --coordinator"),
                      (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"],
                       "--coordinator must be HOST:PORT"),
                      (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"],
                       "--process-id must be in [0, 2)")]:
        p = subprocess.run([sys.executable, os.path.join(ROOT, "sweep.py"), *SMALL, *args], capture_output=True,
                           text=True, cwd=ROOT, timeout=120)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: ") and msg in lines[0], p.stderr
