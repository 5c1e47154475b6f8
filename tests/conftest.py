"""Suite-wide settings: hypothesis without its per-example deadline (a property test's
first example may pay for loading or compiling a numba function: 0.4 s was measured on a
loaded machine, a flaky failure at the default 200 ms). Tests keep their own
``max_examples``."""

from hypothesis import settings

settings.register_profile("tiltcli", deadline=None)
settings.load_profile("tiltcli")
