"""What a user sees around a run: the installed ``rsjax`` command, the progress bar on a terminal and
plain lines elsewhere, TensorBoard events of runs and sweeps (read back)."""
import json
import os
import pty
import select
import subprocess
import sys

import numpy as np
import pytest

from rsjax.config import make_config
from rsjax.run import run

from helpers import read_events

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["--env", "point_acc", "--steps", "2000", "--learning-starts", "500", "--chunk-steps", "500",
        "--hidden", "16", "16", "--batch-size", "32", "--K", "4"]


def _rsjax():
    exe = os.path.join(os.path.dirname(sys.executable), "rsjax")
    assert os.path.exists(exe), "the console script is installed by pip install -e . (pyproject [project.scripts])"
    return exe


def test_the_installed_command_runs_from_another_folder(tmp_path):
    r = subprocess.run([_rsjax(), "--version"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "rsjax 0.1.0"
    r = subprocess.run([_rsjax(), "train", "--help"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("usage: rsjax train") and "--target-dtype" in r.stdout
    r = subprocess.run([_rsjax(), "trian"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        "error: unknown command 'trian'; one of train, sweep, study, evaluate, attack, tabular (rsjax --help)"]


def _on_a_terminal(cmd, cwd):
    """Run ``cmd`` with stdout and stderr on a pseudo-terminal 120 columns wide; its output and exit code."""
    import fcntl
    import struct
    import termios
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    p = subprocess.Popen(cmd, stdout=slave, stderr=slave, stdin=subprocess.DEVNULL, cwd=cwd)
    os.close(slave)
    out = b""
    while True:
        if select.select([master], [], [], 1.0)[0]:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
        elif p.poll() is not None:
            break
    return out.decode(errors="replace"), p.wait()


@pytest.mark.slow
def test_a_terminal_gets_a_bar_and_a_log_gets_lines(tmp_path):
    out, rc = _on_a_terminal([_rsjax(), "train", *TINY, "--out", str(tmp_path / "tty")], tmp_path)
    assert rc == 0, out
    frames = out.replace("\r", "\n").splitlines()
    bars = [f for f in frames if "point_acc rs_sac:" in f and "step/s" in f]
    assert bars and "2000/2000" in bars[-1] and "return" in bars[-1], out
    assert not any(f.startswith("[point_acc rs_sac] step ") for f in frames)      # no plain chunk lines
    assert frames[[i for i, f in enumerate(frames) if f.strip()][-1]].startswith(f"done: {tmp_path / 'tty'}")
    r = subprocess.run([_rsjax(), "train", *TINY, "--out", str(tmp_path / "log")], cwd=tmp_path,
                       capture_output=True, text=True)
    lines = r.stdout.splitlines()
    assert r.returncode == 0 and "%|" not in r.stdout + r.stderr
    assert sum(x.startswith("[point_acc rs_sac] step ") for x in lines) == 3          # one per chunk
    assert lines[-1] == (f"done: {tmp_path / 'log'} (metrics.jsonl, learning_curve.png, checkpoints/, TensorBoard "
                         f"events); next: rsjax evaluate {tmp_path / 'log'}  |  tensorboard --logdir {tmp_path}")


def test_a_run_writes_its_metrics_as_tensorboard_scalars_and_a_resume_purges(tmp_path, small_kwargs):
    cfg = make_config(**small_kwargs)
    out = str(tmp_path / "r")
    run(cfg, out, seed=1, quiet=True, stop_after_chunks=2)
    first = read_events(out)
    rows = [json.loads(x) for x in open(os.path.join(out, "metrics.jsonl"))]
    assert [s for s, _ in first["train/critic_loss"]] == [int(r["env_steps"]) for r in rows]
    np.testing.assert_allclose([v for _, v in first["train/critic_loss"]], [r["critic_loss"] for r in rows], rtol=1e-6)
    assert "train/chunk" not in first and "train/alpha" in first and first[None] == []
    run(cfg, out, seed=1, quiet=True, resume=True)
    ev = read_events(out)
    rows = [json.loads(x) for x in open(os.path.join(out, "metrics.jsonl"))]
    assert len(rows) == cfg.num_chunks
    # the resumed process's session starts past the checkpoint: TensorBoard drops anything written after it
    assert ev[None] == [int(rows[1]["env_steps"]) + 1]
    assert [s for s, _ in ev["train/episode_return"]][-(cfg.num_chunks - 2):] == [int(r["env_steps"]) for r in rows[2:]]


def test_a_sweep_writes_one_stream_per_member(tmp_path, small_kwargs):
    from rsjax.sweep import member_names, population, run_sweep
    base = make_config(**{**small_kwargs, "total_steps": 1500})
    configs, seeds = population(base, {"beta": [0.1, 0.3]}, [0, 1])
    names = member_names(configs, seeds)
    assert names == ["beta=0.1,seed=0", "beta=0.1,seed=1", "beta=0.3,seed=0", "beta=0.3,seed=1"]
    res = run_sweep(configs, seeds, out_dir=str(tmp_path), quiet=True)
    for j, name in enumerate(names):
        ev = read_events(os.path.join(tmp_path, "tb", name))
        np.testing.assert_allclose([v for _, v in ev["train/alpha"]], res["metrics"]["alpha"][:, j], rtol=1e-6)


def test_a_second_writer_is_refused_naming_the_holder_and_a_dead_holder_is_taken_over(tmp_path):
    """Two processes: one holds a run folder's lock, the other is refused with one line naming it;
    once the holder is killed (-9), the lock is taken over with a warning."""
    import signal
    import socket
    import time
    from rsjax.lock import Locked, writer_lock
    lock = str(tmp_path / "run" / ".lock")
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from rsjax.lock import writer_lock\n"
                               f"with writer_lock({lock!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(Locked, match=rf"the run is being written by pid {holder.pid} on {socket.gethostname()} "
                                     r"since \d{4}-\d\d-\d\d \d\d:\d\d:\d\d \(lock .*\.lock\)"):
        with writer_lock(lock, "the run"):
            pass
    r = subprocess.run([_rsjax(), "train", *TINY, "--out", str(tmp_path / "run")], capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.strip().startswith(f"error: the run {tmp_path / 'run'} is being written "
                                                             f"by pid {holder.pid}")
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    time.sleep(0.1)
    lines = []
    with writer_lock(lock, "the run", log=lines.append):
        assert lines == [f"warning: the run was left locked by pid {holder.pid} on {socket.gethostname()} since "
                         + lines[0].split(" since ")[1]] and lines[0].endswith("no longer running; taken over")
    with writer_lock(lock, "the run", log=lines.append):      # released cleanly: no warning the second time
        assert len(lines) == 1


@pytest.mark.slow
def test_a_study_on_a_terminal_gets_a_bar_of_its_pieces(tmp_path):
    out = str(tmp_path / "study")
    args = [_rsjax(), "study", "robustness", *TINY, "--seeds", "0", "1", "--algos", "sac", "--episodes", "1",
            "--eval-policies", "1", "--grid-mu", "0.0", "--grid-sigma", "0.2", "--out", out]
    text, rc = _on_a_terminal(args, tmp_path)
    assert rc == 0, text
    frames = text.replace("\r", "\n").splitlines()
    bars = [f for f in frames if "point_acc study: pieces" in f]
    assert bars and "2/2" in bars[-1] and "0 found done" in bars[-1], text
    assert not any(f.startswith("[point_acc study] 1/2 |") for f in frames)      # the bar, not the lines
    assert any("[point_acc study] piece 2/2: sac seed 1" in f for f in frames)


@pytest.mark.slow
def test_two_study_processes_split_the_pieces_and_each_summary_has_all(tmp_path):
    out = str(tmp_path / "study")
    args = [_rsjax(), "study", "robustness", *TINY, "--seeds", "0", "1", "--algos", "sac", "rs_sac",
            "--episodes", "1", "--eval-policies", "1", "--grid-mu", "0.0", "--grid-sigma", "0.2", "--out", out]
    procs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
             for _ in range(2)]
    logs = [p.communicate()[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], logs
    made = [[x.split(": ", 1)[1] for x in log.splitlines() if "] piece " in x] for log in logs]
    assert sorted(made[0] + made[1]) == sorted(f"{a} seed {s}" for a in ("sac", "rs_sac") for s in (0, 1)), logs
    assert made[0] and made[1], "both processes made pieces"
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["missing"] == [] and len(s["done"]) == 4
