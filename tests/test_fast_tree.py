"""Search trees as networkx graphs: the recorded tree is the searched tree."""

from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from mabsense.fast.model.problem import FactoredProblem
from mabsense.fast.search.planners import POMCP, RTBSS, Exhaustive, plan
from mabsense.fast.search.tree import (
    effective_branching_factor,
    nodes_per_depth,
    pruned_fraction,
    write_graphml,
)
from mabsense.reference.paper import paper_instance

PROBLEMS = Path(__file__).parent / "problems"


def counts(g: nx.DiGraph) -> tuple[int, int, int]:
    """(belief nodes, evaluated action nodes, pruned action nodes) of a tree."""
    kinds = [(a["kind"], a.get("pruned", False)) for _, a in g.nodes(data=True)]
    return (
        kinds.count(("belief", False)),
        kinds.count(("action", False)),
        kinds.count(("action", True)),
    )


@pytest.mark.parametrize(
    "settings", [Exhaustive(), RTBSS("none"), RTBSS("pu"), RTBSS("pk"), POMCP(3000)], ids=str
)
@pytest.mark.parametrize("case", ["1", "2-fast"])
def test_the_recorded_tree_has_the_searched_counts(settings: object, case: str) -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(1), case))
    d = plan(settings, fp, None, 3, rng=np.random.default_rng(0), tree=True)
    plain = plan(settings, fp, None, 3, rng=np.random.default_rng(0))
    beliefs, actions, pruned = counts(d.tree)
    assert (beliefs, actions) == (d.belief_nodes, d.action_nodes)
    assert (beliefs, actions) == (plain.belief_nodes, plain.action_nodes)
    assert pruned == d.stats.get("pruned_nodes", 0)
    assert nx.is_tree(d.tree)
    assert d.tree.nodes[0]["value"] == pytest.approx(d.value)
    assert d.value == plain.value and d.action == plain.action


def test_depths_and_branching_on_a_full_tree() -> None:
    """Two cells, A(x) = {0, 1} everywhere: 4 belief children per belief node."""
    fp = FactoredProblem.from_file(PROBLEMS / "two_cells_case1.json")
    g = plan(Exhaustive(), fp, None, 2, tree=True).tree
    assert nodes_per_depth(g) == {0: 1, 1: 4, 2: 16}
    assert nodes_per_depth(g, "action") == {0: 2, 1: 8}
    assert effective_branching_factor(g) == pytest.approx(4.0)
    assert pruned_fraction(g) == 0.0
    leaf = next(n for n, a in g.nodes(data=True) if a["kind"] == "belief" and a["depth"] == 2)
    assert g.nodes[leaf]["value"] == 0.0
    assert 0.0 < g.nodes[leaf]["probability"] < 1.0


def test_pruned_fraction_of_rtbss() -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(2), "1"))
    d = plan(RTBSS("pk"), fp, None, 3, tree=True)
    _, actions, pruned = counts(d.tree)
    assert pruned_fraction(d.tree) == pytest.approx(pruned / (actions + pruned))
    assert pruned > 0
    cut = [a for _, a in d.tree.nodes(data=True) if a.get("pruned")]
    assert all("upper" in a and "value" not in a for a in cut)


def test_graphml_round_trip(tmp_path: Path) -> None:
    fp = FactoredProblem.from_monitoring(paper_instance(np.random.default_rng(4), "2-slow"))
    for settings in (RTBSS("pk"), POMCP(500)):
        g = plan(settings, fp, None, 3, rng=np.random.default_rng(0), tree=True).tree
        path = tmp_path / "tree.graphml"
        write_graphml(g, path)
        back = nx.read_graphml(path, node_type=int)
        assert back.number_of_nodes() == g.number_of_nodes()
        assert back.number_of_edges() == g.number_of_edges()
        assert back.nodes[0]["kind"] == "belief"
