"""Train one agent: ``python train.py --env hopper_acc --algo rs_sac --out runs/x`` (= ``rsjax train``).

Every flag is documented by ``--help``; the command is ``rsjax.commands.train``, the logic ``rsjax.run``.
"""
from rsjax.commands import train as main

if __name__ == "__main__":
    main()
