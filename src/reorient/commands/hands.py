"""``reorient hands MODEL``: what ``reorient`` will use in a model, and what stops it.

``reorient hands MODEL [--keyframe K] [--object BODY] [--contacts G1,...] [--torque-limit N_M]
[--json]``

Reads the model as ``plan`` and ``grasp`` do and prints, before any planning: the object; the
initial state; the contacts (as the hand description finds them, or, when nothing touches the
object yet, the fingertips ``reorient grasp`` would use, with the fingertip rule's reason) and
their contact surfaces; every joint of ``q`` with its range, actuator and torque limit; the
couplings (fixed tendons, joint equalities; listed, not modelled yet); the actuators; and what
stops it (:func:`reorient.model.hand_description.inspect_model`). When nothing in that list
stops it, the hand model is built as ``plan`` builds it (and its own geoms checked for pairs no
motion separates, :func:`reorient.search.preflight.require_separable_hand`), so that "ready"
means what ``plan`` will find.

Exit 0 when the model can be planned for (now, or after ``reorient grasp`` when nothing
touches the object yet), 2 with the reasons when it cannot (the report on stdout, one line on
stderr) or on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from reorient.commands import _args
from reorient.errors import ReorientError
from reorient.model.hand_description import ModelInspection, inspect_model
from reorient.model.model_io import compile_model, load_mjcf

#: Status words of the report (and of ``--json``'s ``status``).
READY, NEEDS_GRASP, BLOCKED = "ready to plan", "ready for reorient grasp", "cannot be planned for"


def _contact_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected geom names separated by commas, got {text!r}")
    return names


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient hands``."""
    parser = subparsers.add_parser(
        "hands",
        help="show what reorient will use in a model (object, fingers, joints, contacts, "
        "torque limits, actuators) and what stops it",
        description="Read an MJCF model and print what reorient will use: the object, the "
        "fingers and their joints, couplings, the contact geoms and their surfaces, torque "
        "limits and actuators, and what stops it, before any planning. Exit 0 when it can be "
        "planned for (after reorient grasp when nothing touches the object yet), 2 with the "
        "reasons when it cannot.",
    )
    parser.add_argument("model", type=Path, metavar="MODEL", help="MJCF model file")
    parser.add_argument(
        "--keyframe",
        default=None,
        metavar="NAME",
        help="keyframe holding the initial grasp (default: 'init' if present, else qpos0)",
    )
    parser.add_argument(
        "--object", default=None, metavar="BODY", help="the object's body (default: the one "
        "body with a free joint)",
    )  # fmt: skip
    parser.add_argument(
        "--contacts",
        type=_contact_list,
        default=None,
        metavar="G1,G2,...",
        help="contact geoms, as for plan (a body stands for its fingertip)",
    )
    parser.add_argument(
        "--torque-limit",
        type=_args.positive_float,
        default=None,
        metavar="N_M",
        help="torque limit [N m] for joints whose model gives none",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.set_defaults(func=run)


def check_buildable(args: argparse.Namespace, report: ModelInspection) -> ModelInspection:
    """``report`` with what building the hand model as ``plan`` does still finds (anything
    :func:`inspect_model` does not look at), as a blocker; unchanged when it builds."""
    from reorient.grasp.synthesis import checked_pairs
    from reorient.model.hand_model import HandModel
    from reorient.plans.plan_schema import check_model_values
    from reorient.search.preflight import require_separable_hand

    options: dict[str, Any] = {
        "object_body": args.object,
        "contacts": [c.geom for c in report.contacts],
        "torque_limit": args.torque_limit,
        "keyframe": args.keyframe,
    }
    source = load_mjcf(args.model)
    try:
        hand = HandModel.from_xml_string(source.xml, source.source, source.assets,
                                         **{k: v for k, v in options.items() if v is not None})
        check_model_values(hand.model, f"file {args.model}")
        require_separable_hand(hand.model, hand.description, checked_pairs(hand.model),
                               str(args.model))  # fmt: skip
    except ReorientError as exc:
        text = str(exc).removeprefix(f"model {source.source}: ")
        return replace(report, blockers=(*report.blockers, text))
    return report


def status(report: ModelInspection) -> str:
    """:data:`READY`, :data:`NEEDS_GRASP` or :data:`BLOCKED`."""
    if report.blockers:
        return BLOCKED
    return NEEDS_GRASP if report.needs_grasp else READY


def next_command(args: argparse.Namespace, report: ModelInspection) -> str:
    """The command to run next (empty when the model cannot be planned for)."""
    options = []
    if args.object:
        options += ["--object", args.object]
    if args.contacts:
        options += ["--contacts", ",".join(args.contacts)]
    if args.torque_limit is not None:
        options += ["--torque-limit", f"{args.torque_limit:g}"]
    model = shlex.quote(str(args.model))
    extra = "".join(f" {shlex.quote(o)}" for o in options)
    if status(report) == READY:
        key = f" --keyframe {shlex.quote(args.keyframe)}" if args.keyframe else ""
        return f"reorient plan --model {model}{key}{extra}"
    if status(report) == NEEDS_GRASP:
        return f"reorient grasp --model {model}{extra} --out grasp.xml"
    return ""


def _range(lo: float, hi: float, unit: str) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "unlimited"
    return f"[{lo:.4g}, {hi:.4g}] {unit}"


def format_report(report: ModelInspection, next_step: str) -> str:
    """The report as readable lines."""
    lines = [f"model: {report.source}"]
    if report.object_body:
        lines.append(f"object: body '{report.object_body}', {report.object_geom_type} geom "
                     f"'{report.object_geom}'")  # fmt: skip
    if report.initial_state:
        lines.append(f"initial state: {report.initial_state}")
    if report.contacts:
        lines.append(f"contacts ({report.contacts_from}): {len(report.contacts)}")
    for c in report.contacts:
        rule = f" ({c.fingertip_rule})" if c.fingertip_rule else ""
        what = c.surface or f"{c.geom_type}: NOT A SUPPORTED CONTACT SURFACE"
        lines.append(f"  '{c.geom}' on '{c.body}'{rule}: {what}, mu {c.friction:g}; "
                     f"joints {', '.join(c.joints) or 'none'}")  # fmt: skip
    if report.joints:
        lines.append(f"joints: {len(report.joints)}")
        width = max(len(j.name) for j in report.joints)
        for j in report.joints:
            actuator = f"actuator '{j.actuator}' ({j.actuator_kind})" if j.actuator else (
                "no actuator")
            limit = (f"|tau| <= {j.torque_limit:g} N m ({j.torque_limit_source})"
                     if math.isfinite(j.torque_limit) else "NO TORQUE LIMIT")  # fmt: skip
            unit = "rad" if j.kind == "hinge" else "m"
            lines.append(f"  {j.name:<{width}}  {j.kind:<6} {_range(*j.range, unit):<22} "
                         f"{actuator}, {limit}")  # fmt: skip
    lines.append(f"couplings: {len(report.couplings) or 'none'}")
    for k in report.couplings:
        terms = " + ".join(f"{c:g} {n}" if c != 1.0 else n for n, c in k.joints)
        where = "on a finger" if k.on_fingers else "not on a finger"
        effect = k.effect or "passive: no force, no limit"
        lines.append(f"  {k.kind} '{k.name}': {terms}; {effect} ({where}; not modelled yet)")
    lines.append(f"actuators: {len(report.actuators) or 'none'}")
    for a in report.actuators:
        force = f"forcerange [{a.forcerange[0]:g}, {a.forcerange[1]:g}]" if a.forcerange else (
            "no forcerange")
        ctrl = f", ctrlrange [{a.ctrlrange[0]:g}, {a.ctrlrange[1]:g}]" if a.ctrlrange else ""
        gain = f", kp {a.gain:g}" if a.kind == "position" else f", gain {a.gain:g}"
        lines.append(f"  {a.name}: {a.kind} on {a.target}{gain}, {force}{ctrl}")
    for note in report.notes:
        lines.append(f"note: {note}")
    lines.append(f"what stops it: {len(report.blockers) or 'nothing'}")
    lines.extend(f"  - {b}" for b in report.blockers)
    lines.append(f"status: {status(report)}")
    if next_step:
        lines.append(f"next: {next_step}")
    return "\n".join(lines)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient hands``."""
    source = load_mjcf(args.model)
    model = compile_model(source)
    report = inspect_model(model, str(args.model), args.object, args.contacts,
                           args.torque_limit, args.keyframe)  # fmt: skip
    if not report.blockers:
        report = check_buildable(args, report)
    step = next_command(args, report)
    if args.json:
        data = {**asdict(report), "needs_grasp": report.needs_grasp, "status": status(report),
                "next": step}  # fmt: skip
        print(json.dumps(_json_safe(data), allow_nan=False))
    else:
        print(format_report(report, step))
    sys.stdout.flush()
    if report.blockers:
        more = f" (and {len(report.blockers) - 1} more, listed above)" if len(
            report.blockers) > 1 else ""  # fmt: skip
        raise ReorientError(f"model {args.model} cannot be planned for: {report.blockers[0]}"
                            f"{more}")  # fmt: skip
    return 0
