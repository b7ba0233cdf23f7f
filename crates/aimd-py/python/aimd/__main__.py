"""The aimd-cli command line, shipped in the Python package.

``python -m aimd ...`` and the console script ``aimd ...`` (installed by ``pip``) run the same
Rust code as the ``aimd-cli`` executable: ``run``, ``optimum``, ``validate`` and ``init``, and
the live protocol's ``keygen``, ``serve`` and ``agents`` over UDP (``--transport mqtt`` needs
``aimd-cli`` built with ``--features mqtt``), with the same messages and exit statuses (0
success, 1 a failed run, 2 bad input, 130 Ctrl-C and 143 SIGTERM, which still write the
partial results). ``aimd --help`` describes the scenario format.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from ._aimd import _cli_main


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Runs the command line on ``argv`` (default ``sys.argv[1:]``) and returns its exit status.

    ``prog`` is the program name shown in usage and help (default: the script's file name).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    name = prog if prog is not None else os.path.basename(sys.argv[0]) or "aimd"
    # Rust writes to the same file descriptors: what Python buffered must come first.
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        return _cli_main([name, *args])
    except KeyboardInterrupt:
        # The Rust handler saw the same SIGINT and has already written the partial results;
        # Python's own handler still raises once the call returns. The status is the CLI's.
        return 130


if __name__ == "__main__":
    sys.exit(main(prog="python -m aimd"))
