"""The experiment kinds behind one interface (:mod:`harness.kinds`): the commands dispatch
through the registry only, a kind registered from outside is picked by them, and old output
directories are still recognised."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from harness.campaign import store
from harness.cli.campaign import run_campaign_main
from harness.cli.regression import main as regression_main
from harness.cli.report import main as report_main
from harness.kinds import registry
from tests import toy_kind

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "harness"
# The kinds' own modules, where a kind may test what it reads: the registry and the adapters,
# the single-arm shard runner (its own task or a kind's self-running one), the recording's
# functions (its manifest), and the two- and N-arm pages (which refuse another kind's summary).
KINDS_OWN = {
    "harness/campaign/shard.py",
    "harness/recording/kind.py",
    "harness/analysis/report/two_arms.py",
    "harness/analysis/report/arms.py",
}
_DISPATCHED = ("scenario", "task")
_HOLDERS = ("manifest", "summary", "scenario", "source", "campaign")
_BUILTINS = ("dict", "list", "str", "int", "float")  # a document's shape checked, not a kind


def _is_kind_operand(node: ast.expr) -> bool:
    """An experiment kind read for a test: ``X_KIND``, ``x.get("kind")``, ``x["kind"]`` or
    ``manifest.kind`` (and the like)."""
    if isinstance(node, ast.Name):
        return node.id.endswith("_KIND")
    if isinstance(node, ast.Attribute):
        holder = node.value
        return node.attr.endswith("_KIND") or (
            node.attr == "kind" and isinstance(holder, ast.Name) and holder.id in _HOLDERS
        )
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get":
        return bool(node.args) and isinstance(node.args[0], ast.Constant) and node.args[0].value == "kind"
    if isinstance(node, ast.Subscript):
        return isinstance(node.slice, ast.Constant) and node.slice.value == "kind"
    return False


def kind_dispatch(path: Path) -> list[str]:
    """The places of ``path`` that test an experiment kind: ``isinstance(scenario, ...)``,
    ``isinstance(task, ...)``, or a comparison of a kind (:func:`_is_kind_operand`)."""
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "isinstance"
            and isinstance(node.args[0], ast.Name)
            and node.args[0].id in _DISPATCHED
            and not (isinstance(node.args[1], ast.Name) and node.args[1].id in _BUILTINS)
        ):
            found.append(f"{where}:{node.lineno}: isinstance({node.args[0].id}, ...)")
        elif isinstance(node, ast.Compare) and any(
            _is_kind_operand(operand) for operand in (node.left, *node.comparators)
        ):
            found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_kind_dispatch_outside_the_registry():
    """The runner, the commands, the report, the regression gate and the renderer pick a kind
    through :mod:`harness.kinds.registry` only: no ``isinstance`` on a scenario or a task and
    no comparison of a manifest's or a summary's kind outside the kinds' own modules."""
    found = [
        place
        for path in sorted(HARNESS.rglob("*.py"))
        if path.relative_to(ROOT).parts[1] != "kinds" and str(path.relative_to(ROOT)) not in KINDS_OWN
        for place in kind_dispatch(path)
    ]
    assert not found, "\n".join(found)


def test_the_scan_finds_a_dispatch(tmp_path):
    """The scan is not blind: each form of a kind test it looks for is found."""
    code = tmp_path / "dispatch.py"
    code.write_text(
        "a = isinstance(scenario, A)\n"
        "b = isinstance(task, B)\n"
        "c = summary.get('kind') == store.TWO_ARM_KIND\n"
        "d = manifest['scenario']['kind'] != 'arms'\n"
        "e = source.kind == 'single_arm'\n"
        "f = spec.kind == 'choice'\n"  # a plant parameter's kind: not an experiment's
        "g = isinstance(scenario, dict)\n"  # a document's shape
    )
    lines = [place.split(": ", 1)[0].rsplit(":", 1)[1] for place in kind_dispatch(code)]
    assert sorted(lines) == list("12345")


@pytest.fixture
def with_toy(monkeypatch):
    """The registry with the toy kind registered (one call), restored afterwards."""
    monkeypatch.setattr(registry, "KINDS", list(registry.KINDS))
    registry.register(toy_kind.KIND)


def test_a_registered_kind_is_run_reported_and_refused_by_the_commands(with_toy, tmp_path, capsys):
    """A third kind that is its own module and one registry call is picked by run-campaign's
    dispatch (its tasks run in the workers, its finaliser writes the summary, its table is
    printed, a second run resumes every shard), by campaign-report's (its page) and by
    check-regression's (its one-line refusal); the built-in kinds are still found after it."""
    scenario = tmp_path / "toy.toml"
    scenario.write_text('name = "toy-test"\nseed = 3\n\n[toy]\nn_configs = 5\n')
    out = tmp_path / "out"
    assert run_campaign_main([str(scenario), "--out", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr()
    assert "toy campaign toy-test: 5 configurations" in printed.err
    assert "toy: 5 episodes" in printed.out
    manifest = store.read_json(out / store.MANIFEST)
    assert manifest["scenario"]["kind"] == "toy" and manifest["complete"] is True
    assert len(list((out / store.EPISODES).glob("*.parquet"))) == 3  # shards of 2, 2 and 1
    assert run_campaign_main([str(scenario), "--out", str(out), "--workers", "1"]) == 0
    assert "3 of 3 shards already done" in capsys.readouterr().err
    assert report_main([str(out)]) == 0
    assert "toy: 5 episodes" in (out / "report" / "index.html").read_text()
    assert regression_main([str(out)]) == 2
    assert "a toy campaign has no regression figures" in capsys.readouterr().err
    assert registry.kind_of_document({"two_arms": {}}).name == store.TWO_ARM_KIND
    assert registry.kind_of_document({"name": "x"}).name == "single_arm"


@pytest.mark.parametrize(
    ("manifest", "kind"),
    [
        ({"scenario": {"name": "old"}, "scenario_digest": "0"}, "single_arm"),  # before kinds
        ({"scenario": {"name": "two", "kind": "two_arms"}}, store.TWO_ARM_KIND),
        ({"scenario": {"name": "n", "kind": "arms"}}, store.ARMS_KIND),
        ({"kind": "recording", "scenario": {"name": "r"}}, "recording"),
        (None, "single_arm"),  # none: the single-arm reader names the missing file
    ],
)
def test_old_and_new_manifests_find_their_kind(tmp_path, manifest, kind):
    """A directory's kind comes from its manifest as every version of the harness wrote it:
    one arm when it records no kind (the committed baselines' campaigns), ``scenario.kind``
    for two and N arms, the top-level ``kind`` of a recording's output."""
    if manifest is not None:
        store.write_json(manifest, tmp_path / store.MANIFEST)
    assert registry.kind_of_output(tmp_path).name == kind


def test_a_sweep_directory_is_the_sweep_kind(tmp_path):
    """A sweep's directory (``sweep.json``, no campaign manifest) is the sweep's."""
    store.write_json({"points": []}, tmp_path / "sweep.json")
    assert registry.kind_of_output(tmp_path).name == "sweep"
