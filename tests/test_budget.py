"""The budget study (rsjax.study.budget) end to end on point_acc: milestone pieces, their equality with
the robustness piece of a run that stops there, a killed run's missing piece, a lost run reproduced."""
import json
import os
import shutil

import numpy as np
import pytest

from rsjax import study
from rsjax.study.budget import budget, milestone_chunk
from rsjax.study.verdict import about_equal, above

# buffer_size 1000 <= every run's steps: the runs of 1000 and 3000 steps allocate the same buffer, so the
# first 1000 steps of the long run are those of the short one
KW = dict(learning_starts=500, chunk_steps=250, hidden=(16, 16), batch_size=32, K=4, buffer_size=1000)
GRID = dict(eval_policies=2, episodes=2, grid_mu=[-0.2, 0.0], grid_sigma=[0.2, 1.0])


def _piece(out, steps, algo, seed=0):
    return json.load(open(os.path.join(out, f"m{steps // 1000}k", algo, f"seed{seed}.json")))


@pytest.mark.slow
def test_budget_milestones_equal_short_runs_and_survive_a_lost_run(tmp_path, capsys):
    out = str(tmp_path / "budget")
    s = budget(env="point_acc", out=out, algos=("sac", "rs_sac"), seeds=(0,), milestones=(1000, 2000, 3000),
               overrides=dict(KW, total_steps=3000), **GRID)
    for f in ("budget.json", "budget.csv", "budget.png", "m1k/summary.json", "m3k/grid_average.png",
              "m2k/rs_sac/seed0_actor.npz"):
        assert os.path.exists(os.path.join(out, f)), f
    first = _piece(out, 1000, "rs_sac")
    assert first["env_steps"] == 1000 and first["kept_chunks"] == [1, 2] and len(first["curve"]["env_steps"]) == 2
    assert first["config"]["total_steps"] == 3000
    # the summary's rows are the pieces' numbers
    rows = s["algos"]["rs_sac"]
    assert [r["env_steps"] for r in rows] == [1000, 2000, 3000]
    for r in rows:
        p = _piece(out, r["env_steps"], "rs_sac")
        assert r["grid_average_mean"] == pytest.approx(np.mean(p["scores"]))
        sc = np.asarray(p["scores"])
        assert r["last_sigma_mean"] == pytest.approx(np.mean(sc[:, -1]))
        assert r["sigma_ratio_mean"] == pytest.approx(np.mean(sc[:, -1]) / np.mean(sc[:, 0]))
    assert json.load(open(os.path.join(out, "m1k", "summary.json")))["budget"].startswith("1k steps")
    # every claim at every milestone, on the seeds there: one seed a side gives no verdict
    from rsjax.study.budget import CLAIMS
    assert [(v["env_steps"], v["claim"]) for v in s["verdicts"]] == [
        (m, c[0]) for c in CLAIMS if "dr_sac" not in c[3:] for m in (1000, 2000, 3000)]
    assert {v["verdict"] for v in s["verdicts"]} == {"no verdict (fewer than 2 seeds a side)"}
    assert s["verdicts"][0]["seeds_a"] == [0] == s["verdicts"][0]["seeds_b"]
    assert os.path.exists(os.path.join(out, "verdicts.csv"))
    table = open(os.path.join(out, "budget.md")).read()
    assert f"| 1k | {s['algos']['sac'][0]['grid_average_mean']:,.1f} (1) |" in table

    # the 1k milestone of the 3k run is the robustness piece of a run of 1k steps
    ref = study.robustness(env="point_acc", out=str(tmp_path / "ref"), algos=("rs_sac",), seeds=(0,),
                           overrides=dict(KW, total_steps=1000), **GRID)
    assert ref["algos"]["rs_sac"]["mean_grid"] == first["scores"]

    # killed after passing 1k but before its piece was written: the next call writes it from the snapshots
    shutil.rmtree(os.path.join(out, "m1k", "sac"))
    shutil.rmtree(os.path.join(out, "m3k", "sac"))
    capsys.readouterr()
    budget(env="point_acc", out=out, algos=("sac", "rs_sac"), seeds=(0,), milestones=(1000, 2000, 3000),
           overrides=dict(KW, total_steps=3000), **GRID)
    assert "rs_sac seed 0: found" in capsys.readouterr().out
    assert os.path.exists(os.path.join(out, "m1k", "sac", "seed0.json"))
    scores3k = _piece(out, 3000, "sac")["scores"]

    # a lost run folder: the restarted run reproduces the committed milestones and says so
    shutil.rmtree(os.path.join(out, "_runs", "sac_seed0"))
    os.remove(os.path.join(out, "m3k", "sac", "seed0.json"))
    budget(env="point_acc", out=out, algos=("sac",), seeds=(0,), milestones=(1000, 2000, 3000),
           overrides=dict(KW, total_steps=3000), **GRID)
    assert "reproduces the committed piece bit for bit" in capsys.readouterr().out
    assert _piece(out, 1000, "sac")["reproduced"][-1]["bit_equal"] is True
    assert _piece(out, 3000, "sac")["scores"] == scores3k

    # a piece another run made (another machine kind: other kernels, another trajectory), found when a
    # run restarts past it: moved to superseded/ with the check, this run's policies evaluated in its place
    from rsjax.study.budget import budget_configs, budget_piece
    actor = os.path.join(out, "m1k", "sac", "seed0_actor.npz")
    with np.load(actor) as z:
        arrs = {k: z[k] for k in z.files}
    arrs[sorted(arrs)[0]] = arrs[sorted(arrs)[0]] + 1.0
    np.savez_compressed(actor, **arrs)
    old = _piece(out, 1000, "sac")
    milestones = (1000, 2000, 3000)
    cfg = budget_configs("point_acc", ("sac",), dict(KW, total_steps=3000), milestones)["sac"]
    capsys.readouterr()
    budget_piece(cfg, 0, out, os.path.join(out, "_runs"), milestones=milestones, eval_policies=2, episodes=2,
                 mus=GRID["grid_mu"], sigmas=GRID["grid_sigma"], algos=("sac",), seeds=(0,))
    said = capsys.readouterr().out
    assert "at 1k] the run's policy differs from the committed piece" in said and "at 2k]" not in said
    moved = json.load(open(os.path.join(out, "superseded", "m1k", "sac", "seed0.json")))
    assert moved["superseded"]["bit_equal"] is False and moved["scores"] == old["scores"]
    assert os.path.exists(os.path.join(out, "superseded", "m1k", "sac", "seed0_actor.npz"))
    new = _piece(out, 1000, "sac")
    assert new["supersedes"] == os.path.join("superseded", "m1k", "sac", "seed0.json")
    assert new["scores"] == old["scores"] and "reproduced" not in new and new["machine"]["kind"]
    assert _piece(out, 2000, "sac")["reproduced"][-1]["bit_equal"] is True      # untouched
    # killed after moving a differing piece away, before writing its successor: the next start evaluates
    # it and still links the superseded one; a second superseded piece of a seed is seed0_2
    os.remove(os.path.join(out, "m1k", "sac", "seed0.json"))
    budget_piece(cfg, 0, out, os.path.join(out, "_runs"), milestones=milestones, eval_policies=2, episodes=2,
                 mus=GRID["grid_mu"], sigmas=GRID["grid_sigma"], algos=("sac",), seeds=(0,))
    assert _piece(out, 1000, "sac")["supersedes"] == os.path.join("superseded", "m1k", "sac", "seed0.json")
    open(os.path.join(out, "m1k", "sac", "seed0_attack.json"), "w").write("{}")
    os.remove(os.path.join(out, "m1k", "sac", "seed0_actor.npz"))         # a piece without its actor differs
    budget_piece(cfg, 0, out, os.path.join(out, "_runs"), milestones=milestones, eval_policies=2, episodes=2,
                 mus=GRID["grid_mu"], sigmas=GRID["grid_sigma"], algos=("sac",), seeds=(0,))
    second = os.path.join(out, "superseded", "m1k", "sac", "seed0_2")
    assert os.path.exists(second + ".json") and os.path.exists(second + "_attack.json")
    assert not os.path.exists(os.path.join(out, "m1k", "sac", "seed0_attack.json"))
    assert _piece(out, 1000, "sac")["supersedes"] == os.path.relpath(second + ".json", out)


def test_budget_refuses_a_milestone_that_is_not_a_chunk_end():
    from rsjax.config import make_config
    cfg = make_config(env="point_acc", algo="sac", total_steps=3000, learning_starts=500, chunk_steps=250)
    assert milestone_chunk(cfg, 1000) == 2 and milestone_chunk(cfg, 3000) == 10
    for bad in (1100, 500, 3250):
        with pytest.raises(ValueError, match=f"milestone {bad} is not the end of a chunk"):
            milestone_chunk(cfg, bad)


def test_the_verdict_rule_of_plan_md():
    # gap against the larger of the two population stds (ddof 0)
    assert above([10, 12], [0, 2])["verdict"] == "holds"                                  # gap 10 > std 1
    assert above([3, 5], [0, 6])["verdict"] == "unresolved"                               # gap 1 <= std 3
    assert above([1, 3], [1, 1])["verdict"] == "unresolved"                               # gap 1 == std 1
    assert above([0, 2], [0, 2])["verdict"] == "does not hold (within the seed spread)"   # gap 0
    assert above([0, 2], [0, 4])["verdict"] == "does not hold (within the seed spread)"   # gap -1, std 2
    assert above([0, 2], [2, 4])["verdict"] == "does not hold (clearly)"                  # gap -2, std 1
    r = above([1.0, 2.0, 3.0], [2.0, 2.0])
    assert r["gap"] == pytest.approx(0.0) and r["std"] == pytest.approx(np.std([1, 2, 3])) and r["seeds"] == (3, 2)
    assert about_equal([0, 2], [1, 3])["verdict"] == "holds"                              # |gap| 1 <= std 1
    assert about_equal([0, 2], [5, 7])["verdict"] == "does not hold"
    # no verdict from one seed a side (no spread) or a non-finite value
    assert above([5.0], [0.0, 1.0])["verdict"] == "no verdict (fewer than 2 seeds a side)"
    assert about_equal([1.0, float("nan")], [0.0, 1.0])["verdict"] == "no verdict (a non-finite value)"


def _row(steps, ga):
    """A summary row of ``budget``'s shape, seeds 0.. with grid averages ``ga`` and the other columns
    derived from them."""
    ga = np.asarray(ga, dtype=float)
    r = {"env_steps": steps, "seeds": list(range(len(ga)))}
    for k, v in (("grid_average", ga), ("last_sigma", ga / 2), ("sigma_ratio", ga / 1000),
                 ("final_train_return", ga * 2)):
        r.update({f"{k}_mean": v.mean(), f"{k}_std": v.std(), f"{k}_per_seed": v.tolist()})
    return r


def test_budget_verdicts_judge_each_claim_on_its_own_pair_where_both_have_reached():
    from rsjax.study.budget import verdicts

    summary = {"algos": {"sac": [_row(1000, [1000, 1100, 1200]), _row(2000, [1500, 1510, 1520])],
                         "rs_sac": [_row(1000, [1400, 1450, 1500])],
                         "dr_sac": [_row(1000, [1150, 1160, 1170]), _row(2000, [1000, 1100])]}}
    by = {(v["claim"].split(":")[0], v["env_steps"]): v for v in verdicts(summary)}
    dr_sac = by[("DR-SAC more robust than SAC", 1000)]
    assert (dr_sac["a"], dr_sac["b"], dr_sac["verdict"]) == ("dr_sac", "sac", "unresolved")  # gap 60, std 82
    assert dr_sac["gap"] == pytest.approx(60.0)
    assert by[("DR-SAC more robust than SAC", 2000)]["verdict"] == "does not hold (clearly)"  # -460 against 50
    below = by[("DR-SAC below RS-SAC", 1000)]
    assert (below["a"], below["b"], below["verdict"]) == ("rs_sac", "dr_sac", "holds")      # 290 against 41
    assert below["seeds_a"] == [0, 1, 2] and ("DR-SAC below RS-SAC", 2000) not in by       # RS-SAC not at 2k
    assert {k for k in by if k[1] == 2000} == {("DR-SAC more robust than SAC", 2000)}
    # without DR-SAC, its claims are left out, not judged as missing
    assert not any("DR-SAC" in v["claim"] for v in verdicts({"algos": {k: summary["algos"][k]
                                                                       for k in ("sac", "rs_sac")}}))


def test_budget_table_puts_each_milestone_and_verdict_in_its_cell():
    from rsjax.study.report import budget_table

    summary = {"env": "toy", "last_sigma": 2.0,
               "algos": {"sac": [_row(1000, [1000, 1100, 1200]), _row(2000, [1500, 1500, 1500])],
                         "rs_sac": [_row(1000, [900])]},
               "verdicts": [{"env_steps": 1000, "claim": "c1", "a": "rs_sac", "b": "sac", "seeds_a": [0],
                             "seeds_b": [0, 1, 2], "verdict": "no verdict (fewer than 2 seeds a side)",
                             "gap": float("nan"), "std": float("nan")},
                            {"env_steps": 2000, "claim": "c1", "a": "rs_sac", "b": "sac", "seeds_a": [0, 1],
                             "seeds_b": [0, 1, 2], "verdict": "does not hold (clearly)", "gap": -1234.5, "std": 81.6}]}
    lines = budget_table(summary).splitlines()
    assert lines[2].startswith("| env steps | grid average (seeds), sac | grid average (seeds), rs_sac | sigma-2 column")
    assert lines[4] == ("| 1k | 1,100.0 +- 81.6 (3) | 900.0 (1) | 550 +- 41 | 450 | 1.10 +- 0.08 | 0.90 "
                        "| 2,200 +- 163 | 1,800 |")
    assert lines[5] == "| 2k | 1,500.0 +- 0.0 (3) | - | 750 +- 0 | - | 1.50 +- 0.00 | - | 3,000 +- 0 | - |"
    assert lines[-1] == ("| c1 | no verdict (fewer than 2 seeds a side) | does not hold (clearly): gap -1,234, "
                         "std 82; rs_sac 2, sac 3 seeds |")


def test_budget_status_reads_pieces_checkpoints_locks_and_rates(tmp_path, capsys):
    """``budget --status``: committed and reproduced milestones, the checkpoint, a live lock holder
    (a dead one's file ignored), env steps left and the ETA at the run's rate, else the latest piece's."""
    import socket
    import subprocess
    import time

    from rsjax.study.cli import main

    out, work = tmp_path / "study", tmp_path / "work"

    def put(path, rec):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rec))

    put(out / "m1k/rs_sac/seed0.json", {"env_steps": 1000, "train_wall_s": 10.0, "reproduced": [{"bit_equal": True}]})
    put(out / "m2k/rs_sac/seed0.json", {"env_steps": 2000, "train_wall_s": 40.0, "reproduced": [{"bit_equal": False}]})
    put(out / "m3k/sac/seed0.json", {"env_steps": 3000, "train_wall_s": 30.0})
    run = work / "rs_sac_seed0"
    put(run / "checkpoints/8/rsjax_manifest.json", {"files": {}})
    # chunks 1-8 in two processes (wall_s restarts at chunk 5): each one's first chunk compiled, left out
    (run / "metrics.jsonl").write_text("".join(
        json.dumps({"chunk": c, "chunk_s": 60.0 if c in (1, 5) else 2.5, "wall_s": 100.0 + 10 * (c - 1 if c < 5 else c - 5)})
        + "\n" for c in range(1, 9)))
    now = time.strftime("%Y-%m-%d %H:%M:%S")
    put(out / "m3k/rs_sac/seed1.lock.json", {"pid": os.getpid(), "host": socket.gethostname(), "since": now})
    dead = subprocess.Popen(["true"])
    dead.wait()
    put(out / "m3k/sac/seed1.lock.json", {"pid": dead.pid, "host": socket.gethostname(), "since": now})
    # a live pid that was reused: this process started after the lock was taken
    put(out / "m3k/sac/seed0.lock.json", {"pid": os.getpid(), "host": socket.gethostname(),
                                          "since": "2001-01-01 00:00:00"})

    rows = main(["budget", "--status", "--env", "point_acc", "--algos", "rs_sac", "sac", "--seeds", "0", "1",
                 "--steps", "3000", "--learning-starts", "500", "--chunk-steps", "250",
                 "--milestones", "1000", "2000", "3000", "--out", str(out), "--work", str(work)])
    by = {(r["algo"], r["seed"]): r for r in rows}
    r = by["rs_sac", 0]
    assert (r["committed"], r["reproduced"], r["differs"]) == ([1000, 2000], [1000], [2000])
    assert (r["checkpoint"], r["running"], r["left"]) == (2500, None, 500)
    assert r["rate"] == pytest.approx(100.0) and r["rate_from"] == "run" and r["eta_s"] == pytest.approx(5.0)
    r = by["rs_sac", 1]       # held by this live process; no run folder: the rate of rs_sac's latest piece
    assert r["running"] == os.getpid() and r["left"] == 3000 and r["committed"] == []
    assert r["rate"] == pytest.approx(50.0) and r["rate_from"] == "piece" and r["eta_s"] == pytest.approx(60.0)
    assert by["sac", 0]["left"] == 0 and by["sac", 0]["eta_s"] == 0.0 and by["sac", 0]["running"] is None
    assert by["sac", 1]["running"] is None and by["sac", 1]["rate"] == pytest.approx(100.0)
    text = capsys.readouterr().out
    assert "1k= 2k!" in text and f"running {os.getpid()}" in text and "stopped" in text and "not started" in text
    assert "left: rs_sac 3.5k env steps, sac 3k env steps" in text


def test_budget_figure_draws_milestones_with_fewer_seeds(tmp_path):
    """A milestone only some seeds have reached is drawn (dashed, hollow) rather than dropped or fatal."""
    from rsjax import plots

    summary = {"last_sigma": 2.0, "algos": {"sac": [_row(1000, [1, 2, 3]), _row(2000, [4, 5, 6]), _row(3000, [7])],
                                            "rs_sac": [_row(1000, [1])]}}
    path = tmp_path / "budget.png"
    plots.budget_figure(summary, str(path), title="toy")
    assert path.stat().st_size > 10_000
