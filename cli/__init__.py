"""The ``cameta-des`` command line (installed as ``cameta_des.cli``)."""

from __future__ import annotations

import os
import signal


def _stopped_early(signum: int, frame: object) -> None:
    os.write(2, b"cameta-des: stopped by a signal before it began; nothing was written\n")
    os._exit(128 + signum)


def entry() -> None:
    """The console script: a Ctrl-C while the command line's modules load ends it at once
    (Python would print the traceback of the import it interrupted); then :func:`main.main`."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _stopped_early)
        from .main import main

        signal.signal(signal.SIGINT, signal.default_int_handler)
    else:  # (ignored, as in a background job: stays ignored)
        from .main import main
    main()
