"""`python -m mdarqn_cli` runs the CLI."""

from mdarqn_cli.cli.main import main

main()
