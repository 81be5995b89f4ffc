"""The declared dataset schemas (harness/campaign/schemas.py): results/README.md documents exactly
the declared columns, tables are built only against their schema, and a file that does not
match is refused from its footer with one line naming the file and the column."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from harness.campaign import dataset_schemas, schemas, store
from harness.errors import DatasetSchemaError

README = Path(__file__).resolve().parent.parent / "results" / "README.md"
ARM = re.compile(r"_\d+(?=_|$)")

# The README's sections (its `##` headings; the first is the single-arm campaign's) and, under
# each, its `###` headings naming a dataset, with the schema that dataset is declared with and
# the number of arms whose `_<i>` columns the README writes once (0: none).
DECLARED: dict[tuple[str, str], tuple[pa.Schema, int]] = {
    ("", "episodes/"): (schemas.episodes_schema(7), 0),
    ("", "traces/"): (schemas.traces_schema(), 0),
    ("", "configs.parquet"): (schemas.configs_schema(7, ["<controller>"]), 0),
    ("", "profile.parquet"): (schemas.profile_schema(), 0),
    ("", "polytopes.parquet"): (schemas.polytopes_schema(9), 0),
    ("", "table1.parquet"): (schemas.table1_schema(), 0),
    ("", "sweep.parquet"): (schemas.sweep_schema(), 0),
    ("Two-arm campaigns", "episodes/"): (schemas.two_arm_episodes_schema(7), 2),
    ("Two-arm campaigns", "configs.parquet"): (schemas.chain_configs_schema([7, 7], "interface_pose"), 2),
    ("Two-arm campaigns", "profile.parquet"): (schemas.variants_profile_schema(), 2),
    ("N-arm campaigns", "episodes/"): (schemas.arms_episodes_schema([7, 6, 7]), 3),
    ("N-arm campaigns", "configs.parquet"): (schemas.chain_configs_schema([7, 6, 7], "object_pose"), 3),
    ("N-arm campaigns", "profile.parquet"): (schemas.variants_profile_schema(), 3),
}


def readme_columns(text: str) -> dict[tuple[str, str], set[str]]:
    """The column names of every ``| column | content |`` table of the README, by (section,
    dataset heading): the backquoted names of each row's first cell, ``{x,y,z}`` expanded."""
    found: dict[tuple[str, str], set[str]] = {}
    section = heading = ""
    in_table = False
    for line in text.splitlines():
        if line.startswith("## "):
            section, heading = line[3:].strip(), ""
        elif line.startswith("### "):
            heading = line[4:].strip().strip("`")
        elif line.startswith("| column | content |"):
            in_table = True
        elif in_table and line.startswith("|"):
            if line.startswith("|---"):
                continue
            first = line.split("|")[1]
            for name in re.findall(r"`([^`]+)`", first):
                braces = re.fullmatch(r"(.*)\{([^}]*)\}(.*)", name)
                names = [braces[1] + x + braces[3] for x in braces[2].split(",")] if braces else [name]
                found.setdefault((section, heading), set()).update(names)
        else:
            in_table = False
    return found


def documented(schema: pa.Schema, n_arms: int) -> set[str]:
    """The names the README gives a schema's columns: a column there for each of ``n_arms`` arms
    once, as ``_<i>``; the others as they are."""
    if not n_arms:
        return set(schema.names)
    groups: dict[str, list[str]] = {}
    for name in schema.names:
        groups.setdefault(ARM.sub("_<i>", name), []).append(name)
    return {key if len(names) == n_arms else name for key, names in groups.items() for name in names}


def test_readme_documents_exactly_the_declared_columns():
    """Every column a schema declares is in its dataset's table of results/README.md (under the
    kind's section and the dataset's heading), and every column a table there documents is
    declared: the README and the datasets cannot drift apart."""
    found = readme_columns(README.read_text())
    for key, (schema, n_arms) in DECLARED.items():
        declared = documented(schema, n_arms)
        listed = found.get(key, set())
        assert not declared - listed, (
            f"{key}: declared, not in results/README.md: {sorted(declared - listed)}"
        )
        assert not listed - declared, (
            f"{key}: in results/README.md, not declared: {sorted(listed - declared)}"
        )
    undeclared = {k for k in found if k[0] != "Recordings"} - set(DECLARED)
    assert not undeclared, f"column tables of results/README.md without a declared dataset: {undeclared}"


def test_every_field_has_a_unit_and_a_description():
    """Each declared column carries its unit (empty for labels and counts) and a description in
    the field's metadata, where a reader of the Parquet file finds them."""
    recordings = [schemas.recording_episodes_schema(7, twin) for twin in (False, True)]
    for schema in [s for s, _ in DECLARED.values()] + recordings:
        for field in schema:
            metadata = field.metadata or {}
            assert b"unit" in metadata and metadata.get(b"description"), field.name


def test_a_table_is_built_only_as_declared():
    """schemas.table refuses a missing, an extra, a reordered and a mistyped column (int32 where
    int64 is declared: no silent cast), and takes an all-null column as the declared type."""
    schema = schemas.traces_schema()
    good = {f.name: pa.array(np.zeros(2, dtype=f.type.to_pandas_dtype())) for f in schema}
    assert schemas.table(good, schema).schema == schema
    missing = {k: v for k, v in good.items() if k != "err"}
    extra = good | {"more": pa.array([1.0, 2.0])}
    reordered = dict(reversed(good.items()))
    mistyped = good | {"episode_id": pa.array([1, 2], pa.int32())}
    for columns, words in (
        (missing, "missing ['err']"),
        (extra, "not declared ['more']"),
        (reordered, "another order"),
        (mistyped, "episode_id is int32"),
    ):
        with pytest.raises(ValueError, match=re.escape(words)):
            schemas.table(columns, schema)
    nulls = good | {"err": pa.nulls(2)}
    assert schemas.table(nulls, schema).schema.field("err").type == pa.float32()


def test_a_file_is_checked_from_its_footer(tmp_path):
    """check_file names the file and the first column missing or of another type; it accepts
    columns it does not know (a newer version's), either string width, and an older episodes
    file without ``force`` (which the reader rebuilds)."""
    schema = schemas.episodes_schema(7)
    path = tmp_path / "shard.parquet"
    arrays = [pa.nulls(1).cast(f.type) for f in schema]
    whole = pa.Table.from_arrays(arrays, schema=schema)
    pq.write_table(whole.append_column("newer", pa.array([1.0])), path)
    schemas.check_file(path, schema)
    pq.write_table(
        whole.drop_columns(["force"]).set_column(2, "controller", pa.array(["a"], pa.large_string())), path
    )
    schemas.check_file(path, schema)
    pq.write_table(whole.drop_columns(["err_exact"]), path)
    with pytest.raises(DatasetSchemaError, match=re.escape(f"{path}: lacks column 'err_exact' (double)")):
        schemas.check_file(path, schema)
    pq.write_table(whole.set_column(8, "q_final", store.vectors(np.zeros((1, 6)))), path)
    with pytest.raises(DatasetSchemaError, match=r"column 'q_final' is fixed_size_list<.*>\[6\], not "):
        schemas.check_file(path, schema)
    path.write_bytes(b"not parquet")
    with pytest.raises(DatasetSchemaError, match="cannot be read as Parquet"):
        schemas.check_file(path, schema)


def test_the_manifest_decides_the_declared_datasets(tmp_path):
    """A single-arm campaign's joint count comes from its manifest's robot, its status columns
    from its controllers, the polytopes' width from its box; an N-arm campaign's arm count from
    its arms and each arm's joints from its episodes' footer."""
    manifest = {
        "robot": {"joints": ["j1", "j2", "j3", "j4", "j5", "j6"]},
        "scenario": {"controllers": {"a": {}, "b": {}}, "forces": {"box_n": [1, 1, 1], "box_interior": 2}},
    }
    declared = dataset_schemas.single_arm(tmp_path, manifest)
    assert declared[store.EPISODES].field("q_star").type == schemas.vec(6)
    assert declared[store.CONFIGS].names[-2:] == ["status_a", "status_b"]
    assert declared[store.POLYTOPES].field("signed_distances_online").type == schemas.vec(10)
    episodes = schemas.arms_episodes_schema([7, 6, 7])
    (tmp_path / store.EPISODES).mkdir()
    pq.write_table(
        pa.Table.from_arrays([pa.nulls(0).cast(f.type) for f in episodes], schema=episodes),
        tmp_path / store.EPISODES / "arms-000000-000001.parquet",
    )
    declared = dataset_schemas.arms(tmp_path, {"scenario": {"arms": [{}, {}, {}]}})
    assert declared[store.EPISODES] == episodes
    dataset_schemas.check(tmp_path, declared)


def test_the_store_readers_refuse_a_file_off_its_schema(tmp_path):
    """store.read_episodes given the schema, and read_traces always, refuse a file whose
    column they read is missing or of another type, naming the file and the column; an older
    episodes file without ``force`` still reads, its force rebuilt from ``axis`` and
    ``force_n``; read_traces checks only the columns it is asked for."""
    schema = schemas.episodes_schema(7)
    arrays = [pa.nulls(1).cast(f.type) for f in schema]
    table = pa.Table.from_arrays(arrays, schema=schema).drop_columns(["force"])
    table = table.set_column(3, "axis", pa.array(["y"])).set_column(4, "force_n", pa.array([-2.0]))
    table = table.set_column(0, "episode_id", pa.array([0], pa.int64()))
    (tmp_path / store.EPISODES).mkdir()
    path = tmp_path / store.EPISODES / "a.parquet"
    pq.write_table(table, path)
    assert list(store.read_episodes(tmp_path, schema)["force"][0]) == [0.0, -2.0, 0.0]
    pq.write_table(table.drop_columns(["status"]), path)
    with pytest.raises(DatasetSchemaError, match=re.escape(f"{path}: lacks column 'status'")):
        store.read_episodes(tmp_path, schema)
    traces = schemas.traces_schema()
    columns = {f.name: pa.array([0], f.type) for f in traces} | {"err": pa.array([0.0], pa.float64())}
    (tmp_path / store.TRACES).mkdir()
    path = tmp_path / store.TRACES / "a.parquet"
    pq.write_table(pa.table(columns), path)
    assert len(store.read_traces(tmp_path, columns=["episode_id", "t"])) == 1
    with pytest.raises(DatasetSchemaError, match=re.escape(f"{path}: column 'err' is double, not float")):
        store.read_traces(tmp_path)


def test_a_frame_is_built_with_the_declared_string_width():
    """A pandas frame whose labels are ``object`` (Arrow ``string``) or ``str`` (``large_string``)
    gives the declared width either way; its numbers keep their checks."""
    schema = schemas.variants_profile_schema()
    frame = pd.DataFrame({"variant": np.array(["a"], dtype=object), "t": np.zeros(1, np.float32)})
    frame = frame.assign(n=np.ones(1, np.int64), **{q: np.zeros(1) for q in schemas.QUANTILES})
    for variant in (frame["variant"].astype(object), frame["variant"].astype(str)):
        assert schemas.table_from_frame(frame.assign(variant=variant), schema).schema.equals(schema)
    with pytest.raises(ValueError, match="column t is double"):
        schemas.table_from_frame(frame.assign(t=np.zeros(1)), schema)
