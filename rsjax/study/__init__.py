"""The studies as single commands (and functions with keyword arguments) (docs/method.md, Experiments, items 2-5).

    python -m rsjax.study robustness --env hopper_acc --seeds 0 1 2 --steps N --out DIR
    python -m rsjax.study inventory --algos sac rs_sac sc_sac --seeds 0 1 2 --steps N --out DIR
    python -m rsjax.study ablation-c --env halfcheetah_acc --c 0.01 0.05 0.1 0.5 1.0 1.2 \
        --seeds 0 1 --steps N --out DIR

robustness: every (algorithm, seed) is one *piece*: a training run
(``rsjax.run``, resumable from its checkpoints in ``--work``), then the
deterministic policies after each of the last ``--eval-policies`` chunks (one
chunk = one of the paper's "evaluation epochs") evaluated on the task's
(mu, sigma) grid with ``--episodes`` episodes per cell and policy, in one jit.
A seed's score at a cell is the mean over its kept policies and episodes. A
finished piece writes two small files meant to be committed:

    ALGO/seed{S}.json        per-cell scores, per-policy grids, training curves,
                             config, wall times, commit
    ALGO/seed{S}_actor.npz   the final actor parameters (for later evaluation)

A piece whose JSON exists is not redone (``--force`` redoes it; one made with
other settings is refused), so an interrupted study loses at most the piece it
was on. Pieces run seed-major (every algorithm of seed 0 first). After each
piece the aggregates are rewritten from the pieces present:

    summary.json           grid averages, which pieces are done and which missing
    summary.md             the same as one Markdown table (rsjax.study.report)
    grid_average.csv/.png  grid average per algorithm, error bars = std over seeds
    heatmap_ALGO.png       mean over seeds
    return_vs_sigma.png    for a few fixed mu, mean +- std over seeds
    training_curves.png    nominal training return per algorithm

inventory: SAC, RS-SAC (beta 0.01) and SC-SAC, one piece per (algorithm,
seed) in the same way (``ALGO/seed{S}.json`` + ``_actor.npz``): trained on the
50 training items, the final policy scored on the 5 held-out items' fixed
windows; the summary sets them against the base-stock policy tuned on the
training items (``rsjax.inventory_eval``): inventory.csv/.json,
normalised_returns.png and orders.png (each algorithm's orders along the
held-out window with the largest demand spike).

ablation-c: RS-SAC with the given noise clips ``--c`` (default the paper's
0.01 0.05 0.1 0.5 1.0 1.2), one robustness piece per (c, seed)
(``c{C}/seed{S}.json``), each scored by its grid average; writes
ablation_c.csv/.json/.png.

The pieces of one process reuse one compile per algorithm: the tunable config
fields (c, beta, ...) are arguments of the compiled programs
(``rsjax.run.programs``). A population trained as one vmapped computation is
``rsjax.sweep``.
"""

from rsjax.study.ablation import ABLATION_C, ablation_c
from rsjax.study.cli import main
from rsjax.study.inventory import INVENTORY_ALGOS, inventory
from rsjax.study.robustness import ROBUSTNESS_ALGOS, robustness, robustness_piece, summarise_robustness

__all__ = ["ABLATION_C", "INVENTORY_ALGOS", "ROBUSTNESS_ALGOS", "ablation_c", "inventory", "main", "robustness",
           "robustness_piece", "summarise_robustness"]
