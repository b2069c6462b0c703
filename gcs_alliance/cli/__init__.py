"""The command line: one module per command, each only parsing arguments and calling the
layers below (:mod:`gcs_alliance.cli.main` dispatches)."""
