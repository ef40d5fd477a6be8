"""How the command-line tools end: a user error is one line on stderr saying what is wrong, and
exit status 2; a traceback only with ``--debug``.

A user error is a ``ValueError`` (bad arguments, bad files: the messages name the field and the
value), any ``OSError`` (a missing or unreadable file, an ``--out`` that is a file, a full or
read-only disk: the message names the path), Gymnasium's own errors, a missing optional extra
(:class:`MissingExtra`, naming the ``pip install`` that brings it), or a ``SystemExit`` carrying
a message.  Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

__all__ = ["USER_ERRORS", "MissingExtra", "run_cli"]


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


def _user_errors() -> tuple[type[BaseException], ...]:
    from gymnasium.error import Error as GymError

    # OSError as a whole: what the file system refuses is the user's to fix, never a bug of the tool
    return (ValueError, OSError, GymError, MissingExtra)


USER_ERRORS = _user_errors()


def run_cli(main: Callable[[list[str]], int | None], argv: Sequence[str] | None = None, *, prog: str) -> int:
    """``main(argv)``, with user errors turned into ``prog: error: <message>`` and exit status 2
    (unless ``--debug`` is among the arguments, which re-raises them with their traceback)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]  # every tool takes it, whether its parser lists it or not
    try:
        code = main(args)
    except SystemExit as exc:
        if isinstance(exc.code, str):  # a message for the user, not a status
            if debug:
                raise
            print(f"{prog}: error: {exc.code}", file=sys.stderr)
            return 2
        raise
    except USER_ERRORS as exc:
        if debug:
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{prog}: error: {message} (run with --debug for the traceback)", file=sys.stderr)
        return 2
    return 0 if code is None else int(code)
