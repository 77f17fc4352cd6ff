"""The live viewer's ROS-free core: DOT of a task tree, SVG rendering, the bounded
state store and the HTTP server (on a free loopback port)."""
from __future__ import annotations

import html
import json
import math
import re
import shutil
import threading
import urllib.error
import urllib.request

import pytest

from smach_introspection.viewer import ViewerError, ViewerServer, ViewerState, render_svg, structure_dot
from smach_introspection.viewer import graph as viewer_graph

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz dot is not installed")


def kitting(extra: tuple[str, ...] = ()) -> list[dict]:
    """/KITTING: PICK, then a PLACE concurrence (MOVE, WATCH); ``extra`` leaves are recoveries."""
    children = ["PICK", "PLACE", *extra]
    edges = [["PICK", "succeeded", "PLACE"], ["PICK", "failed", "failed"], ["PLACE", "done", "succeeded"]]
    edges += [[label, "done", "PICK"] for label in extra]
    return [
        {"path": "/KITTING", "kind": "StateMachine", "children": children, "initial_states": ["PICK"],
         "outcomes": ["succeeded", "failed"], "edges": edges},
        {"path": "/KITTING/PLACE", "kind": "Concurrence", "children": ["MOVE", "WATCH"],
         "initial_states": ["MOVE", "WATCH"], "outcomes": ["done"], "edges": [["MOVE", "arrived", "done"]]},
    ]


def svg_titles(svg: str) -> set[str]:
    return {html.unescape(t) for t in re.findall(r"<title>([^<]*)</title>", svg)}


def svg_ids(svg: str) -> set[str]:
    return {html.unescape(i) for i in re.findall(r'<g id="([^"]*)" class="node"', svg)}


# -- DOT and SVG -----------------------------------------------------------------------
def test_nested_structure_gives_clusters_and_full_path_nodes():
    dot = structure_dot(kitting(), "/KITTING")
    assert dot.startswith('digraph "/KITTING" {')
    assert "compound=true" in dot and "rankdir=LR" in dot
    assert 'subgraph "cluster_/KITTING/PLACE" {' in dot
    assert 'label="PLACE (Concurrence)"' in dot
    for path, label in [("/KITTING/PICK", "PICK"), ("/KITTING/PLACE/MOVE", "MOVE"), ("/KITTING/PLACE/WATCH", "WATCH")]:
        assert f'"{path}" [id="{path}", label="{label}"' in dot
    assert '"/KITTING/PLACE" [' not in dot  # a container is a cluster, not a node
    # Into the concurrence: its first initial state, clipped at the cluster's border.
    assert '"/KITTING/PICK" -> "/KITTING/PLACE/MOVE" [label="succeeded", lhead="cluster_/KITTING/PLACE"]' in dot
    # Out of it: from its outcome node; container outcomes are dashed ellipses.
    assert '"/KITTING/PLACE:done" -> "/KITTING:succeeded" [label="done"]' in dot
    assert re.search(r'"/KITTING:failed" \[id="/KITTING:failed", label="failed", shape=ellipse, style=dashed', dot)


def test_a_collapsed_container_is_one_node_left_by_its_outcomes():
    dot = structure_dot(kitting(), "/KITTING", collapse=["Concurrence"])
    assert "cluster_/KITTING/PLACE" not in dot
    assert '"/KITTING/PLACE" [id="/KITTING/PLACE", label="PLACE\n(Concurrence)"' in dot
    assert "/KITTING/PLACE/MOVE" not in dot and "/KITTING/PLACE:done" not in dot
    assert '"/KITTING/PICK" -> "/KITTING/PLACE" [label="succeeded"];' in dot      # no lhead
    assert '"/KITTING/PLACE" -> "/KITTING:succeeded" [label="done"];' in dot
    assert structure_dot(kitting(), "/KITTING", collapse=["Other"]) == structure_dot(kitting(), "/KITTING")


def test_hidden_outcomes_leave_out_their_edges_to_a_container_outcome_only():
    structure = kitting()
    structure[0]["edges"].append(["PICK", "preempted", "preempted"])
    structure[0]["edges"].append(["PLACE", "preempted", "PICK"])       # to a state: kept
    dot = structure_dot(structure, "/KITTING", hide=["preempted"])
    assert '"/KITTING/PICK" -> "/KITTING:preempted"' not in dot
    assert '"/KITTING/PLACE:preempted" -> "/KITTING/PICK" [label="preempted"];' in dot
    assert '"/KITTING:preempted" [id=' in dot                 # the outcome node stays
    assert '"/KITTING/PICK" -> "/KITTING:preempted"' in structure_dot(structure, "/KITTING")
    with pytest.raises(ValueError, match="hide"):
        ViewerState(hide="preempted")


@needs_dot
def test_a_collapsed_container_renders_with_its_path_as_id_and_its_kind_below_its_name():
    state = ViewerState(collapse={"Concurrence"})
    state.set_structure(kitting(), "/KITTING")
    state.set_structure(kitting(("RECOVER_1",)), "/KITTING")
    svg = render_svg(state.dot()[1])
    assert {"/KITTING/PICK", "/KITTING/PLACE", "/KITTING/RECOVER_1"} <= svg_ids(svg)
    texts = re.findall(r"<text[^>]*>([^<]*)</text>", svg)
    assert "PLACE" in texts and "(Concurrence)" in texts
    # the structure keeps every state: the page marks the node for the states under it
    assert state.snapshot()["learned"] == ["/KITTING/RECOVER_1"]
    with pytest.raises(ValueError, match="collapse"):
        ViewerState(collapse="Concurrence")


def test_structure_dot_rejects_an_unknown_root_and_malformed_containers():
    with pytest.raises(ValueError, match="root '/OTHER'"):
        structure_dot(kitting(), "/OTHER")
    with pytest.raises(ValueError, match="edge must be"):
        structure_dot([{"path": "/A", "children": ["X"], "edges": [["X", "done"]]}], "/A")
    with pytest.raises(ValueError, match="appears twice"):
        structure_dot(kitting() + kitting()[:1], "/KITTING")


@needs_dot
def test_render_svg_has_a_title_and_id_per_leaf_path_and_no_prolog():
    svg = render_svg(structure_dot(kitting(("RECOVER_1",)), "/KITTING"))
    assert svg.startswith("<svg") and "<?xml" not in svg and "<!DOCTYPE" not in svg
    leaves = {"/KITTING/PICK", "/KITTING/PLACE/MOVE", "/KITTING/PLACE/WATCH", "/KITTING/RECOVER_1"}
    assert leaves <= svg_titles(svg)
    assert leaves <= svg_ids(svg)
    assert "cluster_/KITTING/PLACE" in svg_titles(svg)


@needs_dot
@pytest.mark.parametrize("label", ['say "hi"', "back\\slash", "trailing\\", 'q\\"', "a & b <x> -->", "a&amp;b",
                                   "a\nb"])
def test_labels_with_quotes_backslashes_and_markup_do_not_break_dot(label):
    structure = [{"path": "/T", "kind": "StateMachine", "children": [label, "B"], "initial_states": [label],
                  "outcomes": ["ok"], "edges": [[label, "next", "B"], ["B", 'out"\\', "ok"]]}]
    svg = render_svg(structure_dot(structure, "/T"))
    assert "/T/" + label in svg_ids(svg)  # the id the page matches on is exact
    # Graphviz keeps a node name's "\\" doubled in <title>, and entity-like text verbatim.
    if "\\" not in label and "&amp;" not in label:
        assert "/T/" + label in svg_titles(svg)
    assert label.replace("\n", "") in html.unescape(re.sub(r"<[^>]+>", "", svg)).replace("\n", "")


def test_render_svg_raises_viewer_error_when_dot_is_missing(monkeypatch):
    monkeypatch.setattr(viewer_graph, "DOT_COMMAND", "/nonexistent/dot")
    with pytest.raises(ViewerError, match="not installed"):
        render_svg("digraph { a }")
    assert issubclass(ViewerError, RuntimeError)


@needs_dot
def test_render_svg_raises_viewer_error_on_invalid_dot():
    with pytest.raises(ViewerError, match="failed"):
        render_svg("digraph { this is not -> -> dot")


def test_render_svg_raises_viewer_error_on_timeout(monkeypatch, tmp_path):
    slow = tmp_path / "slow_dot"
    slow.write_text("#!/bin/sh\nexec sleep 5\n")
    slow.chmod(0o755)
    monkeypatch.setattr(viewer_graph, "DOT_COMMAND", str(slow))
    with pytest.raises(ViewerError, match="took more than"):
        render_svg("digraph { a }", timeout=0.2)


# -- ViewerState -----------------------------------------------------------------------
def test_history_is_bounded_and_keeps_the_newest_points():
    state = ViewerState(history=100)
    for i in range(10_000):
        state.add_loglik(float(i), -float(i))
        state.add_threshold(float(i), -5.0)
    snap = state.snapshot()
    assert snap["loglik"]["t"] == [float(i) for i in range(9_900, 10_000)]
    assert snap["loglik"]["value"][-1] == -9_999.0
    assert len(snap["threshold"]["t"]) == 100


def test_non_finite_values_are_skipped_and_counted():
    state = ViewerState()
    state.add_loglik(1.0, math.nan)
    state.add_loglik(2.0, -math.inf)
    state.add_threshold(math.nan, 1.0)
    state.add_loglik(3.0, -4.5)
    snap = state.snapshot()
    assert snap["skipped"] == 3
    assert snap["loglik"] == {"t": [3.0], "value": [-4.5]}
    assert snap["threshold"] == {"t": [], "value": []}


def anomaly(stamp: float, label: str = "", probability: float = 0.0, **extra) -> dict:
    event = {"stamp": stamp, "skill": "pick", "task_path": "/KITTING/PICK", "detector": "loglik_threshold",
             "score": -120.0, "threshold": -80.0, "label": label, "probability": probability}
    return {**event, **extra}


def test_a_diagnosed_republication_updates_the_event_instead_of_adding_one():
    state = ViewerState()
    state.add_anomaly(anomaly(10.0))
    state.add_anomaly(anomaly(12.0))
    state.add_anomaly(anomaly(10.0, "collision", 0.91))
    state.add_anomaly(anomaly(10.0))  # a late undiagnosed copy does not take the diagnosis back
    snap = state.snapshot()
    assert snap["anomaly_count"] == 2
    assert [e["stamp"] for e in snap["events"]] == [12.0, 10.0]  # newest first
    assert snap["events"][1]["label"] == "collision" and snap["events"][1]["probability"] == 0.91
    assert snap["events"][0]["label"] == ""
    state.add_anomaly(anomaly(10.0, skill="place"))  # another skill: another event
    assert state.snapshot()["anomaly_count"] == 3


def test_events_are_bounded_and_the_count_is_total():
    state = ViewerState(max_events=5)
    for i in range(20):
        state.add_anomaly(anomaly(float(i), score=math.nan))
    snap = state.snapshot()
    assert snap["anomaly_count"] == 20
    assert [e["stamp"] for e in snap["events"]] == [19.0, 18.0, 17.0, 16.0, 15.0]
    assert snap["events"][0]["score"] is None  # NaN cannot go into JSON


def test_learned_paths_are_the_leaves_new_since_the_first_structure():
    state = ViewerState()
    assert state.dot() == (0, "")
    state.set_structure(kitting(), "/KITTING")
    assert state.snapshot()["learned"] == []
    state.set_structure(kitting(("RECOVER_1",)), "/KITTING")
    version, dot = state.dot()
    assert version == 2 and '"/KITTING/RECOVER_1"' in dot
    snap = state.snapshot()
    assert snap["learned"] == ["/KITTING/RECOVER_1"] and snap["root"] == "/KITTING"
    with pytest.raises(ValueError):
        state.set_structure(kitting(), "/NOPE")
    assert state.dot()[0] == 2  # a bad structure changes nothing


def test_status_tracks_active_since_and_transitions():
    state = ViewerState()
    state.set_status(["/KITTING/PICK"], 1.0, "start")
    state.set_status(["/KITTING/PICK"], 2.0, "transition")  # same active set
    state.set_status(["/KITTING/PLACE/MOVE", "/KITTING/PLACE/WATCH"], 3.0, "transition")
    snap = state.snapshot()
    assert snap["status_count"] == 3
    assert snap["active"] == ["/KITTING/PLACE/MOVE", "/KITTING/PLACE/WATCH"]
    assert snap["active_since"] == 3.0
    assert snap["transitions"] == [[1.0, ["/KITTING/PICK"]],
                                   [3.0, ["/KITTING/PLACE/MOVE", "/KITTING/PLACE/WATCH"]]]
    for i in range(1000):
        state.set_status([f"/KITTING/S{i}"], float(i), "transition")
    assert len(state.snapshot()["transitions"]) == ViewerState.max_transitions


def test_snapshot_is_strict_json_while_writers_run():
    state = ViewerState(history=50, max_events=5)
    state.set_structure(kitting(), "/KITTING")
    state.add_anomaly(anomaly(1.0, probability=math.inf))

    def write() -> None:
        for i in range(2000):
            state.add_loglik(float(i), -float(i))
            state.set_status([f"/KITTING/S{i % 3}"], float(i))

    writer = threading.Thread(target=write)
    writer.start()
    while writer.is_alive():
        json.dumps(state.snapshot(), allow_nan=False)
    writer.join()
    snap = json.loads(json.dumps(state.snapshot(), allow_nan=False))
    assert snap["status_count"] == 2000 and len(snap["loglik"]["t"]) == 50


def test_state_rejects_bad_sizes():
    with pytest.raises(ValueError, match="history"):
        ViewerState(history=0)
    with pytest.raises(ValueError, match="max_events"):
        ViewerState(max_events=True)


# -- ViewerServer ----------------------------------------------------------------------
class CountingRenderer:
    """A fake ``dot``: counts its calls; fails while ``error`` is set."""

    def __init__(self) -> None:
        self.calls = 0
        self.error = ""

    def __call__(self, dot: str) -> str:
        self.calls += 1
        if self.error:
            raise ViewerError(self.error)
        return f'<svg xmlns="http://www.w3.org/2000/svg"><title>call {self.calls}</title></svg>'


def get(url: str, method: str = "GET") -> tuple[int, dict, bytes]:
    request = urllib.request.Request(url, method=method)
    try:
        with urllib.request.urlopen(request, timeout=5) as response:
            return response.status, dict(response.headers), response.read()
    except urllib.error.HTTPError as error:
        return error.code, dict(error.headers), error.read()


@pytest.fixture
def served():
    state, renderer = ViewerState(), CountingRenderer()
    server = ViewerServer(state, port=0, renderer=renderer).start()
    yield state, server, renderer
    server.stop()


def test_the_page_and_its_static_files_are_served(served):
    _, server, _ = served
    assert server.port > 0 and server.url == f"http://127.0.0.1:{server.port}/"
    for path in ("", "index.html"):
        status, headers, body = get(server.url + path)
        assert status == 200 and headers["Content-Type"].startswith("text/html")
        page = body.decode()
        assert 'id="active"' in page and 'id="graph"' in page and 'id="events"' in page
        assert 'id="loglik"' in page and 'id="connection"' in page
        assert "<title>smach_introspection live viewer</title>" in page
        assert "http" not in page.replace(server.url, "")  # nothing fetched from elsewhere
    status, headers, body = get(server.url + "viewer.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    assert b"graph.svg" in body and b"state" in body
    status, headers, _ = get(server.url + "viewer.css")
    assert status == 200 and headers["Content-Type"].startswith("text/css")


def test_state_reflects_the_latest_status(served):
    state, server, _ = served
    state.set_status(["/KITTING/PICK"], 5.0, "start")
    state.add_loglik(5.0, -3.0)
    status, headers, body = get(server.url + "state?nocache=1")
    assert status == 200 and headers["Content-Type"] == "application/json"
    assert headers["Cache-Control"] == "no-store"
    snap = json.loads(body)
    assert snap["active"] == ["/KITTING/PICK"] and snap["status_count"] == 1
    assert snap["loglik"] == {"t": [5.0], "value": [-3.0]}


def test_graph_svg_is_404_before_a_structure_then_rendered_once_per_version(served):
    state, server, renderer = served
    status, _, body = get(server.url + "graph.svg")
    assert status == 404 and b"no task structure" in body
    state.set_structure(kitting(), "/KITTING")
    for _ in range(3):
        status, headers, body = get(server.url + "graph.svg")
        assert status == 200 and headers["Content-Type"].startswith("image/svg+xml")
        assert headers["X-Structure-Version"] == "1" and body.startswith(b"<svg")
    assert renderer.calls == 1
    state.set_structure(kitting(("RECOVER_1",)), "/KITTING")
    assert b"call 2" in get(server.url + "graph.svg")[2]
    get(server.url + "graph.svg")
    assert renderer.calls == 2


def test_graph_svg_is_503_with_the_message_when_rendering_fails(served):
    state, server, renderer = served
    renderer.error = "Graphviz is not installed"
    state.set_structure(kitting(), "/KITTING")
    status, _, body = get(server.url + "graph.svg")
    assert status == 503 and b"Graphviz is not installed" in body
    get(server.url + "graph.svg")
    assert renderer.calls == 1  # the failure is cached for that version too


def test_unknown_paths_are_404_and_other_methods_405(served):
    _, server, _ = served
    assert get(server.url + "nope")[0] == 404
    assert get(server.url + "static/viewer.js")[0] == 404
    status, headers, _ = get(server.url + "state", method="POST")
    assert status == 405 and headers["Allow"] == "GET"
    assert get(server.url, method="DELETE")[0] == 405


@needs_dot
def test_server_renders_with_graphviz_by_default():
    state = ViewerState()
    state.set_structure(kitting(), "/KITTING")
    with ViewerServer(state, port=0) as server:
        status, _, body = get(server.url + "graph.svg")
    assert status == 200 and "/KITTING/PLACE/MOVE" in svg_titles(body.decode())


def test_default_host_is_loopback_and_stop_frees_the_port():
    server = ViewerServer(ViewerState(), port=0)
    assert server.host == "127.0.0.1"
    server.start()
    url = server.url
    server.stop()
    server.stop()  # twice is fine
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url + "state", timeout=2)
