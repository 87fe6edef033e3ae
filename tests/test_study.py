"""The study commands end to end on point_acc (tiny): files, numbers, resume."""
import json
import os

import numpy as np
import pytest

from rsjax import study

pytestmark = pytest.mark.slow      # end to end: the fast loop (-m "not mjx and not slow") skips it
TINY = ["--env", "point_acc", "--seeds", "0", "1", "--steps", "1500", "--learning-starts", "500",
        "--chunk-steps", "250", "--hidden", "16", "16", "--batch-size", "32", "--K", "4",
        "--episodes", "2", "--eval-policies", "2", "--grid-mu", "-0.2", "0.0", "--grid-sigma", "0.2", "1.0"]


def test_robustness_study_writes_pieces_and_resumes(tmp_path, capsys):
    out = str(tmp_path / "study")
    study.main(["robustness", *TINY, "--algos", "sac", "rs_sac", "--out", out, "--fixed-mu", "0.0"])
    for f in ("summary.json", "grid_average.csv", "grid_average.png", "heatmap_sac.png", "heatmap_rs_sac.png",
              "return_vs_sigma.png", "training_curves.png", "sac/seed0.json", "rs_sac/seed1.json",
              "rs_sac/seed1_actor.npz"):
        assert os.path.exists(os.path.join(out, f)), f
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["missing"] == [] and len(s["done"]) == 4
    pieces = [json.load(open(os.path.join(out, "rs_sac", f"seed{i}.json"))) for i in (0, 1)]
    sc = np.asarray([p["scores"] for p in pieces])
    assert sc.shape == (2, 2, 2) and np.all(np.isfinite(sc))
    # a piece's score is the mean of its kept policies' grids
    np.testing.assert_allclose(np.asarray(pieces[0]["per_policy"]).mean(0), sc[0], rtol=1e-5)
    assert pieces[0]["kept_chunks"] == [3, 4]
    np.testing.assert_allclose(s["algos"]["rs_sac"]["grid_average_mean"], sc.mean(), rtol=1e-6)
    rs, sac = s["algos"]["rs_sac"], s["algos"]["sac"]
    cols = sc.mean(0).mean(0)                                   # mean over seeds, then over mu, per sigma
    np.testing.assert_allclose(rs["sigma_column_means"], cols, rtol=1e-6)
    np.testing.assert_allclose(rs["sigma_ratio"], cols[-1] / cols[0], rtol=1e-6)
    per_seed = sc.mean(1)                                       # (seeds, sigma)
    np.testing.assert_allclose(rs["sigma_ratio_per_seed"], per_seed[:, -1] / per_seed[:, 0], rtol=1e-6)
    np.testing.assert_allclose(rs["sigma_last_minus_first_per_seed"], per_seed[:, -1] - per_seed[:, 0], rtol=1e-5)
    # summary.md: one row per algorithm, best grid average first, with the numbers of summary.json
    rows = [r for r in open(os.path.join(out, "summary.md")).read().splitlines() if r.startswith("| ")][1:]
    best, second = sorted(("rs_sac", "sac"), key=lambda a: -s["algos"][a]["grid_average_mean"])
    assert [r.split(" | ")[0] for r in rows] == [f"| {best}", f"| {second}"]
    rs_row = rows[[best, second].index("rs_sac")].split(" | ")
    assert rs_row[2] == f"**{rs['grid_average_mean']:.1f} +- {rs['grid_average_std']:.1f}**" and rs_row[-3] == "-"
    sac_row = rows[[best, second].index("sac")].split(" | ")
    mine, ref = np.asarray(s["algos"]["sac"]["mean_grid"]), np.asarray(rs["mean_grid"])
    assert sac_row[-3] == f"{int((mine > ref).sum())} / {int((mine < ref).sum())}"
    assert rs["cells_above"]["sac"] == int((np.asarray(rs["mean_grid"]) > np.asarray(sac["mean_grid"])).sum())
    assert rs["cells_above"]["sac"] + sac["cells_above"]["rs_sac"] <= 4
    final = [np.nanmean([np.nan if v is None else v for v in p["curve"]["episode_return"]][-10:]) for p in pieces]
    np.testing.assert_allclose(rs["final_train_return_per_seed"], final, rtol=1e-6)
    assert pieces[0]["config"]["beta"] == 0.3
    assert json.load(open(os.path.join(out, "sac", "seed0.json")))["config"]["beta"] == 0.0
    capsys.readouterr()
    study.main(["robustness", *TINY, "--algos", "sac", "rs_sac", "--out", out])
    log = capsys.readouterr().out
    assert "sac seed 0: found" in log and "rs_sac seed 1: found" in log and "eval]" not in log
    # rerunning a subset keeps every finished piece in the summary (it used to shrink to the subset)
    again = study.main(["robustness", *TINY, "--seeds", "1", "--algos", "rs_sac", "--out", out])
    assert list(again["algos"]) == ["sac", "rs_sac"] and len(again["done"]) == 4 and again["missing"] == []
    assert json.load(open(os.path.join(out, "summary.json")))["algos"]["sac"]["seeds"] == [0, 1]


def test_robustness_study_refuses_pieces_of_other_settings(tmp_path):
    out = str(tmp_path / "study")
    args = ["robustness", *TINY, "--seeds", "0", "--algos", "sac", "--out", out]
    study.main(args)
    with pytest.raises(SystemExit, match="other settings.*total_steps"):
        study.main(args[:args.index("--steps") + 1] + ["1750"] + args[args.index("--steps") + 2:])


def test_robustness_study_resumes_a_piece_from_its_run_folder(tmp_path, capsys):
    """An interrupted piece continues from its checkpoint: the piece equals an uninterrupted one."""
    from rsjax.config import make_config
    from rsjax.run import run

    kw = dict(env="point_acc", algo="sac", total_steps=1500, learning_starts=500, chunk_steps=250,
              hidden=(16, 16), batch_size=32)
    work = tmp_path / "work"
    run(make_config(**kw), str(work / "sac_seed0"), 0, stop_after_chunks=2, quiet=True)
    common = dict(env="point_acc", algos=("sac",), seeds=(0,), eval_policies=2, episodes=2,
                  grid_mu=[0.0], grid_sigma=[0.2, 1.0],
                  overrides={k: v for k, v in kw.items() if k not in ("env", "algo")})
    resumed = study.robustness(out=str(tmp_path / "a"), work_dir=str(work), **common)
    fresh = study.robustness(out=str(tmp_path / "b"), work_dir=str(tmp_path / "w2"), **common)
    assert "resumed" in capsys.readouterr().out
    assert resumed["algos"]["sac"]["mean_grid"] == fresh["algos"]["sac"]["mean_grid"]


def test_ablation_c_pieces_resume_and_share_one_compile(tmp_path, capsys):
    from rsjax.run import programs
    from rsjax.config import make_config

    out = str(tmp_path / "abl")
    args = ["ablation-c", *TINY, "--c", "0.1", "1.0", "--out", out]
    study.main(args)
    d = json.load(open(os.path.join(out, "ablation_c.json")))
    assert sorted(d["by_c"]) == ["0.1", "1"] and all(v["n"] == 2 for v in d["by_c"].values())
    assert d["missing"] == []
    for f in ("ablation_c.png", "ablation_c.csv", "c0.1/seed0.json", "c1/seed1.json"):
        assert os.path.exists(os.path.join(out, f)), f
    piece = json.load(open(os.path.join(out, "c1", "seed1.json")))
    assert piece["config"]["c"] == 1.0 and piece["seed"] == 1
    assert d["by_c"]["1"]["mean"] == pytest.approx(np.mean([r["grid_average"] for r in d["rows"] if r["c"] == 1.0]))
    # the four pieces (two c, two seeds) reused one compiled chunk program
    cfg = make_config(env="point_acc", algo="rs_sac", total_steps=1500, learning_starts=500, chunk_steps=250,
                      hidden=(16, 16), batch_size=32, K=4)
    assert programs(cfg)[2]._cache_size() == 1
    assert "1/4" in capsys.readouterr().out          # progress lines
    study.main(args)
    log = capsys.readouterr().out
    assert "c=0.1 seed 0: found" in log and "eval]" not in log
    subset = study.main(["ablation-c", *TINY, "--seeds", "0", "--c", "1.0", "--out", out])
    assert sorted(subset["by_c"]) == ["0.1", "1"] and all(v["n"] == 2 for v in subset["by_c"].values())
    # a reference: a robustness study folder made of the c = 1 pieces (pieces are robustness pieces)
    import shutil
    from rsjax.study.robustness import summarise_robustness
    ref = str(tmp_path / "ref")
    shutil.copytree(os.path.join(out, "c1"), os.path.join(ref, "rs_sac"))
    summarise_robustness(ref, "point_acc", ["rs_sac"], [0, 1], log=lambda *_: None)
    with_ref = study.main([*args, "--reference", ref])
    r = with_ref["reference"]["algos"]["rs_sac"]
    assert r["n"] == 2 and r["mean"] == pytest.approx(d["by_c"]["1"]["mean"])
    assert r["std"] == pytest.approx(d["by_c"]["1"]["std"])
    assert json.load(open(os.path.join(out, "ablation_c.json")))["reference"]["path"] == ref
    # a reference at another budget is refused before any training
    fresh = str(tmp_path / "abl2")
    with pytest.raises(SystemExit, match="total_steps is 1500, the ablation's 1000"):
        study.main(["ablation-c", *TINY, "--steps", "1000", "--c", "0.1", "--out", fresh, "--reference", ref])
    assert not os.path.exists(os.path.join(fresh, "c0.1"))
    with pytest.raises(SystemExit, match="no summary.json"):
        study.main([*args, "--reference", str(tmp_path)])


def test_inventory_study_pieces_against_base_stock(tmp_path, capsys):
    out = str(tmp_path / "inv")
    args = ["inventory", "--seeds", "0", "--steps", "1000", "--learning-starts", "500",
            "--chunk-steps", "500", "--hidden", "16", "16", "--batch-size", "32", "--K", "4",
            "--algos", "sac", "rs_sac", "--out", out]
    study.main(args)
    d = json.load(open(os.path.join(out, "inventory.json")))
    assert {r["algo"] for r in d["runs"]} == {"sac", "rs_sac"} and d["missing"] == []
    assert all(np.isfinite(r["test_normalised"]) and r["test_normalised"] < 1.0 for r in d["runs"])
    assert json.load(open(os.path.join(out, "rs_sac", "seed0.json")))["config"]["beta"] == 0.01
    assert 0.5 < d["base_stock"]["test_normalised"] < 1.0
    o, dem, _ = d["orders"]["base_stock"]
    assert len(o) == len(dem) == 100 and min(o) >= 0.0 and max(o) <= 4.0
    assert max(dem) > 10, "the orders figure shows the held-out window with the largest spike"
    assert d["base_stock"]["response"]["lift"] > 0.5, "base-stock orders up after a spike sold its stock"
    assert all(np.isfinite(r["spike_lift"]) and r["order_to_demand"] > 0 for r in d["runs"])
    assert d["algos"]["sac"]["spike_lift_per_seed"] == [r["spike_lift"] for r in d["runs"] if r["algo"] == "sac"]
    for f in ("inventory.csv", "normalised_returns.png", "spike_lift.png", "orders.png", "sac/seed0.json",
              "sac/seed0_actor.npz"):
        assert os.path.exists(os.path.join(out, f)), f
    capsys.readouterr()
    study.main([a for a in args if a != "rs_sac"])      # a rerun of a subset: found, and the summary kept whole
    assert "sac seed 0: found" in capsys.readouterr().out
    d = json.load(open(os.path.join(out, "inventory.json")))
    assert {r["algo"] for r in d["runs"]} == {"sac", "rs_sac"} and set(d["algos"]) == {"sac", "rs_sac"}
    # a piece recorded under other task settings (here: another dead zone) is refused, not reused
    path = os.path.join(out, "sac", "seed0.json")
    rec = json.load(open(path))
    assert rec["env_settings"]["min_order"] == 0.25 and rec["env_settings"]["cap"] == "inf"
    rec["env_settings"]["min_order"] = 0.0
    json.dump(rec, open(path, "w"))
    with pytest.raises(SystemExit, match=r"seed0.json was made with other settings \(env_settings.min_order\)"):
        study.main(args)


def test_attack_curves_of_a_study_resume_and_aggregate(tmp_path, capsys, monkeypatch):
    import rsjax.study.attack_curves as attack_curves
    out = str(tmp_path / "study")
    study.main(["robustness", *TINY, "--seeds", "0", "1", "--algos", "sac", "--out", out])
    args = ["attack", "--out", out, "--algos", "sac", "--seeds", "0", "1", "--eps", "0", "0.5",
            "--search-candidates", "8", "--search-iterations", "2", "--search-seeds", "2", "--search-random", "4"]
    calls, real = [], attack_curves.attack

    def interrupted_on_the_second(*a, **k):          # a pass stopped during seed 1's attack
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)
    monkeypatch.setattr(attack_curves, "attack", interrupted_on_the_second)
    with pytest.raises(KeyboardInterrupt):
        study.main(args)
    first = json.load(open(os.path.join(out, "attack.json")))["rows"]   # written after seed 0, before the stop
    assert [(r["eps"], r["seeds"]) for r in first] == [(0.0, 1), (0.5, 1)]
    monkeypatch.setattr(attack_curves, "attack", real)
    capsys.readouterr()
    rows = study.main(args)
    lines = capsys.readouterr().out
    assert "[attack] sac seed 0" not in lines and "[attack] sac seed 1" in lines   # resumed at the piece
    assert [(r["eps"], r["seeds"]) for r in rows] == [(0.0, 2), (0.5, 2)]
    rec = json.load(open(os.path.join(out, "sac", "seed0_attack.json")))
    c0, c1 = rec["curve"]
    assert c0["worst"] == c0["nominal"] and c1["worst"] <= c1["nominal"]
    for f in ("attack.csv", "attack.json", "attack.png"):
        assert os.path.exists(os.path.join(out, f))
    assert study.main(args) == rows                     # every piece resumed from its attack file
    assert "[attack] sac seed" not in capsys.readouterr().out
    one = args[:args.index("--seeds")] + ["--seeds", "1"] + args[args.index("--seeds") + 3:]
    assert study.main(one) == rows                      # a pass over one seed still summarises both
    # a piece another process finishes while this one attacks is in this one's summary too
    seed1 = os.path.join(out, "sac", "seed1_attack.json")
    rec1 = open(seed1).read()
    os.remove(seed1)
    only0 = args[:args.index("--seeds")] + ["--seeds", "0"] + args[args.index("--seeds") + 3:] + ["--force"]

    def beside_another(*a, **k):
        open(seed1, "w").write(rec1)
        return real(*a, **k)
    monkeypatch.setattr(attack_curves, "attack", beside_another)
    assert [(r["eps"], r["seeds"]) for r in study.main(only0)] == [(0.0, 2), (0.5, 2)]


def test_a_piece_made_before_a_later_field_matches_only_its_default():
    from rsjax.config import make_config, to_dict
    from rsjax.study.common import differing_fields
    old = to_dict(make_config(env="point_acc", algo="sac"))
    del old["actor_critic"]                      # as a piece written before the field existed
    assert differing_fields(old, to_dict(make_config(env="point_acc", algo="sac"))) == []
    assert differing_fields(old, to_dict(make_config(env="point_acc", algo="sac", actor_critic="previous"))) \
        == ["actor_critic"]
    assert differing_fields(old, to_dict(make_config(env="point_acc", algo="sac", gamma=0.9))) == ["gamma"]


def test_a_piece_finished_by_another_process_meanwhile_is_not_trained(tmp_path):
    from rsjax.config import make_config, to_dict
    from rsjax.study.common import run_pieces
    cfg, trained, lines = make_config(env="point_acc", algo="sac"), [], []
    paths = [str(tmp_path / f"seed{s}.json") for s in (0, 1)]

    def make(s):                                  # piece 0's training also writes piece 1, as a second lane would
        trained.append(s)
        for p in paths[s:]:
            with open(p, "w") as f:
                json.dump({"config": to_dict(cfg), "tag": 1}, f)
    run_pieces([(f"seed {s}", paths[s], cfg, {"tag": 1}, lambda s=s: make(s)) for s in (0, 1)],
               force=False, title="t", log=lines.append)
    assert trained == [0] and any("finished meanwhile" in line for line in lines)


def test_two_processes_on_one_study_split_its_pieces(tmp_path):
    """A piece whose lock another process holds is skipped with a line; the rest are trained here
    (the budget study's queue: two copies of one command share its pieces)."""
    import subprocess
    import sys
    import time

    from rsjax.config import make_config
    from rsjax.study.common import run_pieces
    cfg, trained, lines = make_config(env="point_acc", algo="sac"), [], []
    paths = [str(tmp_path / f"seed{s}.json") for s in (0, 1)]
    lock = paths[0][:-len(".json")] + ".lock"
    holder = subprocess.Popen([sys.executable, "-c", "import time; from rsjax.lock import writer_lock\n"
                               f"with writer_lock({lock!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        import select
        assert select.select([holder.stdout], [], [], 60)[0], "the lock holder did not start"
        assert holder.stdout.readline().strip() == "held"
        t0 = time.time()
        run_pieces([(f"seed {s}", paths[s], cfg, {"tag": 1}, lambda s=s: trained.append(s)) for s in (0, 1)],
                   force=False, title="t", log=lines.append)
        assert time.time() - t0 < 30                       # skipped, not waited for
    finally:
        holder.kill()
        holder.wait()
    assert trained == [1]
    assert any("seed 0: skipped here" in line and f"pid {holder.pid} on" in line for line in lines), lines
