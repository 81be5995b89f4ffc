"""The campaign's files: Parquet tables and JSON, written atomically, read back whole.

Layout of an output directory::

    manifest.json      the resolved scenario, versions, git commit, seed, wall time
    configs.parquet    one row per sampled configuration
    episodes/          one Parquet file per shard, one row per episode
    traces/            one Parquet file per shard, one row per episode and recorded sample
    profile.parquet    error profile over time, per controller x axis x sign
    summary.json       static-phase statistics per controller x axis
    polytopes.parquet  with a force box: one row per configuration x controller, containment
    table1.parquet     with explicit configurations: the paper's Table I analogue

Every file is written to a temporary name in its folder, then renamed: a reader never sees a
half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from harness.campaign import schemas

# The kinds' names, which the manifests and summaries carry (store's own vocabulary).
from harness.scenario.names import ARMS_KIND as ARMS_KIND
from harness.scenario.names import TWO_ARM_KIND as TWO_ARM_KIND

MANIFEST = "manifest.json"
CONFIGS = "configs.parquet"
EPISODES = "episodes"
TRACES = "traces"
PROFILE = "profile.parquet"
SUMMARY = "summary.json"
POLYTOPES = "polytopes.parquet"
TABLE1 = "table1.parquet"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def _atomic_target(path: Path) -> tuple[int, Path]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.chmod(tmp, _FILE_MODE)  # mkstemp makes it private; the data is not
    return fd, Path(tmp)


def write_parquet(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` atomically (zstd-compressed)."""
    fd, tmp = _atomic_target(path)
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(data: Any, path: Path) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    fd, tmp = _atomic_target(path)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2, sort_keys=False)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_shard(out_dir: Path, name: str, episodes: pa.Table, traces: pa.Table) -> None:
    """Write a finished shard's two tables. Traces first: a shard counts as done once its
    episodes file exists (and both read back whole, see :func:`shard_damage`)."""
    episodes_path, traces_path = shard_files(out_dir, name)
    write_parquet(traces, traces_path)
    write_parquet(episodes, episodes_path)


def shard_files(out_dir: Path, name: str) -> tuple[Path, Path]:
    """Paths of a shard's (episodes, traces) files."""
    return out_dir / EPISODES / f"{name}.parquet", out_dir / TRACES / f"{name}.parquet"


def shard_damage(
    out_dir: Path,
    name: str,
    expected_rows: tuple[int, int],
    episode_ids: range | None = None,
    declared: tuple[pa.Schema, pa.Schema] | None = None,
) -> str | None:
    """Why a shard written earlier cannot be kept, or None if it is whole.

    Args:
        out_dir: the campaign's directory.
        name: the shard's file name stem.
        expected_rows: the rows its (episodes, traces) tables must have.
        episode_ids: the episodes it must hold, or None not to check them: its episodes table
            must hold each once, its traces table none other (a file copied from another
            shard has the right schema and row count, not the right episodes).
        declared: the schemas its (episodes, traces) tables must match
            (:func:`harness.campaign.schemas.mismatch`), or None not to check them.

    Returns:
        ``"missing"`` when its episodes file does not exist (it never finished), else a
        description of the damage (unreadable or truncated file, wrong row count, a column
        missing or of another type, other episodes).
    """
    paths = shard_files(out_dir, name)
    if not paths[0].exists():
        return "missing"
    tables: list[pa.Table] = []
    for path, rows in zip(paths, expected_rows, strict=True):
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as exc:
            return f"{path.name} in {path.parent.name}/ is unreadable ({exc.__class__.__name__})"
        if table.num_rows != rows:
            return f"{path.name} in {path.parent.name}/ has {table.num_rows} rows instead of {rows}"
        problem = None if declared is None else schemas.mismatch(table.schema, declared[len(tables)])
        if problem is not None:
            return f"{path.name} in {path.parent.name}/ {problem}"
        tables.append(table)
    if episode_ids is None:
        return None
    wanted = np.arange(episode_ids.start, episode_ids.stop)
    for path, table, exact in zip(paths, tables, (True, False), strict=True):
        if "episode_id" not in table.column_names:
            return f"{path.name} in {path.parent.name}/ has no episode_id column"
        ids = table["episode_id"].to_numpy()
        whole = np.array_equal(np.sort(ids), wanted) if exact else bool(np.isin(ids, wanted).all())
        if not whole:
            held = f"{ids.min()}-{ids.max()}" if len(ids) else "none"
            if exact and len(np.unique(ids)) < len(ids):
                held += ", some twice"
            return (
                f"{path.name} in {path.parent.name}/ holds episodes {held}, not "
                f"{episode_ids.start}-{episode_ids.stop - 1} (another shard's file?)"
            )
    return None


def remove_temporary_files(out_dir: Path) -> int:
    """Delete what interrupted writes left behind; return how many files."""
    leftovers = [p for folder in (EPISODES, TRACES) for p in (out_dir / folder).glob(".*.tmp")]
    leftovers += list(out_dir.glob(".*.tmp"))
    for path in leftovers:
        path.unlink(missing_ok=True)
    return len(leftovers)


def remove_campaign(out_dir: Path) -> None:
    """Delete every file a campaign writes in ``out_dir`` (for ``--overwrite``)."""
    for folder in (EPISODES, TRACES):
        for path in (out_dir / folder).glob("*.parquet"):
            path.unlink()
    remove_temporary_files(out_dir)
    for name in (MANIFEST, CONFIGS, PROFILE, SUMMARY, POLYTOPES, TABLE1):
        (out_dir / name).unlink(missing_ok=True)


def read_json(path: Path) -> Any:
    """The JSON document at ``path``."""
    return json.loads(path.read_text())


def read_json_object(path: Path, error: type[Exception], what: str, missing_hint: str = "") -> dict[str, Any]:
    """The JSON object at ``path``; a missing, unreadable or non-object file raises ``error``
    with a message naming the file and ``what`` it is, plus ``missing_hint`` when missing."""
    try:
        doc = read_json(path)
    except FileNotFoundError:
        raise error(f"{path}: no such file ({what}{missing_hint})") from None
    except (OSError, ValueError) as exc:
        raise error(f"{path}: cannot be read as JSON ({what}: {exc})") from None
    if not isinstance(doc, dict):
        raise error(f"{path}: expected a JSON object ({what}), got {type(doc).__name__}")
    return doc


def vectors(array: np.ndarray) -> pa.FixedSizeListArray:
    """A (n, k) float array as a Parquet column of k floats per row."""
    array = np.ascontiguousarray(array, dtype=np.float64)
    return pa.FixedSizeListArray.from_arrays(pa.array(array.reshape(-1)), array.shape[1])


def flags(array: np.ndarray, valid: np.ndarray) -> pa.FixedSizeListArray:
    """A (n, k) boolean array as a Parquet column of k booleans per row, null where not
    ``valid`` (n,)."""
    values = pa.array(np.ascontiguousarray(array, dtype=bool).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(values, array.shape[1], mask=pa.array(~valid))


def read_episodes(out_dir: Path, schema: pa.Schema | None = None) -> pd.DataFrame:
    """Every episode of a campaign, sorted by ``episode_id``; the ``force`` of episodes written
    before that column existed is rebuilt from their ``axis`` and ``force_n``.

    Raises:
        DatasetSchemaError: a file does not match ``schema`` (when given): the file and the
            column named.
    """
    if schema is not None:
        schemas.check_dataset(out_dir / EPISODES, schema)
    frame = pd.read_parquet(out_dir / EPISODES)
    frame = frame.sort_values("episode_id", kind="stable").reset_index(drop=True)
    if "force" not in frame or frame["force"].isna().any():
        frame["force"] = list(episode_forces(frame))
    return frame


def read_episodes_compact(
    out_dir: Path, measure: Callable[[pa.Table], dict[str, np.ndarray]], keep: tuple[str, ...] = ()
) -> pd.DataFrame:
    """Every episode of a campaign, sorted by ``episode_id``: its scalar columns, the vector
    columns named in ``keep``, and the columns ``measure`` derives from a shard's table.

    The shards are read one at a time and their other vectors never become pandas cells: a
    cell costs about 120 bytes, and the heap they leave behind is not given back, so that
    reading every vector of a 20,000-configuration campaign (460,000 episodes, 15 vector
    columns) took 1.7 GB where this takes a few hundred bytes per episode.
    """
    frames = []
    for path in sorted((out_dir / EPISODES).glob("*.parquet")):
        table = pq.read_table(path)
        lists = [f.name for f in table.schema if pa.types.is_fixed_size_list(f.type)]
        frame = table.drop_columns(lists).to_pandas()
        for column in set(keep) & set(lists):
            frame[column] = list(list_rows(table, column)[0])
        frames.append(frame.assign(**measure(table)))
    if not frames:
        raise FileNotFoundError(f"{out_dir / EPISODES}: no shard files")
    frame = pd.concat(frames, ignore_index=True)
    return frame.sort_values("episode_id", kind="stable").reset_index(drop=True)


def list_rows(table: pa.Table, column: str) -> tuple[np.ndarray, np.ndarray]:
    """A column of equal-length lists as an (n, k) array, NaN (False for flags) in its null
    rows, and whether each row is valid (n,)."""
    array = table[column].combine_chunks()
    valid = ~array.is_null().to_numpy(zero_copy_only=False)
    values = array.flatten().to_numpy(zero_copy_only=False)
    fixed = getattr(array.type, "list_size", None)  # a pandas column comes back as a list<>
    width = fixed if fixed is not None else len(values) // max(int(valid.sum()), 1)
    rows = np.full((len(array), width), False if values.dtype == bool else np.nan, dtype=values.dtype)
    rows[valid] = values.reshape(-1, width)
    return rows, valid


def read_episodes_table(out_dir: Path, schema: pa.Schema | None = None) -> pd.DataFrame:
    """Every episode of a campaign as written, sorted by ``episode_id`` (a two-arm campaign's,
    which has no single-arm ``force``).

    Raises:
        DatasetSchemaError: a file does not match ``schema`` (when given).
    """
    if schema is not None:
        schemas.check_dataset(out_dir / EPISODES, schema)
    frame = pd.read_parquet(out_dir / EPISODES)
    return frame.sort_values("episode_id", kind="stable").reset_index(drop=True)


_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def episode_forces(frame: pd.DataFrame) -> np.ndarray:
    """The force of each episode [N], (n, 3), world frame: its ``force`` column, or for an
    episode without one (written before it existed, always along an axis) ``force_n`` along
    ``axis``."""
    forces = np.full((len(frame), 3), np.nan)
    if "force" in frame:
        known = frame["force"].notna().to_numpy()
        if known.any():
            forces[known] = np.stack(frame.loc[known, "force"].to_numpy())
    else:
        known = np.zeros(len(frame), dtype=bool)
    for axis, k in _AXIS_INDEX.items():
        rows = ~known & (frame["axis"] == axis).to_numpy()
        forces[rows] = 0.0
        forces[rows, k] = frame.loc[rows, "force_n"].to_numpy()
    return forces


def read_traces(out_dir: Path, columns: list[str] | None = None) -> pd.DataFrame:
    """Every recorded sample of a campaign, sorted by episode then time (``columns``, or all).

    Raises:
        DatasetSchemaError: a file lacks a column read, or holds it with another type than
            :func:`harness.campaign.schemas.traces_schema` declares.
    """
    declared = schemas.traces_schema()
    wanted = declared.names if columns is None else [c for c in columns if c in declared.names]
    schemas.check_dataset(out_dir / TRACES, pa.schema([declared.field(c) for c in wanted]))
    frame = pd.read_parquet(out_dir / TRACES, columns=columns)
    return frame.sort_values(["episode_id", "t"], kind="stable").reset_index(drop=True)


def trace_error_blocks(
    out_dir: Path, episode_ids: np.ndarray, max_values: int = 4_000_000
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The traces' ``err`` of the given episodes, a block of sample times at a time.

    Memory and time stay linear in the traces read, whatever the campaign's size: the traces
    are read once, a shard file at a time, into an anonymous scratch file laid out sample time
    by sample time (4 bytes per episode and sample, in the system's temporary directory), and
    each block is one contiguous read of it, of at most about ``max_values`` values.

    Args:
        out_dir: the campaign's output directory.
        episode_ids: the episodes to read, sorted.
        max_values: values per block.

    Yields:
        (times (k,) [s], err (len(episode_ids), k) [m]) with rows in ``episode_ids`` order.

    Raises:
        ValueError: an episode has other sample times than the others, or none.
    """
    files = sorted((out_dir / TRACES).glob("*.parquet"))
    n = len(episode_ids)
    if n == 0 or not files:
        return
    missing = f"traces of {out_dir} miss samples: every episode must have the same samples"
    times: np.ndarray | None = None
    seen = np.zeros(n, dtype=bool)
    with tempfile.TemporaryFile(prefix="trace-errors-", buffering=0) as scratch:
        fd = scratch.fileno()
        for path in files:
            table = pq.read_table(path, columns=["episode_id", "t", "err"])
            # Membership by bisection: an Arrow `isin` rebuilds its hash set of every wanted
            # episode for each file, quadratic in the campaign's size.
            ids = table["episode_id"].to_numpy()
            at = np.minimum(np.searchsorted(episode_ids, ids), n - 1)
            table = table.filter(pa.array(episode_ids[at] == ids))
            if table.num_rows == 0:
                continue
            table = table.sort_by([("episode_id", "ascending"), ("t", "ascending")])
            ids = table["episode_id"].to_numpy()
            shard_ids, first = np.unique(ids, return_index=True)
            t = table["t"].to_numpy()
            if times is None:
                times = t[: first[1] if len(first) > 1 else len(t)]
            shape = (len(shard_ids), len(times))
            if len(t) != shape[0] * shape[1] or (t.reshape(shape) != times).any():
                raise ValueError(missing)
            rows = np.searchsorted(episode_ids, shard_ids)
            if seen[rows].any():
                raise ValueError(f"traces of {out_dir} hold an episode twice ({path.name})")
            seen[rows] = True
            by_time = np.ascontiguousarray(table["err"].to_numpy().astype(np.float32).reshape(shape).T)
            # One write per sample time and run of consecutive rows (a shard's episodes are one).
            for run in np.split(np.arange(len(rows)), np.flatnonzero(np.diff(rows) != 1) + 1):
                for k in range(len(times)):
                    os.pwrite(fd, by_time[k, run].tobytes(), (k * n + int(rows[run[0]])) * 4)
        if times is None or not seen.all():
            raise ValueError(missing)
        per_block = max(1, max_values // n)
        for start in range(0, len(times), per_block):
            block = times[start : start + per_block]
            values = _pread_all(fd, len(block) * n * 4, start * n * 4)
            yield block, np.frombuffer(values, dtype=np.float32).reshape(len(block), n).T


def _pread_all(fd: int, size: int, offset: int) -> bytes:
    """``size`` bytes of file ``fd`` from ``offset`` (os.pread may return fewer at once)."""
    parts = []
    while size > 0:
        part = os.pread(fd, size, offset)
        if not part:
            raise OSError(f"scratch file ended {size} bytes early")
        parts.append(part)
        size -= len(part)
        offset += len(part)
    return b"".join(parts)


def column_matrix(frame: pd.DataFrame, column: str) -> np.ndarray:
    """A column of fixed-size float lists as an (n, k) array."""
    return np.stack(frame[column].to_numpy()) if len(frame) else np.zeros((0, 0))
