from polysq_cli.cli import main

main()
