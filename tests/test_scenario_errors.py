"""One bad scenario per class of error (tests/bad_scenarios/*.yaml).

Each file states what it expects in header lines ``# expect N: key: text`` and
marks the offending line with ``# <- N``: the error must name that file, that
line and that key, and contain the text (the valid choices, the closest match).
"""
import re
from pathlib import Path

import pytest

from orchestrator.scenario import ScenarioError, load_scenario

BAD = Path(__file__).parent / "bad_scenarios"
FILES = sorted(BAD.glob("*.yaml"))


def expectations(path: Path):
    lines = path.read_text().splitlines()
    marks = {}
    for i, line in enumerate(lines, start=1):
        m = re.search(r"# <- (\d+)\s*$", line)
        if m:
            marks[m.group(1)] = i
    out = []
    for line in lines:
        m = re.match(r"# expect (\d+): ([^:]*): (.*)$", line)
        if m:
            out.append((marks[m.group(1)], m.group(2), m.group(3)))
    return out


def test_every_file_states_expectations():
    assert len(FILES) >= 15
    for f in FILES:
        assert expectations(f), f"{f.name} has no '# expect N: key: text' line"


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_bad_scenario_names_file_line_and_key(path, monkeypatch):
    monkeypatch.chdir(path.parent)
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    problems = e.value.problems
    for line, key, text in expectations(path):
        prefix = f"{path.name}:{line}:" + (f" {key}:" if key else "")
        hits = [p for p in problems if p.startswith(prefix)]
        assert hits, f"no problem at {prefix} in:\n" + "\n".join(problems)
        assert any(text in p for p in hits), f"'{text}' not in:\n" + "\n".join(hits)


def test_all_problems_are_reported_at_once(tmp_path):
    p = tmp_path / "many.yaml"
    p.write_text("name: many\nduration_s: 1\nunits:\n"
                 "  a: {python: 'orchestrator.mock_units:Gain', rate: 10, ratee: 1}\n"
                 "  b: {python: 'orchestrator.mock_units:Gain', rat: 10}\n"
                 "bogus: 1\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    text = "\n".join(e.value.problems)
    assert "many.yaml:4: units.a.ratee: unknown key" in text
    assert "many.yaml:5: units.b.rat: unknown key" in text and "did you mean 'rate'?" in text
    assert "many.yaml:5: units.b.rate: missing required key" in text
    assert "many.yaml:6: bogus: unknown key" in text
    assert len(e.value.problems) == 4
