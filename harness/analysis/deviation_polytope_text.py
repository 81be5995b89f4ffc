"""``deviation-polytope``'s output: one JSON object, or a report for people (lengths in mm,
forces in N), of :func:`harness.analysis.deviation_polytope.analyse`'s results."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from controllers.base import JOINT, TASK, Gain
from harness.analysis.deviation_polytope import AXES, ControllerAnalysis, Request


def to_json(request: Request, analyses: list[ControllerAnalysis]) -> dict[str, Any]:
    """The JSON object of the command: one controller's keys, or ``controllers`` for ``all``."""
    objects = {a.name: _analysis_json(request, a) for a in analyses}
    if len(analyses) == 1:
        return next(iter(objects.values()))
    common = {
        key: value
        for key, value in next(iter(objects.values())).items()
        if key in ("robot", "q", "force_box", "torque_box")
    }
    return {**common, "controllers": objects}


def _analysis_json(request: Request, a: ControllerAnalysis) -> dict[str, Any]:
    s = a.summary
    box = request.load_box
    mask = a.polytope.is_vertex[0]
    obj: dict[str, Any] = {
        "controller": a.name,
        "robot": request.scenario.robot.name,
        "q": request.q.tolist(),
        "force_box": box.hi[:3].tolist(),
        "torque_box": box.hi[3:].tolist() if box.dim == 6 else None,
        "kp": _stiffness_values(request, a),
        "vertices": s.vertices.tolist(),
        "vertex_forces": s.vertex_inputs.tolist(),
        "volume": s.volume,
        "max_deviation": s.max_deviation,
        "max_direction": s.max_direction.tolist(),
        "max_vertex": s.max_vertex.tolist(),
        "vertex_deviations": {k: np.asarray(v)[mask].tolist() for k, v in a.vertex_deviations.items()},
        "units": {"vertices": "m", "volume": "m³", "max_deviation": "m", "forces": "N", "torques": "N·m"},
    }
    if a.admissible is not None:
        assert request.max_deviation is not None
        obj["max_deviation_box"] = request.max_deviation.hi.tolist()
        obj["admissible_force_vertices"] = a.admissible.vertices(0).tolist()
        obj["max_admissible_force"] = a.max_admissible_force.tolist()  # type: ignore[union-attr]
    if a.tuned is not None:
        assert request.tolerance is not None
        obj["gains"] = [float(v) for v in a.tuned.kp]
        obj["tolerance"] = request.tolerance.hi.tolist()
        obj["margin"] = request.margin
        obj["held"] = list(a.tuned.held)
    if a.simulation is not None:
        sim = a.simulation
        ok = mask & np.array([status == "ok" for status in sim.status])
        obj["simulation"] = {
            "status": [sim.status[i] for i in np.flatnonzero(mask)],
            "worst_deviation": np.abs(sim.dev_sim[ok]).max(axis=0).tolist() if ok.any() else None,
            "max_change_of_H": sim.h_change[ok].max(axis=0).tolist() if ok.any() else None,
        }
    return obj


_W = 11  # characters per number of the vertex table


def _cell(title: str, numbers: int) -> str:
    return f"{title:>{_W * numbers}}"


def to_text(request: Request, analyses: list[ControllerAnalysis]) -> str:
    """The command's report for people: lengths in mm, forces in N."""
    box = request.load_box
    q = ", ".join(f"{v:g}" for v in request.q)
    load = f"forces within ±[{', '.join(f'{v:g}' for v in box.hi[:3])}] N"
    if box.dim == 6:
        load += f", torques within ±[{', '.join(f'{v:g}' for v in box.hi[3:])}] N·m"
    lines = [f"{request.scenario.robot.name} at q = [{q}] rad; {load} (world axes, at the tool point)"]
    for a in analyses:
        lines += ["", *_controller_text(request, a)]
    return "\n".join(lines)


def _stiffness(request: Request, a: ControllerAnalysis) -> tuple[Gain, ...]:
    spec = next(s for s in request.scenario.controllers if s.name == a.name)
    return spec.controller_class().stiffness_gains()


def _stiffness_values(request: Request, a: ControllerAnalysis) -> list[float]:
    """The controller's stiffness gains in force, one after the other (its kp, for a built-in)."""
    if a.tuned is not None:
        return [float(v) for v in a.tuned.kp]
    spec = next(s for s in request.scenario.controllers if s.name == a.name)
    controller = dataclasses.replace(spec, gains=tuple(a.gains.items())).build()
    return [float(v) for g in _stiffness(request, a) for v in np.ravel(getattr(controller, g.name))]


def _controller_text(request: Request, a: ControllerAnalysis) -> list[str]:
    s = a.summary
    P = a.polytope
    stiffness = _stiffness(request, a)
    title = " ".join(g.name for g in stiffness) or "no stiffness gain"
    unit = f" [{'; '.join(g.unit for g in stiffness)}]" if stiffness else ""
    values = ", ".join(f"{v:.6g}" for v in _stiffness_values(request, a))
    lines = [f"== {a.name}: {title} {values}{unit}"]
    if a.tuned is not None:
        assert request.tolerance is not None
        tol = ", ".join(f"{v * 1e3:g}" for v in request.tolerance.hi)
        margin = (
            f", margin {request.margin:g} (polytope scaled by {1 + request.margin:g})"
            if request.margin
            else ""
        )
        lines.append(f"gains for a tolerance of ±[{tol}] mm{margin}: the smallest {title} above")
        if a.tuned.held:
            several = len(a.tuned.held) > 1
            kinds = {g.kind for g in stiffness}
            if kinds == {JOINT}:
                what = "joints" if several else "joint"
            elif kinds == {TASK}:
                what = "task axes" if several else "task axis"
            else:
                what = "gain values" if several else "gain value"
            held = ", ".join(str(i + 1) for i in a.tuned.held)
            verb = "keep their gains" if several else "keeps its gain"
            them = "them" if several else "it"
            lines.append(f"  ({what} {held} {verb}: the position tolerance leaves {them} free)")
    lines += [
        f"deviation polytope (eq. 19): {s.n_vertices} vertices, {int(P.facet_valid[0].sum())} facets",
        f"  volume {s.volume:.4g} m³",
        f"  largest deviation {s.max_deviation * 1e3:.4g} mm along "
        f"[{', '.join(f'{v:+.4f}' for v in s.max_direction)}]",
    ]
    mask = P.is_vertex[0]
    inputs = P.box.vertices()[mask]
    names = list(a.vertex_deviations)
    head = "  " + _cell("force [N]", 3)
    if P.box.dim == 6:
        head += "  " + _cell("torque [N·m]", 3)
    head += "".join("  " + _cell(f"{name} [mm]", 3) for name in names)
    lines.append(head)
    for row, v in enumerate(np.flatnonzero(mask)):
        cells = "  " + "".join(f"{f:>{_W}.4g}" for f in inputs[row, :3])
        if P.box.dim == 6:
            cells += "  " + "".join(f"{t:>{_W}.4g}" for t in inputs[row, 3:])
        for n in names:
            cells += "  " + "".join(f"{d * 1e3:>{_W}.4f}" for d in np.asarray(a.vertex_deviations[n])[v])
        if a.simulation is not None and a.simulation.status[v] != "ok":
            cells += f"  ({a.simulation.status[v]})"
        lines.append(cells)
    if a.admissible is not None:
        assert request.max_deviation is not None
        dev = ", ".join(f"{v * 1e3:g}" for v in request.max_deviation.hi)
        lines.append(
            f"admissible forces for deviations within ±[{dev}] mm (eq. 20): "
            f"{int(a.admissible.is_vertex[0].sum())} vertices [N]"
        )
        lines.append("  " + _cell("force [N]", 3))
        for vertex in a.admissible.vertices(0):
            lines.append("  " + "".join(f"{f:>{_W}.4g}" for f in vertex))
        largest = a.max_admissible_force
        assert largest is not None
        lines.append(
            "  largest admissible force along "
            + ", ".join(f"{ax} {f:.4g} N" for ax, f in zip(AXES, largest, strict=True))
        )
    if a.simulation is not None:
        sim = a.simulation
        ok = mask & np.array([status == "ok" for status in sim.status])
        if not ok.any():
            lines.append(f"simulated: none of the {int(mask.sum())} episodes ended ok")
            return lines
        worst = np.abs(sim.dev_sim[ok]).max(axis=0)
        change = sim.h_change[ok].max(axis=0)
        lines.append(
            f"simulated ({int(ok.sum())} of {int(mask.sum())} episodes ok): worst |deviation| per axis "
            f"[{', '.join(f'{w * 1e3:.4f}' for w in worst)}] mm over the ok ones; change of H at their "
            f"settled configurations up to [{', '.join(f'{c * 1e3:.4f}' for c in change)}] mm"
        )
        if request.tolerance is not None:
            excess = np.maximum(np.abs(sim.dev_sim[ok]) - request.tolerance.hi, 0.0).max(axis=0)
            lines.append(
                "  beyond the tolerance by at most "
                f"[{', '.join(f'{e * 1e6:.2f}' for e in excess)}] µm per axis"
            )
    return lines
