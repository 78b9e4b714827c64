"""``python -m syncscan ARGS...`` runs the ``syncscan`` command-line tool (see :func:`syncscan.cli.main`)."""

from .cli import main

if __name__ == "__main__":
    main()
