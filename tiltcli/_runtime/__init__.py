"""Start-up machinery, in one room: how the hot path is compiled and loaded, nothing of
the physics.

- :mod:`~tiltcli._runtime.jit`: numba deferred until first use (``hot``, ``njit``,
  ``prange``), the ahead-of-time extension loaded and called before numba is imported;
- :mod:`~tiltcli._runtime.cache`: where compiled code (and the trim cache) is kept, one
  directory per source version, chosen on first use;
- :mod:`~tiltcli._runtime.exports`: the export table (what the extension holds, as data);
- :mod:`~tiltcli._runtime.aot_build`: builds the extension from that table.

Every layer may import this room; it imports no layer statically (the builder imports the
compiled functions by the names the table gives). Importing tiltcli runs none of it: no
environment variable is set and nothing is deleted until something is compiled or loaded.
Module-level mutable state (memos, the loaded extension) is allowed here and nowhere else
(``tests/test_layers.py``).
"""
