"""The ``kasumi`` command line (see :mod:`.main`)."""
