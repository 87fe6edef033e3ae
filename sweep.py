"""Train a population in one vmapped jit (= ``rsjax sweep``):
``python sweep.py --env hopper_acc --beta 0 0.1 0.3 --c 0.1 0.5 --seeds 0 1 2``.

Flags with several values form a cartesian product with the seeds; the command is
``rsjax.commands.sweep``, the logic ``rsjax.sweep``.
"""
from rsjax.commands import sweep as main

if __name__ == "__main__":
    main()
