"""``python -m jpseg`` runs the command-line tool."""

from jpseg.cli.main import main

main()
