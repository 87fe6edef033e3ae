"""The worst-case context curve per algorithm for a robustness study's pieces (docs/attack.md).

For every finished piece ``DIR/ALGO/seed{S}.json`` (its final actor in
``seed{S}_actor.npz``), ``rsjax.attack`` searches the worst context sequence
within +-eps for each eps and writes ``DIR/ALGO/seed{S}_attack.json``
(resumable: a piece with its attack file is not redone). The aggregate
``DIR/attack.csv`` / ``attack.png`` show the worst case found and the return
under random deltas against eps, mean +- std over seeds, all algorithms on one
figure.
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

from rsjax import io
from rsjax.attack import Search, attack
from rsjax.config import from_dict
from rsjax.study.common import load_actor, progress, with_finished
from rsjax.study.robustness import algo_rank
from rsjax.train import make_train

EPS = (0.0, 0.1, 0.25, 0.5, 1.0)


def _finished_curve(target, eps, search):
    """The curve of a finished attack file made with these eps and this search, else None."""
    if not os.path.exists(target):
        return None
    rec = io.read_json(target)
    return rec["curve"] if rec["eps"] == list(eps) and rec["search"] == dataclasses.asdict(search) else None


def attack_pieces(*, out: str, algos, seeds, eps=EPS, search: Search = Search(), force=False, log=print):
    """Attack every finished piece of ``algos`` x ``seeds`` that lacks its attack file; the summary and
    figure are rewritten after each new attack, from every finished attack in ``out`` (of other
    algorithms and seeds too, with these eps and search), so an interrupted or partial pass leaves them whole; an attack file another process writes meanwhile is
    read at the next summary, and then not attacked again here."""
    finished = lambda a, s: os.path.exists(os.path.join(out, a, f"seed{s}.json"))  # noqa: E731
    pieces = [(a, s) for s in seeds for a in algos if finished(a, s)]
    if not pieces:
        raise ValueError(f"no finished pieces of {', '.join(algos)} in {out}")
    every_algo, every_seed = with_finished(out, algos, seeds, order=algo_rank)
    known = [(a, s) for a in every_algo for s in every_seed if finished(a, s)]
    target_of = {(a, s): os.path.join(out, a, f"seed{s}_attack.json") for a, s in known}
    curve_of = {p: _finished_curve(target_of[p], eps, search) for p in known}   # each attack file read once found

    def by_algo():
        curves = {}
        for p in curve_of:
            if curve_of[p] is None:      # another process may have finished it meanwhile
                curve_of[p] = _finished_curve(target_of[p], eps, search)
            if curve_of[p] is not None:
                curves.setdefault(p[0], []).append(curve_of[p])
        return curves

    say = progress("attack", log)
    for n, (algo, seed) in enumerate(pieces):
        if not force and curve_of[algo, seed] is not None:
            continue
        path = os.path.join(out, algo, f"seed{seed}.json")
        piece = io.read_json(path)
        cfg = from_dict(piece["config"])
        trainer = make_train(cfg)
        actor = load_actor(path, trainer.nets)
        log(f"[attack] {algo} seed {seed}")
        curve = attack(trainer.env, lambda o, p=actor: trainer.nets.deterministic(p, o),
                       trainer.env.make_params(cfg.mu, cfg.sigma), eps, search, log)
        io.write_json(target_of[algo, seed], {"algo": algo, "seed": seed, "eps": list(eps),
                                              "search": dataclasses.asdict(search), "curve": curve})
        curve_of[algo, seed] = curve
        summarise_attacks(out, by_algo(), search)
        say(n + 1, len(pieces))
    return summarise_attacks(out, by_algo(), search)


def summarise_attacks(out, curves, search):
    from rsjax import plots

    rows = []
    for algo, per_seed in curves.items():
        for i, e in enumerate(r["eps"] for r in per_seed[0]):
            w = [c[i]["worst"] for c in per_seed]
            rnd = [c[i]["random_mean"] for c in per_seed]
            rows.append(dict(algo=algo, eps=e, seeds=len(per_seed), worst_mean=float(np.mean(w)),
                             worst_std=float(np.std(w)), random_mean=float(np.mean(rnd)),
                             nominal_mean=float(np.mean([c[i]["nominal"] for c in per_seed]))))
    io.write_csv(os.path.join(out, "attack.csv"), rows)
    io.write_json(os.path.join(out, "attack.json"), {"search": dataclasses.asdict(search), "rows": rows})
    plots.attack_curve(curves, os.path.join(out, "attack.png"),
                       title=f"worst case found within +-eps per step (CEM {search.candidates} x <= "
                             f"{search.iterations}, {search.segments} segments, {search.seeds} episodes)\n"
                             "error bars: std over seeds")
    return rows
