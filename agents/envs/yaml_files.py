"""The one YAML reader of the project: scenario files, hyperparameter files and sweep files.

``yaml.safe_load`` constructs nothing from tags, but it still expands aliases: a file of a few
hundred bytes nesting aliases (the "billion laughs") builds a structure of billions of nodes.
:func:`load_yaml` refuses every alias (and so every merge key ``<<: *x``) when the document is
composed, before anything is built, reads at most :data:`MAX_YAML_BYTES`, and reports any
problem as one ``ValueError`` naming the file and, where the parser knows it, the line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["MAX_YAML_BYTES", "load_yaml", "parse_yaml"]

#: The largest YAML file read (the project's own are a few kB).
MAX_YAML_BYTES = 1 << 20


class _NoAliasLoader(yaml.SafeLoader):
    """``SafeLoader`` whose composer refuses aliases: a node is built once or not at all."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None,
                None,
                f"alias *{event.anchor} is not allowed (aliases and merge keys are refused)",
                event.start_mark,
            )
        return super().compose_node(parent, index)


def parse_yaml(text: str, source: str) -> Any:
    """The YAML document ``text`` (from ``source``, for messages), aliases refused."""
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}, line {mark.line + 1}, column {mark.column + 1}" if mark is not None else source
        problem = " ".join(str(p) for p in (exc.context, exc.problem) if p)
        raise ValueError(f"{where}: invalid YAML: {problem}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{source}: invalid YAML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise ValueError(f"{source}: invalid YAML: nested too deeply") from None


def load_yaml(path: str | Path, what: str = "file") -> Any:
    """The YAML document in the file ``path`` (``what`` names it in messages: "scenario file",
    ...): a regular file of at most :data:`MAX_YAML_BYTES`, UTF-8, aliases refused; any
    problem a one-line ``ValueError`` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {str(path)!r} does not exist or is not a regular file")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"{what} {str(path)!r} cannot be read ({exc.strerror})") from None
    if len(data) > MAX_YAML_BYTES:
        raise ValueError(f"{what} {str(path)!r} is larger than the {MAX_YAML_BYTES} bytes allowed")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_yaml(text, str(path))
