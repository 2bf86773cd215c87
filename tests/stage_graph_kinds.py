"""Stage kinds for the stage-graph tests (tests/test_stage_graph.py).

Imported by name from a scenario's ``modules:`` (tests/ is on sys.path under
pytest and, through PYTHONPATH, in the ``cosim`` processes the tests start;
Dask's worker processes inherit it), so the same kinds are registered on the
Dask workers that run them.

* ``graph_test_reads``: reads the stage named by ``result_from`` (declared,
  no default); records whether that stage's ``summary.json`` said ``done``
  when it started, and the sum of its best command table.
* ``graph_test_all``: declared without ``reads`` (depends on every earlier
  stage): records which earlier stages were finished on disk when it started.
* ``graph_test_meet``: writes ``started`` in its run directory, then waits
  (up to ``wait_s``) for the stage named by ``meet`` (if given) to have started too: it
  finishes only if the two ran at the same time. Fails (after meeting) while
  the file ``fail_while`` exists; waits while the file ``hold_while`` exists. Appends a
  line to ``runs.txt`` each time it runs.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from orchestrator.scenario.registry import register_stage


def _done_on_disk(run_dir: Path) -> bool:
    p = run_dir / "summary.json"
    return p.is_file() and json.loads(p.read_text()).get("status") == "done"


@register_stage("graph_test_reads", reads={"result_from": None})
def reads_stage(ctx) -> dict:
    src = ctx.settings["result_from"]
    tables = ctx.outputs[src]["tables"]            # KeyError if the graph missed the edge
    return {"seen_done": _done_on_disk(ctx.rundir.path.parent / src),
            "visible": sorted(ctx.outputs),
            "table_sum": float(sum(np.sum(t) for t in tables.values()))}


@register_stage("graph_test_all")
def all_stage(ctx) -> dict:
    root = ctx.rundir.path.parent
    earlier = [st.name for st in ctx.scenario.stages][:[st.name for st in ctx.scenario.stages]
                                                       .index(ctx.stage.name)]
    return {"done_before": [n for n in earlier if _done_on_disk(root / n)],
            "visible": sorted(ctx.outputs)}


@register_stage("graph_test_meet", reads={})
def meet_stage(ctx) -> dict:
    me = ctx.rundir.path
    (me / "started").write_text(str(time.time()))
    with open(me / "runs.txt", "a") as f:
        f.write("run\n")
    other = me.parent / ctx.settings["meet"] / "started" if "meet" in ctx.settings else None
    deadline = time.monotonic() + float(ctx.settings.get("wait_s", 60.0))
    while other is not None and not other.is_file():
        if time.monotonic() > deadline:
            raise RuntimeError(f"stage '{ctx.settings['meet']}' did not start while "
                               f"'{ctx.stage.name}' ran")
        time.sleep(0.05)
    hold = ctx.settings.get("hold_while")
    while hold and Path(hold).is_file():          # a stage still running when Ctrl-C comes
        time.sleep(0.05)
    fail = ctx.settings.get("fail_while")
    if fail and Path(fail).is_file():
        raise RuntimeError(f"failing as asked ({fail} exists)")
    return {"tables": {}}


from orchestrator.campaigns.blocks import PTypeIlc  # noqa: E402
from orchestrator.scenario.registry import register_block  # noqa: E402


@register_block("graph_test_law_ilc")
class GraphTestLawIlc(PTypeIlc):
    """``p_type_ilc`` taking ``store_error`` (set by compare_laws), for the
    compare_laws stage on the demo joint (tests/test_compare_laws.py)."""

    name = "graph_test_law_ilc"
    settings_keys = {**PTypeIlc.settings_keys, "store_error": ""}
