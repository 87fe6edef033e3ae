from rsjax.signals import catch_early

catch_early()                      # before JAX is imported: a signal during start-up is not lost
from rsjax.study.cli import main  # noqa: E402

main()
