"""The task tree as a Graphviz graph, and its rendering to inline SVG.

Containers come as plain dicts (the TaskStructure message's fields), so this module
needs no ROS. The page finds states in the SVG by their full path: a leaf's DOT node
name and its ``id`` are the path, and Graphviz writes the name into the node's
``<title>``. Clusters get ``id="cluster_<path>"``, container outcomes
``id="<container path>:<outcome>"``.

Hidden outcomes. ``structure_dot(..., hide=outcomes)`` leaves out the edges by those
outcomes to their container's outcome (every state's ``preempted``, say): they say
nothing about the task's flow, and in a task of many states they are most of the
lines. The container's outcome node itself stays.

Collapsed containers. ``structure_dot(..., collapse=kinds)`` draws every container of
one of those kinds as a single node (``id`` its path, its kind under its name), with
its outcomes on the edges that leave it: an introspective skill (the motion, its
monitor and their outcomes) is one box, as in the book's task graphs. Its states are
still in the structure; the page marks the node when one of them is active.

DOT quoting. Node names are quoted strings, in which Graphviz only unescapes ``\\"``
(``\\\\`` stays two characters), so a path with a backslash gets a doubled one in its
``<title>``; its ``id`` (an escString, where ``\\\\`` is one backslash) stays exact,
which is why the page matches on both. Labels and ids also have ``&`` written as
``&amp;``: Graphviz copies entity-like text (``&lt;``) into the SVG verbatim, so a raw
``&`` would let a label turn into a different character.
"""
from __future__ import annotations

import logging
import subprocess
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass

from smach_introspection.core.introspection import ContainerInfo

log = logging.getLogger(__name__)

#: The Graphviz program run by :func:`render_svg` (a name on PATH or a full path).
DOT_COMMAND = "dot"

_GRAPH_ATTRS = ('rankdir=LR, compound=true, newrank=true, nodesep=0.25, ranksep=0.4, '
                'fontname="Helvetica", fontsize=12, labelloc=t')
_NODE_ATTRS = ('shape=box, style="rounded,filled", fillcolor=white, fontname="Helvetica", '
               'fontsize=11, height=0.35, margin="0.12,0.05"')
_EDGE_ATTRS = 'fontname="Helvetica", fontsize=9, arrowsize=0.7, color="#555555"'
_OUTCOME_ATTRS = ('shape=ellipse, style=dashed, fillcolor=none, fontsize=9, height=0.25, '
                  'width=0.3, margin="0.04,0.02", color="#777777"')
_CLUSTER_ATTRS = 'style="rounded", color="#8a8a8a", fontsize=11'


class ViewerError(RuntimeError):
    """The viewer cannot do what was asked (e.g. Graphviz is missing or failed)."""


@dataclass(frozen=True)
class ContainerSpec(ContainerInfo):
    """One container of the tree as a ContainerStructure message carries it (full
    paths), validated."""

    @classmethod
    def from_mapping(cls, data: Mapping) -> ContainerSpec:
        """Checks types here, so that a bad message fails with a message, not deep in DOT."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a container must be a mapping, got {type(data).__name__}")
        path = _text(data.get("path"), "path")
        edges = []
        for edge in data.get("edges") or ():
            if isinstance(edge, (str, bytes)) or not isinstance(edge, Sequence) or len(edge) != 3:
                raise ValueError(f"container {path!r}: an edge must be [from, outcome, to], got {edge!r}")
            edges.append(tuple(_text(part, f"{path} edge") for part in edge))
        return cls(path=path, kind=_text(data.get("kind", ""), f"{path} kind"),
                   children=_texts(data.get("children"), f"{path} children"),
                   initial_states=_texts(data.get("initial_states"), f"{path} initial_states"),
                   outcomes=_texts(data.get("outcomes"), f"{path} outcomes"),
                   edges=tuple(edges))

    def child_path(self, label: str) -> str:
        return f"{self.path}/{label}"

    def as_dict(self) -> dict:
        """JSON-able copy, in the input's shape."""
        return {"path": self.path, "kind": self.kind, "children": list(self.children),
                "initial_states": list(self.initial_states), "outcomes": list(self.outcomes),
                "edges": [list(edge) for edge in self.edges]}


def _text(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{what} must be a string, got {value!r}")
    return value


def _texts(values: object, what: str) -> tuple[str, ...]:
    if values is None:
        return ()
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValueError(f"{what} must be a list of strings, got {values!r}")
    return tuple(_text(value, what) for value in values)


def parse_structure(containers: Sequence[Mapping]) -> dict[str, ContainerSpec]:
    """Containers by path, in input order; a repeated path is an error (which to draw?)."""
    specs: dict[str, ContainerSpec] = {}
    for data in containers:
        spec = ContainerSpec.from_mapping(data)
        if spec.path in specs:
            raise ValueError(f"container {spec.path!r} appears twice")
        specs[spec.path] = spec
    return specs


def leaf_paths(containers: Sequence[Mapping] | Mapping[str, ContainerSpec]) -> list[str]:
    """Full paths of the leaf states (children that are not containers themselves)."""
    specs = containers if isinstance(containers, Mapping) else parse_structure(containers)
    return [spec.child_path(label) for spec in specs.values() for label in spec.children
            if spec.child_path(label) not in specs]


# -- DOT -----------------------------------------------------------------------------
def quote_id(text: str) -> str:
    """A DOT quoted string that no content can end early (NUL would cut a C string)."""
    text = text.replace("\0", "\ufffd")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def quote_text(text: str) -> str:
    """A DOT escString (label, id) that shows exactly ``text`` in the SVG."""
    return quote_id(text.replace("&", "&amp;"))


def _outcome_id(container_path: str, outcome: str) -> str:
    return f"{container_path}:{outcome}"


def _empty_id(container_path: str) -> str:
    return f"{container_path}:(empty)"


class _DotWriter:
    """Emits one task tree; the containers' specs are needed to tell clusters from leaves."""

    def __init__(self, specs: Mapping[str, ContainerSpec], collapse: Collection[str] = (),
                 hide: Collection[str] = ()) -> None:
        self.specs = specs
        self.collapse = frozenset(collapse)
        self.hide = frozenset(hide)
        self.lines: list[str] = []

    def is_cluster(self, path: str) -> bool:
        """A container drawn with its states (not one collapsed into a node)."""
        spec = self.specs.get(path)
        return spec is not None and spec.kind not in self.collapse

    def emit(self, indent: str, text: str) -> None:
        self.lines.append(indent + text)

    def entry(self, path: str) -> str:
        """The node an edge into ``path`` ends at: a leaf, or a container's initial leaf."""
        if not self.is_cluster(path):
            return path
        spec = self.specs[path]
        if not spec.children:
            return _empty_id(path)
        initial = [label for label in spec.initial_states if label in spec.children]
        return self.entry(spec.child_path(initial[0] if initial else spec.children[0]))

    def outcomes(self, spec: ContainerSpec, used_by_parent: Iterable[str]) -> list[str]:
        """Declared outcomes plus any that an edge uses, so that every edge has its node."""
        found = dict.fromkeys(spec.outcomes)
        found.update(dict.fromkeys(dst for _, _, dst in spec.edges if dst not in spec.children))
        found.update(dict.fromkeys(used_by_parent))
        return list(found)

    def body(self, spec: ContainerSpec, indent: str, outcomes: Sequence[str]) -> None:
        for label in spec.children:
            path = spec.child_path(label)
            if self.is_cluster(path):
                self.cluster(self.specs[path], label, spec, indent)
            elif path in self.specs:    # collapsed: one node, its kind under its name
                text = f"{label}\n({self.specs[path].kind})"
                self.emit(indent, f"{quote_id(path)} [id={quote_text(path)}, label={quote_text(text)}, "
                                  f"tooltip={quote_text(path)}];")
            else:
                self.emit(indent, f"{quote_id(path)} [id={quote_text(path)}, label={quote_text(label)}, "
                                  f"tooltip={quote_text(path)}];")
        if not spec.children:
            self.emit(indent, f"{quote_id(_empty_id(spec.path))} [id={quote_text(_empty_id(spec.path))}, "
                              'label="(empty)", shape=plaintext, style=""];')
        for outcome in outcomes:
            node = _outcome_id(spec.path, outcome)
            self.emit(indent, f"{quote_id(node)} [id={quote_text(node)}, label={quote_text(outcome)}, "
                              f"{_OUTCOME_ATTRS}];")
        for src, outcome, dst in spec.edges:
            self.edge(spec, src, outcome, dst, indent)

    def cluster(self, spec: ContainerSpec, label: str, parent: ContainerSpec, indent: str) -> None:
        name = "cluster_" + spec.path
        self.emit(indent, f"subgraph {quote_id(name)} {{")
        self.emit(indent, f"  graph [id={quote_text(name)}, label={quote_text(f'{label} ({spec.kind})')}, "
                          f"{_CLUSTER_ATTRS}];")
        used = [outcome for src, outcome, _ in parent.edges if src == label]
        self.body(spec, indent + "  ", self.outcomes(spec, used))
        self.emit(indent, "}")

    def edge(self, spec: ContainerSpec, src: str, outcome: str, dst: str, indent: str) -> None:
        """A container child leaves by its outcome node; entering one ends at its border."""
        if src not in spec.children:
            return  # an edge from nowhere: nothing to draw it from
        if outcome in self.hide and dst not in spec.children:
            return
        src_path = spec.child_path(src)
        tail = _outcome_id(src_path, outcome) if self.is_cluster(src_path) else src_path
        attrs = f"label={quote_text(outcome)}"
        if dst in spec.children:
            dst_path = spec.child_path(dst)
            head = self.entry(dst_path)
            if self.is_cluster(dst_path) and dst != src:  # lhead is invalid from inside the cluster
                attrs += f", lhead={quote_id('cluster_' + dst_path)}"
        else:
            head = _outcome_id(spec.path, dst)
        self.emit(indent, f"{quote_id(tail)} -> {quote_id(head)} [{attrs}];")


def structure_dot(containers: Sequence[Mapping], root: str, collapse: Collection[str] = (),
                  hide: Collection[str] = ()) -> str:
    """Graphviz DOT of the tree under container ``root`` (its path, e.g. "/KITTING"),
    with the containers whose kind is in ``collapse`` drawn as one node each and no
    edges by an outcome in ``hide`` to a container's outcome.

    Raises ValueError if the containers are malformed or ``root`` is not among them.
    """
    specs = parse_structure(containers)
    if root not in specs:
        raise ValueError(f"root {root!r} is not among the containers {list(specs)}")
    top = specs[root]
    label = top.path.rsplit("/", 1)[-1] or top.path
    writer = _DotWriter(specs, collapse, hide)
    writer.emit("", f"digraph {quote_id(root)} {{")
    writer.emit("  ", f"graph [{_GRAPH_ATTRS}, label={quote_text(f'{label} ({top.kind})')}];")
    writer.emit("  ", f"node [{_NODE_ATTRS}];")
    writer.emit("  ", f"edge [{_EDGE_ATTRS}];")
    outcomes = writer.outcomes(top, ())
    writer.body(top, "  ", outcomes)
    if outcomes:  # the task's own outcomes at the far end
        names = " ".join(quote_id(_outcome_id(top.path, o)) for o in outcomes)
        writer.emit("  ", f"{{ rank=sink; {names} }}")
    writer.emit("", "}")
    return "\n".join(writer.lines) + "\n"


# -- SVG -----------------------------------------------------------------------------
def render_svg(dot: str, timeout: float = 10.0) -> str:
    """``dot -Tsvg`` of ``dot``, without the XML prolog and DOCTYPE (for inlining in HTML).

    Raises ViewerError if Graphviz is missing, times out or fails.
    """
    try:
        done = subprocess.run([DOT_COMMAND, "-Tsvg"], input=dot.encode("utf-8", "replace"),
                              capture_output=True, timeout=timeout, check=False)
    except FileNotFoundError:
        raise ViewerError(f"Graphviz is not installed: no {DOT_COMMAND!r} program "
                          "(apt-get install graphviz)") from None
    except subprocess.TimeoutExpired:
        raise ViewerError(f"Graphviz {DOT_COMMAND!r} took more than {timeout:g} s") from None
    except OSError as error:
        raise ViewerError(f"cannot run Graphviz {DOT_COMMAND!r}: {error}") from None
    errors = done.stderr.decode("utf-8", "replace").strip()
    if done.returncode != 0:
        raise ViewerError(f"Graphviz {DOT_COMMAND!r} failed (exit {done.returncode}): "
                          f"{errors[-500:] or 'no message'}")
    if errors:
        log.debug("Graphviz warnings: %s", errors)
    return _inline_svg(done.stdout.decode("utf-8", "replace"))


def _inline_svg(document: str) -> str:
    """The ``<svg>`` element of an SVG document: drops the prolog, DOCTYPE and comments before it."""
    start = document.find("<svg")
    if start < 0:
        raise ViewerError("Graphviz produced no <svg> element")
    return document[start:]
