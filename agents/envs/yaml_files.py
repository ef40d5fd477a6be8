"""The one YAML reader of the project: scenario files, hyperparameter files and sweep files.

``yaml.safe_load`` constructs nothing from tags, but it still expands aliases: a file of a few
hundred bytes nesting aliases (the "billion laughs") is a structure of billions of nodes to
whatever walks it. :func:`load_yaml` lets an alias repeat a node written out in full, never
inside an anchored node and at most :data:`MAX_YAML_ALIASES` times, so what a document expands
to is bounded by its size times that count; merge keys are refused. It checks this when the
document is composed, before anything is built, reads at most :data:`MAX_YAML_BYTES`, and
reports any problem as one ``ValueError`` naming the file and, where the parser knows it, the
line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["MAX_YAML_BYTES", "MAX_YAML_ALIASES", "load_yaml", "parse_yaml"]

#: The largest YAML file read (the project's own are a few kB).
MAX_YAML_BYTES = 1 << 20


#: The most aliases one document may use.
MAX_YAML_ALIASES = 100


class _BoundedAliasLoader(yaml.SafeLoader):
    """``SafeLoader`` whose composer bounds what aliases can expand to: an alias may repeat a node
    written out in full (a list of scenarios named once, ``&lab`` ... ``*lab``), but never inside
    an anchored node (so no alias repeats another: the billion laughs' nesting), at most
    :data:`MAX_YAML_ALIASES` times; and no merge key (``<<: *x``)."""

    def compose_document(self) -> Any:
        self._open_anchors = 0
        self._aliases = 0
        return super().compose_document()

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            self._aliases += 1
            if self._open_anchors:
                problem = f"alias *{event.anchor} is not allowed inside an anchored node (nested aliases)"
            elif self._aliases > MAX_YAML_ALIASES:
                problem = f"alias *{event.anchor} is not allowed: more than {MAX_YAML_ALIASES} aliases"
            else:
                return super().compose_node(parent, index)
            raise yaml.composer.ComposerError(None, None, problem, event.start_mark)
        anchored = getattr(self.peek_event(), "anchor", None) is not None
        self._open_anchors += anchored
        try:
            return super().compose_node(parent, index)
        finally:
            self._open_anchors -= anchored

    def flatten_mapping(self, node: Any) -> None:
        for key, _ in node.value:
            if key.tag == "tag:yaml.org,2002:merge":
                raise yaml.constructor.ConstructorError(None, None, "merge keys (<<) are not allowed", key.start_mark)
        super().flatten_mapping(node)


def parse_yaml(text: str, source: str) -> Any:
    """The YAML document ``text`` (from ``source``, for messages), aliases bounded."""
    try:
        return yaml.load(text, Loader=_BoundedAliasLoader)  # a SafeLoader subclass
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
    ...): a regular file of at most :data:`MAX_YAML_BYTES`, UTF-8, aliases bounded; any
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
