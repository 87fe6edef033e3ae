"""What a run reports while it trains: a progress bar on a terminal (tqdm), plain lines elsewhere,
and TensorBoard events (tensorboardX) in the run folder.

``Monitor(out_dir, total, initial, desc, log, quiet)``: when ``log`` is ``print``, output is not
quieted and stderr is a terminal, a tqdm bar counts env steps (rate, ETA, the latest training
return and losses) and other lines are written above it; otherwise every chunk is one plain line
through ``log``, as a log file or CI wants. ``events(dir, purge_step)``: a tensorboardX writer; a
resumed run passes the env step it resumed from as ``purge_step``, so TensorBoard drops the
events an interrupted process wrote after its last checkpoint. ``tensorboard --logdir runs/``
then compares runs side by side (README, "Watching a run").
"""
from __future__ import annotations

import math
import sys

NOT_SCALARS = ("chunk", "env_steps", "updates", "wall_s", "chunk_s", "episodes")   # counters and clocks


def interactive(log) -> bool:
    return log is print and sys.stderr.isatty()


def bar(total: int, desc: str, log=print, unit: str = "it"):
    """A tqdm bar of ``total`` on a terminal (``interactive(log)``), else None: the caller then
    prints its own plain lines (sweeps, attack searches, grid evaluations)."""
    if not interactive(log):
        return None
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, file=sys.stderr)


def say(pbar, log, text: str):
    """``text`` above ``pbar``, or through ``log`` when there is no bar."""
    if pbar is not None:
        pbar.write(text, file=sys.stdout)
    else:
        log(text)


def events(log_dir: str, purge_step=None):
    """A TensorBoard writer whose events go to ``log_dir`` (flushed every 10 s and on close)."""
    from tensorboardX import SummaryWriter
    return SummaryWriter(log_dir, purge_step=purge_step, flush_secs=10)


def write_scalars(writer, step: int, values: dict, prefix: str = "train/"):
    """Every finite number of ``values`` but the counters and clocks (NOT_SCALARS), as ``prefix + name``."""
    for k, v in values.items():
        if k not in NOT_SCALARS and isinstance(v, (int, float)) and math.isfinite(v):
            writer.add_scalar(prefix + k, float(v), int(step))


class Monitor:
    """Progress of one run (module doc)."""

    def __init__(self, out_dir: str, total: int, initial: int, desc: str, log=print, quiet=False,
                 purge_step=None, tensorboard=True):
        self.log, self.quiet = log, quiet
        self.bar = None
        if not quiet and interactive(log):
            from tqdm.auto import tqdm
            self.bar = tqdm(total=total, initial=initial, desc=desc, unit="step", dynamic_ncols=True,
                            smoothing=0.05, file=sys.stderr)
        self.tb = events(out_dir, purge_step) if tensorboard else None

    def line(self, text: str):
        """A message: above the bar, or through ``log``."""
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(text, file=sys.stdout)
        else:
            self.log(text)

    def chunk(self, m: dict, text: str):
        """After a chunk: its metrics ``m`` (with ``env_steps``) to TensorBoard, and the bar or ``text``."""
        if self.tb is not None:
            write_scalars(self.tb, m["env_steps"], m)
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"return {m['episode_return']:.1f} | critic {m['critic_loss']:.3g} "
                                     f"| alpha {m['alpha']:.3g}", refresh=False)
            self.bar.update(int(m["env_steps"]) - self.bar.n)
        else:
            self.log(text)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.tb is not None:
            self.tb.close()
            self.tb = None
