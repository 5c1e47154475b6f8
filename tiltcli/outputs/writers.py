"""Compatibility name: :func:`tiltcli.outputs.formats.dumps_json` (the run-directory writer
is :class:`tiltcli.outputs.rundir.RunDir`, the file formats :mod:`tiltcli.outputs.formats`)."""

from tiltcli.outputs.formats import dumps_json as dumps_json
