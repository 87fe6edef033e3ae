from rsjax.study.cli import main

main()
