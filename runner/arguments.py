"""Command-line arguments shared by the `kanoa` command and the tools beside it (nightly): a
usage error is one line and exit code 2."""

from __future__ import annotations

import argparse
import sys

EXIT_BAD_INPUT = 2


class OneLineArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)
