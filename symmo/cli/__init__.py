"""The ``symmo`` command line: :mod:`symmo.cli.main` and one module per larger command."""
