"""The ``jpseg`` command line: one small module per subcommand, all thin over the library."""
