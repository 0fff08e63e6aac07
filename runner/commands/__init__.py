"""The `kanoa` subcommands that read a problem or a sweep file and print or write their
results: check, evaluate, solve and sweep, with the problem and orders files they read. Only
the command line (runner/cli.py) imports them; they use the batch runner, never the reverse."""
