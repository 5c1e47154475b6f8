"""The commands as a library: one typed function per command (config + options in, a result
object with ``.write(run_dir)`` out). Nothing here imports typer or rich; the CLI parses,
calls these and prints, and :mod:`tiltcli.api` re-exports them."""
