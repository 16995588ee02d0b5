"""The ``railvib`` command line: a thin shell over functions a notebook user can call too."""
