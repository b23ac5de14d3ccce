"""docs/results.md cannot drift from the commands that produce its figures.

Each table it quotes sits between ``<!-- generated: COMMAND -->`` and ``<!-- end generated -->``
and must equal what that command's committed output (docs/results/comparison.json,
docs/results/study.json) renders to, as the command itself renders it.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results.md"
OUT = ROOT / "docs" / "results"
COMPARE = "pnmpc compare --duration 10 --out docs/results --overwrite"
STUDY = "python scripts/study.py --out docs/results/study.md"

BLOCK = re.compile(r"<!-- generated: (?P<command>.+?) -->\n(?P<body>.*?)<!-- end generated -->", re.DOTALL)


def _study_module():
    spec = importlib.util.spec_from_file_location("study", ROOT / "scripts" / "study.py")
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _expected() -> dict[str, str]:
    """What each generated block must hold, by its marker's command."""
    from pnmpc_ros.cli import comparison_markdown

    cmp_ = json.loads((OUT / "comparison.json").read_text())
    out = {COMPARE: comparison_markdown(cmp_["setup"], cmp_["metrics"])}
    study = _study_module()
    tables = study.render(json.loads((OUT / "study.json").read_text()))
    out.update({f"{STUDY}; table: {name}": text for name, text in tables.items()})
    return out


def test_every_generated_block_of_results_md_is_the_committed_output_rendered() -> None:
    blocks = [(m["command"], m["body"]) for m in BLOCK.finditer(RESULTS.read_text())]
    expected = _expected()
    assert sorted(c for c, _ in blocks) == sorted(expected), "each command's tables, each once"
    for command, body in blocks:
        assert body == expected[command], f"docs/results.md, block '{command}': rerun it and copy its table"


def test_no_marker_is_left_open_or_misspelt() -> None:
    text = RESULTS.read_text()
    assert text.count("<!-- generated:") == text.count("<!-- end generated -->") == len(BLOCK.findall(text))


def test_the_committed_outputs_are_what_their_json_renders_to() -> None:
    from pnmpc_ros.cli import comparison_markdown

    cmp_ = json.loads((OUT / "comparison.json").read_text())
    assert (OUT / "comparison.md").read_text() == "# pnmpc compare\n\n" + comparison_markdown(
        cmp_["setup"], cmp_["metrics"]
    )
    study = _study_module()
    assert (OUT / "study.md").read_text() == study.markdown(json.loads((OUT / "study.json").read_text()))


@pytest.mark.parametrize("controller", ["pnmpc", "pnmpc1", "nmpc", "passivity"])
def test_each_controller_folder_holds_the_metrics_of_the_comparison(controller: str) -> None:
    cmp_ = json.loads((OUT / "comparison.json").read_text())
    assert json.loads((OUT / controller / "metrics.json").read_text()) == cmp_["metrics"][controller]
    for png in ("tracking.png", "passivity.png"):
        assert (OUT / controller / png).read_bytes()[:4] == b"\x89PNG"
