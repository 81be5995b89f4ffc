"""The declared Arrow schema of every dataset a campaign writes, and their checks on write and read.

A schema is a function of what varies between campaigns: the robot's joint count ``n``, the
controllers' names (``status_<controller>``), the arms' joint counts (one ``_<i>`` column per
arm). Its fields carry, in their metadata (written into every file), a ``unit`` (empty for
labels and counts, ``1`` for ratios) and a short ``description`` in the words of
``results/README.md``, whose column tables ``tests/test_schemas.py`` checks against the declared
names both ways.

The builders make their tables with :func:`table` or :func:`table_from_frame`: a missing, extra,
reordered or mistyped column is then an error when the table is made, in the test suite, rather
than a silent drift. Readers call :func:`check_file` or :func:`check_dataset`, which read the
Parquet footers only: a column missing or of another type is refused with one line
(:class:`~harness.errors.DatasetSchemaError`) naming the file and the column. Columns the
schema does not declare (written by a newer version) are read, not refused.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from harness.errors import DatasetSchemaError

F64, F32, I32, I64, BOOL = pa.float64(), pa.float32(), pa.int32(), pa.int64(), pa.bool_()
STR = pa.string()
LSTR = pa.large_string()  # the string columns of the tables made from pandas frames
_STRINGS = (STR, LSTR)
AXES = ("x", "y", "z")
QUANTILES = ("p05", "q25", "median", "q75", "p95")
# What the robot's conditioning at a configuration adds to configs.parquet
# (harness.prediction.dynamics.Conditioning), in its order.
CONDITIONING = ("jacobian_sigma_min", "jacobian_sigma_min_6d", "lambda_condition", "limit_distance")


def vec(k: int) -> pa.DataType:
    """A column of ``k`` floats per row."""
    return pa.list_(F64, k)


def flags(k: int) -> pa.DataType:
    """A column of ``k`` booleans per row."""
    return pa.list_(BOOL, k)


# Every column's unit and description, by name; an arm's columns under ``_<i>``, a controller's
# under ``<controller>``, as results/README.md writes them.
COLUMNS: dict[str, tuple[str, str]] = {
    "episode_id": ("", "campaign-wide episode id"),
    "config_id": ("", "the configuration's id"),
    "config_name": ("", "the configuration's name"),
    "controller": ("", "the controller's name"),
    "axis": ("", "force axis: x, y, z, or for a box's forces vertex or interior"),
    "force_n": ("N", "signed force magnitude applied to the robot; for a box force its norm"),
    "force": ("N", "the force applied to the robot at the tool point, world frame"),
    "status": ("", "ok, self_collision, joint_limit, unstable, not_settled or qp_failed"),
    "q_star": ("rad", "the commanded configuration q*"),
    "q_final": ("rad", "the joints at the end of the force phase"),
    "dev_sim": ("m", "the simulated displacement from the pose just before the step"),
    "dev_pred_online": ("m", "the prediction with H at q_final"),
    "dev_pred_apriori": ("m", "the prediction with H at q_star"),
    "err_online": ("m", "online prediction's norm minus the simulated one"),
    "err_apriori": ("m", "a-priori prediction's norm minus the simulated one"),
    "settle_spread": ("m", "tool-position spread over the settle window"),
    "force_s": ("s", "how long the force acted"),
    "settle_spread_rad": ("rad", "the largest joint range over the settle window"),
    "settle_drift": ("m", "the tool's least-squares drift over the settle window"),
    "dev_fixed": ("m", "the displacement at the end of the shortest force phase"),
    "dev_pred_fixed": ("m", "the prediction with H at the configuration then"),
    "q_pred": ("rad", "the exact prediction's rest configuration"),
    "dev_pred_exact": ("m", "the exact prediction fk(q_pred) - fk(q_star)"),
    "err_exact": ("m", "exact prediction's norm minus the simulated one"),
    "rot_sim": ("rad", "the simulated rotation over the step, rotation vector, world frame"),
    "rot_pred_exact": ("rad", "the exact prediction's rotation"),
    "pred_status": ("", "ok or predict_failed; null when not predicted"),
    "pred_joint_limit": ("", "the predicted rest lies outside the joint range"),
    "pred_stable": ("", "the closed loop linearised at the predicted rest is stable"),
    "pred_residual": ("N·m", "the largest torque residual at the predicted rest"),
    "pred_iterations": ("", "Newton steps of the exact prediction"),
    "pred_time_constant": ("s", "the slowest mode's time constant at the predicted rest"),
    "limit_active": ("", "which joints the static state has at a limit"),
    "pred_limit_active": ("", "which joints the a-priori limit-aware prediction locks"),
    "dev_pred_limits": ("m", "the limit-aware prediction a priori"),
    "err_limits": ("m", "its norm minus the simulated one"),
    "dev_pred_limits_online": ("m", "the limit-aware prediction with the simulated lock set"),
    "err_limits_online": ("m", "its norm minus the simulated one"),
    "dev_pred_limits_linear": ("m", "the linear limit-aware prediction a priori"),
    "err_limits_linear": ("m", "its norm minus the simulated one"),
    # traces
    "t": ("s", "time from the force onset"),
    "dev_sim_{x,y,z}": ("m", "the simulated deviation"),
    "dev_pred_{x,y,z}": ("m", "the online prediction H(q(t)) f(t)"),
    "err": ("m", "predicted minus simulated norm"),
    # configs
    "exclusion": ("", "self_collision or null"),
    "jacobian_sigma_min": ("m/rad", "the tool Jacobian's smallest singular value, position rows"),
    "jacobian_sigma_min_6d": ("1", "the whole tool Jacobian's smallest singular value"),
    "lambda_condition": ("1", "the condition number of the task-space inertia"),
    "limit_distance": ("rad", "the smallest distance of a joint to its limit"),
    "status_<controller>": ("", "ok or the configuration's first failing episode's status"),
    "name": ("", "the configuration's name"),
    "kind": ("", "named or random"),
    "interface_pose": ("m, rad", "the interface's pose, position and rotation vector"),
    "object_pose": ("m, rad", "the object's pose, position and rotation vector"),
    # profile
    "sign": ("", "the force's sign"),
    "n": ("", "episodes (or repetitions) counted"),
    "p05": ("m", "5th percentile"),
    "q25": ("m", "first quartile"),
    "median": ("m", "median"),
    "q75": ("m", "third quartile"),
    "p95": ("m", "95th percentile"),
    "variant": ("", "the gain variant (<plant>:<variant> beside the ideal plant in a profile)"),
    # polytopes
    "kept": ("", "every episode of the configuration ok"),
    "n_episodes": ("", "box episodes that ended ok"),
    "volume_apriori": ("m³", "the a-priori polytope's volume"),
    "max_dev_apriori": ("m", "the a-priori polytope's largest deviation"),
    "vertices_apriori": ("m", "8 vertices x xyz of the a-priori polytope"),
    "inside_apriori": ("1", "fraction of ok box deviations inside the a-priori polytope"),
    "inside_online": ("1", "fraction of ok box deviations inside the online polytope"),
    "max_signed_distance_apriori": ("m", "largest signed distance to the a-priori polytope"),
    "max_signed_distance_online": ("m", "largest signed distance to the online polytope"),
    "max_vertex_error_online": ("m", "largest vertex error, online"),
    "max_vertex_error_apriori": ("m", "largest vertex error, a priori"),
    "scale_apriori": ("1", "the a-priori polytope's gauge of the deviations"),
    "signed_distances_apriori": ("m", "one per box force, NaN where not ok"),
    "signed_distances_online": ("m", "one per box force, NaN where not ok"),
    # table1
    "config": ("", "1-based configuration of [sampling] configurations"),
    "dev_norm_mean": ("m", "mean measured deviation norm"),
    "dev_norm_std": ("m", "its sample standard deviation"),
    "pred_norm": ("m", "mean predicted deviation norm"),
    "pred_norm_std": ("m", "its sample standard deviation"),
    "dev_fixed_norm_mean": ("m", "mean deviation norm at the end of the shortest force phase"),
    "pred_fixed_norm": ("m", "mean prediction then"),
    "err_fixed": ("m", "pred_fixed_norm - dev_fixed_norm_mean"),
    # sweep
    "order": ("", "the point's position in the sweep"),
    "point": ("", "the point's name"),
    "entry": ("", "the sweep key"),
    "label": ("", "its value"),
    "kept_configs": ("", "kept configurations"),
    "iqr": ("m", "interquartile range"),
    "abs_p95": ("m", "95th percentile of the absolute error"),
    "dev_median": ("m", "median deviation norm"),
    # two and N arms
    "plant": ("", "scenario or ideal"),
    "kp_<i>": ("1/s²", "arm i's scalar gain"),
    "compensation": ("", "none, paper or adjoint"),
    "compensation_split": ("", "stiffness, equal, or empty"),
    "compensation_at": ("", "q_star, loaded, or empty"),
    "wrench": ("N, N·m", "the load at the hook, world axes"),
    "kp_matrix_<i>": ("1/s²", "arm i's K_Px, row-major; NaN for a controller without one"),
    "q_star_<i>": ("rad", "arm i's joints at q*"),
    "q_final_<i>": ("rad", "arm i's joints at the static state"),
    "q_before_<i>": ("rad", "arm i's joints just before the load step"),
    "dev_sim_tcp_mean": ("m", "the tool points' mean displacement"),
    "dev_sim_tcp_<i>": ("m", "arm i's tool point's displacement"),
    "dev_pred_eq22": ("m", "eq. 22 online"),
    "err_eq22": ("m", "its norm minus the simulated one"),
    "err_eq22_vector": ("m", "norm of its difference to the simulated one"),
    "dev_pred_eq22_apriori": ("m", "eq. 22 a priori"),
    "err_eq22_apriori": ("m", "its norm minus the simulated one"),
    "dev_pred_6d": ("m", "the 6-D prediction online"),
    "rot_pred_6d": ("rad", "its rotation"),
    "err_6d": ("m", "its norm minus the simulated one"),
    "err_6d_vector": ("m", "norm of its difference to the simulated one"),
    "dev_pred_6d_first_order": ("m", "the 6-D prediction to first order"),
    "err_6d_first_order": ("m", "its norm minus the simulated one"),
    "dev_pred_6d_apriori": ("m", "the 6-D prediction a priori"),
    "err_6d_apriori": ("m", "its norm minus the simulated one"),
    "dev_pred_6d_tcp_mean": ("m", "the 6-D prediction of the tool points' mean"),
    "load_share_sim_<i>": ("N", "arm i's share of the load from its joint torques"),
    "load_share_pred_<i>": ("N", "arm i's predicted share, online"),
    "load_share_weld_<i>": ("N", "arm i's share from the weld's force on it"),
    "load_share_pred_<i>_apriori": ("N", "arm i's predicted share at q*"),
    "weld_residual_m": ("m", "the welds' largest position residual at the static state"),
    "weld_residual_rad": ("rad", "the welds' largest rotation residual at the static state"),
    "weld_residual_hold_m": ("m", "the welds' largest position residual just before the load"),
    "weld_hook_shift_m": ("m", "a bound on what the welds' give moves the hook"),
    "max_pole_real": ("1/s", "the largest real part of the closed chain's poles at q*"),
    "hold_spread": ("m", "the hook's spread over the settle window before the load"),
    # a recording's own (docs/recordings.md)
    "t_onset": ("s", "the step's onset"),
    "t_release": ("s", "the step's release"),
    "nominal_n": ("N", "the step's nominal force"),
    "q_before": ("rad", "the rest's mean configuration"),
    "dev_se": ("m", "the standard error of the measured deviation from the windows' noise"),
    "dev_after": ("m", "the release window's mean minus the rest's"),
    "force_std": ("N", "the force's standard deviation over the plateau"),
    "rest_drift": ("m", "the tool's drift over the rest window"),
    "bias": ("N, N·m", "the sensor's bias, sensor frame"),
    "dev_twin": ("m", "the digital twin's deviation"),
    "twin_status": ("", "the twin's episode status"),
    "err_twin": ("m", "the twin's deviation norm minus the measured one"),
    "twin_gap": ("m", "norm of the twin's deviation minus the measured one"),
}
# Each arm's conditioning, as a single arm's.
COLUMNS |= {
    f"{c}_<i>": (COLUMNS[c][0], "arm i's " + COLUMNS[c][1].removeprefix("the ")) for c in CONDITIONING
}
# Columns a reader rebuilds where an older dataset lacks them (see store.read_episodes), and
# from what: their absence is not a mismatch.
REBUILT_ON_READ = {"force": "axis and force_n"}
_ARM_INDEX = re.compile(r"_\d+(?=_|$)")


def documented_name(name: str) -> str:
    """The name under which :data:`COLUMNS` (and ``results/README.md``) documents a column:
    an arm's ``_<i>``, a controller's ``status_<controller>``, a trace axis's ``{x,y,z}``."""
    if name.startswith("status_"):
        return "status_<controller>"
    for axis in AXES:
        for prefix in ("dev_sim_", "dev_pred_"):
            if name == f"{prefix}{axis}":
                return prefix + "{x,y,z}"
    if name in COLUMNS:
        return name
    return _ARM_INDEX.sub("_<i>", name)


def _schema(columns: Iterable[tuple[str, pa.DataType]]) -> pa.Schema:
    fields = []
    for name, dtype in columns:
        unit, description = COLUMNS[documented_name(name)]
        metadata = {"unit": unit, "description": description}
        if name in REBUILT_ON_READ:
            metadata["rebuilt_from"] = REBUILT_ON_READ[name]
        fields.append(pa.field(name, dtype, metadata=metadata))
    return pa.schema(fields)


def _arms(n_arms: int) -> range:
    return range(1, n_arms + 1)


def episodes_schema(n: int) -> pa.Schema:
    """A single-arm campaign's ``episodes/``, for a robot of ``n`` joints."""
    v3 = vec(3)
    return _schema(
        [("episode_id", I64), ("config_id", I32), ("controller", STR), ("axis", STR), ("force_n", F64)]
        + [("force", v3), ("status", STR), ("q_star", vec(n)), ("q_final", vec(n)), ("dev_sim", v3)]
        + [("dev_pred_online", v3), ("dev_pred_apriori", v3), ("err_online", F64), ("err_apriori", F64)]
        + [("settle_spread", F64), ("force_s", F64), ("settle_spread_rad", F64), ("settle_drift", F64)]
        + [("dev_fixed", v3), ("dev_pred_fixed", v3)]
        + [("q_pred", vec(n)), ("dev_pred_exact", v3), ("err_exact", F64), ("rot_sim", v3)]
        + [("rot_pred_exact", v3), ("pred_status", STR), ("pred_joint_limit", BOOL), ("pred_stable", BOOL)]
        + [("pred_residual", F64), ("pred_iterations", I32), ("pred_time_constant", F64)]
        + [("limit_active", flags(n)), ("pred_limit_active", flags(n))]
        + [
            (c, t)
            for s in ("", "_online", "_linear")
            for c, t in ((f"dev_pred_limits{s}", v3), (f"err_limits{s}", F64))
        ]
    )


def recording_episodes_schema(n: int, twin: bool) -> pa.Schema:
    """A recording's ``episodes/``: a single-arm campaign's columns, then the recording's own,
    and with a replay (``twin``) the digital twin's (docs/recordings.md)."""
    own = [("t_onset", F64), ("t_release", F64), ("nominal_n", F64), ("q_before", vec(n))]
    own += [("dev_se", F64), ("dev_after", vec(3)), ("force_std", F64), ("rest_drift", F64), ("bias", vec(6))]
    replay = [("dev_twin", vec(3)), ("twin_status", STR), ("err_twin", F64), ("twin_gap", F64)]
    return pa.schema([*episodes_schema(n), *_schema(own + (replay if twin else []))])


def traces_schema() -> pa.Schema:
    """Every campaign kind's ``traces/``."""
    axes = [(f"dev_{w}_{a}", F32) for w in ("sim", "pred") for a in AXES]
    return _schema([("episode_id", I64), ("t", F32), *axes, ("err", F32)])


def configs_schema(n: int, controllers: Sequence[str]) -> pa.Schema:
    """A single-arm campaign's ``configs.parquet``: ``n`` joints, a status per controller."""
    return _schema(
        [("config_id", I32), ("q_star", vec(n)), ("exclusion", STR)]
        + [(c, F64) for c in CONDITIONING]
        + [(f"status_{c}", STR) for c in controllers]
    )


def profile_schema() -> pa.Schema:
    """A single-arm campaign's ``profile.parquet``."""
    return _schema([("controller", LSTR), ("axis", LSTR), ("sign", I64), *_profile_figures()])


def variants_profile_schema() -> pa.Schema:
    """A two-arm or N-arm campaign's ``profile.parquet``, per ``variant``."""
    return _schema([("variant", LSTR), *_profile_figures()])


def _profile_figures() -> list[tuple[str, pa.DataType]]:
    return [("t", F32), ("n", I64), *((q, F64) for q in QUANTILES)]


def polytopes_schema(box_forces: int) -> pa.Schema:
    """``polytopes.parquet``, for ``box_forces`` forces of the box (8 vertices and the interior)."""
    return _schema(
        [("config_id", I32), ("controller", STR), ("kept", BOOL), ("n_episodes", I32)]
        + [("volume_apriori", F64), ("max_dev_apriori", F64), ("vertices_apriori", vec(24))]
        + [(c, F64) for c in ("inside_apriori", "inside_online", "max_signed_distance_apriori")]
        + [(c, F64) for c in ("max_signed_distance_online", "max_vertex_error_online")]
        + [("max_vertex_error_apriori", F64), ("scale_apriori", F64)]
        + [(f"signed_distances_{w}", vec(box_forces)) for w in ("apriori", "online")]
    )


def table1_schema() -> pa.Schema:
    """``table1.parquet`` (a campaign's with explicit configurations, or a recording's)."""
    figures = ("dev_norm_mean", "dev_norm_std", "pred_norm", "pred_norm_std", "err")
    return _schema(
        [("controller", LSTR), ("config", I64), ("axis", LSTR), ("force_n", F64), ("n", I64)]
        + [(c, F64) for c in (*figures, "dev_fixed_norm_mean", "pred_fixed_norm", "err_fixed")]
    )


def sweep_schema() -> pa.Schema:
    """A sweep's ``sweep.parquet``."""
    labels = [(c, LSTR) for c in ("point", "entry", "label", "controller")]
    figures = [(c, F64) for c in (*QUANTILES, "iqr", "abs_p95", "dev_median")]
    return _schema([("order", I64), *labels, ("kept_configs", I64), ("n", I64), *figures])


def two_arm_episodes_schema(nv: int) -> pa.Schema:
    """A two-arm campaign's ``episodes/``, for arms of ``nv`` joints each."""
    v3 = vec(3)
    settings = [("config_name", STR), ("controller", STR), ("variant", STR), ("kp_1", F64), ("kp_2", F64)]
    settings += [("compensation", STR), ("compensation_at", STR), ("status", STR), ("wrench", vec(6))]
    joints = [(f"{q}_{i}", vec(nv)) for q in ("q_star", "q_final", "q_before") for i in _arms(2)]
    shares = [("load_share_sim_1", v3), ("load_share_pred_1", v3), ("load_share_sim_2", v3)]
    shares += [("load_share_pred_2", v3), ("load_share_pred_1_apriori", v3)]
    return _schema(
        [("episode_id", I64), ("config_id", I32), *settings]
        + [(f"kp_matrix_{i}", vec(36)) for i in _arms(2)]
        + joints
        + [("dev_sim", v3), ("dev_sim_tcp_mean", v3), ("dev_sim_tcp_1", v3), ("dev_sim_tcp_2", v3)]
        + _chain_predictions(rotation=False)
        + shares
        + _chain_figures()
    )


def arms_episodes_schema(nvs: Sequence[int]) -> pa.Schema:
    """An N-arm campaign's ``episodes/``, for arms of ``nvs`` joints (one per arm)."""
    v3, arms = vec(3), _arms(len(nvs))
    joints = [(f"{q}_{i}", vec(nvs[i - 1])) for q in ("q_star", "q_final", "q_before") for i in arms]
    kinds = (("sim", ""), ("pred", ""), ("weld", ""), ("pred", "_apriori"))
    shares = [(f"load_share_{w}_{i}{s}", v3) for i in arms for w, s in kinds]
    identity = [("episode_id", I64), ("config_id", I32), ("config_name", STR), ("plant", STR)]
    settings = [("controller", STR), ("variant", STR), *((f"kp_{i}", F64) for i in arms)]
    settings += [(f"kp_matrix_{i}", vec(36)) for i in arms]
    state = [("status", STR), ("wrench", vec(6)), *joints, ("dev_sim", v3), ("rot_sim", v3)]
    state += [("dev_sim_tcp_mean", v3), *((f"dev_sim_tcp_{i}", v3) for i in arms)]
    compensation = [("compensation", STR), ("compensation_split", STR), ("compensation_at", STR)]
    return _schema(
        [
            *identity,
            *settings,
            *state,
            *_chain_predictions(rotation=True),
            *shares,
            *_chain_figures(),
            *compensation,
        ]
    )


def _chain_predictions(rotation: bool) -> list[tuple[str, pa.DataType]]:
    v3 = vec(3)
    return (
        [("dev_pred_eq22", v3), ("err_eq22", F64), ("err_eq22_vector", F64)]
        + [("dev_pred_eq22_apriori", v3), ("err_eq22_apriori", F64), ("dev_pred_6d", v3)]
        + ([("rot_pred_6d", v3)] if rotation else [])
        + [("err_6d", F64), ("err_6d_vector", F64), ("dev_pred_6d_first_order", v3)]
        + [("err_6d_first_order", F64), ("dev_pred_6d_apriori", v3), ("err_6d_apriori", F64)]
        + [("dev_pred_6d_tcp_mean", v3)]
    )


def _chain_figures() -> list[tuple[str, pa.DataType]]:
    welds = ("weld_residual_m", "weld_residual_rad", "weld_residual_hold_m", "weld_hook_shift_m")
    return [(c, F64) for c in (*welds, "max_pole_real", "settle_spread", "hold_spread", "force_s")]


def chain_configs_schema(nvs: Sequence[int], pose: str) -> pa.Schema:
    """A two-arm (``pose`` = ``interface_pose``) or N-arm (``object_pose``) campaign's
    ``configs.parquet``, for arms of ``nvs`` joints."""
    arms = _arms(len(nvs))
    return _schema(
        [("config_id", I32), ("name", STR), ("kind", STR), (pose, vec(6))]
        + [(f"q_star_{i}", vec(nvs[i - 1])) for i in arms]
        + [("exclusion", STR)]
        + [(f"{c}_{i}", F64) for i in arms for c in CONDITIONING]
    )


def table(columns: Mapping[str, pa.Array], schema: pa.Schema) -> pa.Table:
    """The table of ``columns`` under ``schema``: the same names in the same order, each of the
    declared type (an all-null column of no type takes the declared one).

    Raises:
        ValueError: a column is missing, extra, out of order or of another type.
    """
    names = list(columns)
    if names != schema.names:
        missing = [n for n in schema.names if n not in columns]
        extra = [n for n in names if n not in schema.names]
        raise ValueError(
            f"columns differ from the declared schema: missing {missing}, not declared {extra}"
            + ("" if missing or extra else ", or in another order")
        )
    arrays = []
    for field in schema:
        array = columns[field.name]
        if not isinstance(array, pa.Array | pa.ChunkedArray):
            array = pa.array(array)
        if array.type == pa.null():
            array = array.cast(field.type)
        if not array.type.equals(field.type):
            raise ValueError(f"column {field.name} is {array.type}, declared {field.type}")
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=schema)


def table_from_frame(frame: pd.DataFrame, schema: pa.Schema) -> pa.Table:
    """A pandas frame as a table under ``schema`` (:func:`table`'s checks), its pandas metadata
    kept. A string column takes the declared width: pandas, not the builder, chooses between
    ``string`` and ``large_string`` (by the column's dtype, ``object`` or ``str``)."""
    converted = pa.Table.from_pandas(frame, preserve_index=False)
    columns = dict(zip(converted.column_names, converted.columns, strict=True))
    for name, column in columns.items():
        declared = schema.field(name).type if name in schema.names else None
        if declared in _STRINGS and column.type in _STRINGS:
            columns[name] = column.cast(declared)
    built = table(columns, schema)
    return built.replace_schema_metadata(converted.schema.metadata)


def _same_kind(actual: pa.DataType, declared: pa.DataType) -> bool:
    """Whether a column of type ``actual`` reads as ``declared``: the same type (list element
    names aside), either string width, or null (a column of nulls only)."""
    return actual.equals(declared) or (actual in _STRINGS and declared in _STRINGS) or actual == pa.null()


def mismatch(actual: pa.Schema, declared: pa.Schema) -> str | None:
    """The first column of ``declared`` that ``actual`` lacks or holds with another type, or
    None. A column a reader rebuilds (:data:`REBUILT_ON_READ`) may be absent; columns
    ``declared`` does not have (a newer version's) are ignored."""
    for field in declared:
        index = actual.get_field_index(field.name)
        if index < 0:
            if b"rebuilt_from" not in (field.metadata or {}):
                return f"lacks column '{field.name}' ({field.type})"
            continue
        found = actual.field(index).type
        if not _same_kind(found, field.type):
            return f"column '{field.name}' is {found}, not {field.type}"
    return None


def check_file(path: Path, declared: pa.Schema) -> None:
    """Refuse a Parquet file whose columns do not match ``declared`` (:func:`mismatch`), from its
    footer only.

    Raises:
        DatasetSchemaError: one line naming the file and the column; also for a file that cannot
            be read as Parquet.
    """
    try:
        actual = pq.read_schema(path)
    except (OSError, pa.ArrowException) as exc:
        raise DatasetSchemaError(f"{path}: cannot be read as Parquet ({exc.__class__.__name__})") from None
    problem = mismatch(actual, declared)
    if problem is not None:
        raise DatasetSchemaError(f"{path}: {problem}; is it this campaign's file, written by this harness?")


def check_dataset(folder: Path, declared: pa.Schema) -> None:
    """:func:`check_file` on every Parquet file of a dataset folder (``episodes/``, ``traces/``)."""
    for path in sorted(folder.glob("*.parquet")):
        check_file(path, declared)
