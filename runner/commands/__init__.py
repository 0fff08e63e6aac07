"""Every `kanoa` subcommand, one module each: check, evaluate, solve, bound, replan, sweep,
report, replay and recover. Only the command line (runner/cli.py) imports them; they use the
batch runner and the file readers (runner/files/), never the reverse."""
