"""The stage graph of a study: which earlier stages each stage reads.

A stage depends on an earlier stage when it reads that stage's outputs:

* ``tables_from`` (every kind);
* a setting whose key ends in ``_from`` and whose value (a name or a list of
  names) is an earlier stage, at any depth of the stage's settings and of its
  campaign blocks' settings (``models_from`` of ``gantry_ilc`` /
  ``humanoid_ilc``, ``reference_from``, ``command_from``, ``model_from``);
* the defaults a stage kind declares for those settings when they are not
  given (``register_stage(..., reads={"reference_from": "nominal"})``).

A stage kind registered without ``reads`` (a plugin's, or a report stage,
which reads every other stage's run directory) depends on every earlier
stage: it runs after all of them, as in a sequential study. Only earlier
stages count, so the graph is acyclic and the scenario's order is always
one valid order. Stages that do not depend on each other may run at the
same time (:mod:`orchestrator.sweeps.stages`).

A stage kind registered with ``parts`` (``compare_laws``: one part per law)
has its parts as nodes of their own in :func:`node_graph`: each part reads
what its stage reads, and the stage itself (the join: table, figure) runs
after all its parts.
"""
from __future__ import annotations

from ..scenario import registry
from ..scenario.types import Scenario, StageSpec

#: stage kinds run by the campaign code itself (their blocks' ``*_from`` settings count)
CAMPAIGN_KINDS = ("campaign", "trial")


def _named(value, names: set[str]) -> list[str]:
    vals = value if isinstance(value, (list, tuple)) else [value]
    return [v for v in vals if isinstance(v, str) and v in names]


def _refs(settings, names: set[str]) -> list[str]:
    """Stage names under keys ending in ``_from``, at any depth of ``settings``."""
    out: list[str] = []
    if isinstance(settings, dict):
        for k, v in settings.items():
            if isinstance(k, str) and k.endswith("_from"):
                out += _named(v, names)
            out += _refs(v, names)
    elif isinstance(settings, (list, tuple)):
        for v in settings:
            out += _refs(v, names)
    return out


def stage_reads(st: StageSpec, earlier: list[str]) -> list[str]:
    """The earlier stages ``st`` reads directly, in study order.

    Parameters
    ----------
    st : StageSpec
        The stage.
    earlier : list of str
        The names of the stages before it, in study order.
    """
    names = set(earlier)
    if st.kind in CAMPAIGN_KINDS:
        deps = list(st.tables_from) + _refs(st.settings, names)
        camp = st.scenario.campaign if st.scenario is not None else None
        for b in (camp.blocks if camp is not None else []):
            deps += _refs(b.settings, names)
    else:
        registry.lookup(registry.STAGES, st.kind)        # registers its declaration
        reads = registry.STAGE_READS.get(st.kind)
        if reads is None:                                # undeclared or a report: all before it
            return list(earlier)
        deps = list(st.tables_from) + _refs(st.settings, names)
        deps += [d for k, d in reads.items() if k not in st.settings and d in names]
    return [n for n in earlier if n in set(deps)]


def stage_graph(scenario: Scenario) -> dict[str, list[str]]:
    """Stage name -> the earlier stages it reads directly (study order kept).

    >>> # a study choreography -> nominal -> (gamma_sweep | noise_floor) -> report gives
    >>> # {'choreography': [], 'nominal': ['choreography'], 'gamma_sweep': ['choreography',
    >>> #  'nominal'], 'noise_floor': ['choreography', 'nominal'], 'report': [every other]}
    """
    graph: dict[str, list[str]] = {}
    for st in scenario.stages:
        graph[st.name] = stage_reads(st, list(graph))
    return graph


def ancestors(graph: dict[str, list[str]], name: str) -> list[str]:
    """Every stage ``name`` depends on, directly or through others, in study order."""
    seen: set[str] = set()
    todo = list(graph[name])
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo += graph[n]
    return [n for n in graph if n in seen]


def dependents(graph: dict[str, list[str]], name: str) -> list[str]:
    """Every stage that depends on ``name``, directly or through others, in study order."""
    return [n for n in graph if name in ancestors(graph, n)]


def stage_parts(st: StageSpec) -> list[str]:
    """Names of the independent parts of ``st`` (its kind's ``parts``), or []."""
    if st.kind in CAMPAIGN_KINDS:
        return []
    registry.lookup(registry.STAGES, st.kind)
    fn = registry.STAGE_PARTS.get(st.kind)
    return list(fn(st)) if fn is not None else []


def part_node(stage: str, part: str) -> str:
    """The node name of part ``part`` of stage ``stage``."""
    return f"{stage}/{part}"


def node_graph(scenario: Scenario) -> dict[str, list[str]]:
    """:func:`stage_graph` with every stage's parts as nodes (``stage/part``).

    A part depends on the stages its stage reads; the stage on those and on
    its own parts. Study order kept, each stage's parts just before it.

    >>> # properties -> compare (laws ql, gradient) gives {'properties': [],
    >>> #  'compare/ql': ['properties'], 'compare/gradient': ['properties'],
    >>> #  'compare': ['properties', 'compare/ql', 'compare/gradient']}
    """
    graph = stage_graph(scenario)
    out: dict[str, list[str]] = {}
    for st in scenario.stages:
        parts = [part_node(st.name, p) for p in stage_parts(st)]
        for p in parts:
            out[p] = list(graph[st.name])
        out[st.name] = list(graph[st.name]) + parts
    return out
