"""The ``ballbot`` command line: the dispatcher (:mod:`ballbot.cli`) and one module per subcommand."""
