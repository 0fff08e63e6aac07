"""`kanoa recover SRC [DST]`: a truncated recording rewritten with every complete chunk."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from runner.record import RecordError, recover, recovered_path, unique_path


def recover_command(src: str, dst: str | None = None, *, print_line: Any = print) -> int:
    """`kanoa recover SRC [DST]`: one line of report; exit 0, or 2 for a bad file or an existing
    DST. Without DST: NAME.recovered.mcap next to SRC (NAME-2.recovered.mcap, ... if taken)."""
    source = Path(src)
    try:
        report = recover(source, Path(dst) if dst else unique_path(recovered_path(source)))
    except RecordError as e:
        print_line(f"error: {e}")
        return 2
    except OSError as e:  # what recover does not foresee (a disk full) is still one line
        print_line(f"error: {e.filename or dst or src}: {e.strerror or e}")
        return 2
    print_line(str(report))
    return 0
