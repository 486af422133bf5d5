"""Export a planned task as a native robot program: ABB RAPID (.mod), Yaskawa INFORM (.JBI),
KUKA KRL (.src + .dat) and Fanuc TP (.ls), for cells that run without a ROS driver.

    from lfd_task_planner.export import export_program
    result = export_program("reports/demo/gp8_planned_trajectory.yaml", "gp8", "inform",
                            "reports/demo/gp8.JBI", objects=objects)

The plan (a PlanResult, the demo report's planned trajectory YAML, or a planning response)
is reduced to few joint moves that are checked again against the scene (waypoints.py); a
program is written only when that check passes. Settings per cell:
robots/<cell>/config/export.yaml (config.py). Joint values are written as the controller
counts its axes: the cell's joint convention (controller.yaml `joint_convention`,
lfd_task_planner.description.joint_convention) is applied to every joint target and named in the
program's header. The path stages of a plan (trajectory, articulate, insert keyframes) become
linear moves at the path speed (linear.py). docs/export.md describes the formats, the check
and how to load each program.
"""
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from . import config as _config
from . import fanuc_tp, inform, krl, rapid, waypoints
from .config import FORMATS, ExportConfig, ExportConfigError
from .plan_input import (VENDOR_FORMATS, ExportCell, ExportError, PlannedTask, cell_convention, cell_dir,
                         cell_from_planner, cell_vendor, load_cell, load_plan)
from .waypoints import GripperAction, Move, Reduction, reduce

WRITERS = {"rapid": rapid, "inform": inform, "krl": krl, "tp": fanuc_tp}
EXTENSIONS = {"rapid": (".mod",), "inform": (".JBI",), "krl": (".src", ".dat"), "tp": (".ls",)}
ALIASES = {"abb": "rapid", "mod": "rapid", "yaskawa": "inform", "jbi": "inform", "motoman": "inform",
           "kuka": "krl", "src": "krl", "fanuc": "tp", "ls": "tp"}

__all__ = ["export_program", "export_programs", "write_program", "reduce", "load_plan", "load_cell",
           "cell_from_planner", "cell_convention", "cell_vendor", "vendor_formats", "VENDOR_FORMATS",
           "ExportError", "ExportConfigError", "ExportConfig", "ExportCell", "PlannedTask", "Reduction",
           "Move", "GripperAction", "FORMATS", "rapid", "inform", "krl", "fanuc_tp", "waypoints"]


@dataclass
class ExportResult:
    format: str
    files: dict                         # path (or suffix when nothing was written) -> text
    reduction: Reduction
    cell: ExportCell = None
    paths: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def stats(self):
        return self.reduction.stats

    def summary(self):
        st = self.stats
        linear = (f"; {st.linear_moves} linear moves on the path stages, their lines within "
                  f"{st.max_path_deviation_m * 1000:.2f} mm / {st.max_path_deviation_rad:.4f} rad of the planned TCP "
                  f"path") if st.linear_moves else ""
        return (f"{self.cell.name}: {st.moves} moves ({st.blended} blended, {st.stops} stops), "
                f"{st.gripper_actions} gripper actions from {st.planned_points} planned points; largest deviation "
                f"{st.max_deviation_m * 1000:.2f} mm / {st.max_deviation_rad:.4f} rad (corner regions "
                f"{st.max_corner_deviation_m * 1000:.1f} mm); clearance at least {st.clearance_m * 1000:.1f} mm "
                f"(plan {st.planned_clearance_m * 1000:.1f} mm, cap {st.clearance_cap_m * 1000:.0f} mm); "
                f"{st.checked_configurations} states checked in {st.check_seconds:.2f} s{linear}")


def _warnings(cell, fmt):
    """What the user must know before running the program (not reasons to refuse)."""
    out = []
    if cell.config.examples:
        out.append(f"{cell.config.source}: the values of {', '.join(cell.config.examples)} are examples "
                   f"(examples: [...]): set the cell's real outputs and tool load, then remove them from "
                   f"'examples', before the program runs on a robot")
    if fmt == "inform" and cell.config.inform.get("pulses_example"):
        out.append(f"{cell.config.source}: the INFORM pulse ratios are marked as examples "
                   f"(inform.pulses_example: true): copy the controller's values before using the job")
    return out


def vendor_formats(cell):
    """(formats the cell's controller runs, vendor, protocol): the vendor's one format
    (ABB rapid, Yaskawa inform, KUKA krl, Fanuc tp), or every format when the cell's
    controller.yaml names no vendor (a generic ros_industrial cell)."""
    vendor, protocol = cell_vendor(cell)
    if vendor in VENDOR_FORMATS:
        return [VENDOR_FORMATS[vendor]], vendor, protocol
    if vendor:                              # a vendor whose controllers run none of these (UR, ...)
        return [], vendor, protocol
    return list(FORMATS), vendor, protocol


def format_name(fmt):
    f = str(fmt).lower().lstrip(".")
    f = ALIASES.get(f, f)
    if f not in WRITERS:
        raise ExportError(f"unknown format '{fmt}' (formats: {', '.join(FORMATS)})")
    return f


def _settings(value):
    """ExportConfig of an ExportConfig, a mapping or a path (None stays None)."""
    if value is None or isinstance(value, ExportConfig):
        return value
    if isinstance(value, dict):
        return _config.parse(value, "<settings>")
    return _config.load(value)


def _cell(cell, settings, planner):
    settings = _settings(settings)
    if isinstance(cell, ExportCell):
        return dataclasses.replace(cell, config=settings) if settings is not None else cell
    if planner is not None:
        if settings is None:
            path = cell_dir(cell) / "config" / "export.yaml"
            settings = _config.load(path) if path.is_file() else None
        return cell_from_planner(planner, Path(str(cell)).name, settings, convention=cell_convention(cell))
    return load_cell(cell, settings)[0]


def write_program(reduction, cell, fmt, out=None, name=None, source="the plan", **kw):
    """Write (or, without `out`, only render) the program of a checked Reduction. Returns
    {path or suffix: text}. `out` is a file path (its stem names the program where the
    format ties the program name to the file name: KRL, INFORM, TP) or a directory."""
    fmt = format_name(fmt)
    writer = WRITERS[fmt]
    target = None
    if out is not None:
        out = Path(out)
        if out.is_dir() or not out.suffix:
            out.mkdir(parents=True, exist_ok=True)
            name = writer.name_for(cell, name)
            target = out / name
        else:
            target = out.with_suffix("")
            name = writer.name_for(cell, name or target.name)
    texts = writer.write(reduction, cell, name=name, source=source, **kw)
    if target is None:
        return texts
    written = {}
    for suffix, text in texts.items():
        # keep the caller's spelling of the suffix (gp8.JBI, irb1600.mod)
        path = Path(str(target) + (out.suffix if out.suffix and out.suffix.lower() == suffix.lower() else suffix))
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="ascii", newline="") as f:
            f.write(text)
        written[path] = text
    return written


def export_programs(plan, cell, formats, out=None, objects=None, config=None, planner=None, **kw):
    """export_program for several formats from one reduction and one check: {format:
    ExportResult}. `out` is a directory (programs named by the cell's settings) or None."""
    formats = [format_name(f) for f in formats]
    if objects is None:
        raise ExportError("the scene's objects are needed: the reduced path is collision-checked against them "
                          "(an unchecked path is not exported)")
    task = load_plan(plan)
    ec = _cell(cell, config, planner)
    if "inform" in formats:
        inform.ratios(ec)
    reduction = reduce(task, ec, objects)
    out_dir = None if out is None else Path(out)
    results = {}
    for fmt in formats:
        files = write_program(reduction, ec, fmt, out_dir, source=task.source or "the plan", **kw)
        results[fmt] = ExportResult(fmt, files, reduction, ec, [p for p in files if isinstance(p, Path)],
                                    _warnings(ec, fmt))
    return results


def export_program(plan, cell, fmt, out=None, objects=None, config=None, planner=None, name=None, **kw):
    """Reduce a planned task, check it and write it as a program of format `fmt` (rapid,
    inform, krl, tp). `cell` is a cell name of lfd_robots (gp8, irb1600), a cell directory or
    an ExportCell; `objects` the scene at the start of the task (id -> object with .pose and
    .shapes, e.g. lfd_demo.usecase.workcell()[0]); `config` overrides the cell's export.yaml
    (ExportConfig, path or mapping); `planner` a TaskPlanner of the cell to take the robot
    from (otherwise it is loaded). Raises ExportError (nothing written) when the plan
    cannot be reduced to a path that passes the check, or the format lacks a setting."""
    fmt = format_name(fmt)
    if objects is None:
        raise ExportError("the scene's objects are needed: the reduced path is collision-checked against them "
                          "(an unchecked path is not exported)")
    task = load_plan(plan)
    ec = _cell(cell, config, planner)
    if fmt == "inform":
        inform.ratios(ec)                     # refuse before the check when the ratios are missing
    reduction = reduce(task, ec, objects)
    files = write_program(reduction, ec, fmt, out, name=name, source=task.source or "the plan", **kw)
    return ExportResult(fmt, files, reduction, ec, [p for p in files if isinstance(p, Path)], _warnings(ec, fmt))
