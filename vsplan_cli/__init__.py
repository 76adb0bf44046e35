"""The ``vsplan`` command line, on top of the library (:mod:`vsplan`) and the simulator (:mod:`sim`)."""
