"""`python -m orchestrator` is the `telecosim` command."""

from .cli import main

main()
