"""``reorient grasp``: synthesize an initial grasp and write the model with it as a keyframe.

``reorient grasp --model X [--object BODY] [--contacts G1,G2,...] [--torque-limit N_M]
[--object-geom TYPE:SIZES] [--object-mass KG] [--seed S] [--restarts N] [--out grasp.xml]
[--key grasp] [--json]``

Exit 0 with a grasp (the model is written with keyframe ``--key``), 1 when no grasp exists
within the restarts (nothing is written), 2 on bad input (one line on stderr), such as a pair
of the hand's own geoms that touch and that no joint motion separates
(:func:`reorient.search.preflight.hand_blockers`).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import mujoco
import numpy as np

from reorient.atomic_io import atomic_open, check_writable
from reorient.commands import _args
from reorient.commands._progress import ProgressLine, bar
from reorient.errors import ReorientError
from reorient.grasp import (
    DEFAULT_KEY,
    Grasp,
    GraspNotFound,
    GraspRecord,
    GraspSettings,
    ObjectGeom,
    checked_pairs,
    compile_spec,
    describe_for_grasp,
    find_object,
    grasp_model_xml,
    open_spec,
    replace_object_geom,
    synthesize_grasp,
)
from reorient.model.hand_description import HandDescription
from reorient.plans.plan_schema import check_model_values
from reorient.search.preflight import require_separable_hand

EXIT_FOUND = 0
EXIT_NOT_FOUND = 1


def _contact_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected geom names separated by commas, got {text!r}")
    return names


def _object_geom(text: str) -> ObjectGeom:
    try:
        return ObjectGeom.parse(text)
    except ReorientError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient grasp``."""
    parser = subparsers.add_parser(
        "grasp",
        help="synthesize an initial grasp and write the model with it as a keyframe",
        description="Find joint angles and an object position that put every contact geom "
        "on the object, clear of every other collision, with contact forces inside the "
        "friction cones (with a margin) that hold the object against gravity within the "
        "torque limits; write the model with a keyframe holding it. Exit 0 with a grasp, "
        "1 when none exists within the restarts, 2 on bad input.",
    )
    parser.add_argument("--model", type=Path, required=True, help="MJCF model file")
    parser.add_argument(
        "--object",
        default=None,
        metavar="BODY",
        help="the object's body (default: the body with a free joint)",
    )
    parser.add_argument(
        "--contacts",
        type=_contact_list,
        default=None,
        metavar="G1,G2,...",
        help="contact geoms (a body stands for its fingertip); default: the geoms touching "
        "the object, else the fingertip of every finger (its only colliding geom, else the "
        "one named *tip*, else the one farthest from the finger's last joint)",
    )
    parser.add_argument(
        "--torque-limit",
        type=_args.positive_float,
        default=None,
        metavar="N_M",
        help="torque limit for joints whose model gives none",
    )
    parser.add_argument(
        "--object-geom",
        type=_object_geom,
        default=None,
        metavar="TYPE:SIZES",
        help="replace the object's geom, e.g. sphere:0.035 or ellipsoid:0.03,0.04,0.02 [m]",
    )
    parser.add_argument(
        "--object-mass",
        type=_args.positive_float,
        default=None,
        metavar="KG",
        help="the object's mass (default: from its geom's density)",
    )
    parser.add_argument("--seed", type=_args.seed, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--restarts",
        type=_args.positive_int,
        default=GraspSettings.restarts,
        help=f"random restarts at most (default {GraspSettings.restarts})",
    )
    parser.add_argument(
        "--clearance",
        type=_args.nonnegative_float,
        default=GraspSettings.clearance * 1e3,
        metavar="MM",
        help="least distance of every other collision pair [mm] (default "
        f"{GraspSettings.clearance * 1e3:g})",
    )
    parser.add_argument(
        "--friction-safety",
        type=_args.positive_float,
        default=GraspSettings.friction_safety,
        metavar="SHARE",
        help="planned forces use at most this share of the friction "
        f"coefficient (default {GraspSettings.friction_safety:g})",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("grasp.xml"),
        help="model file written with the grasp (default grasp.xml)",
    )
    parser.add_argument(
        "--key", default=DEFAULT_KEY, help=f"name of the keyframe (default {DEFAULT_KEY})"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)  # fmt: skip


def next_command(out: Path, key: str) -> str:
    """The ``reorient plan`` command that plans from the written grasp, in full: the file
    records the torque limit, object and contacts, so nothing else needs repeating."""
    plan = out.with_name(f"{out.stem}_plan.json")
    return (
        f"reorient plan --model {shlex.quote(str(out))} --keyframe {shlex.quote(key)} "
        f"--out {shlex.quote(str(plan))}"
    )


def summary(grasp: Grasp, desc: HandDescription, out: Path, key: str, seed: int) -> str:
    """A readable summary of a grasp."""
    lines = [
        f"grasp FOUND (seed {seed}): {desc.n_fingers} contacts on '{desc.object_body}' "
        f"({desc.object_geom_type}, {-grasp.object_weight[2] / 9.81:.3g} kg), "
        f"{grasp.restarts} restarts ({grasp.accepted} accepted), {grasp.wall_time_s:.2f} s",
    ]
    for c in grasp.contacts:
        lines.append(
            f"  {c.geom:<16} |d| {abs(c.distance):.1e} m, normal force "
            f"{-c.force_in_contact[2]:.3f} N, tangential {100 * c.friction_ratio:.0f} % of "
            f"mu {c.friction:g}"
        )
    limit = GraspRecord.of(desc).torque_limit
    record = (f"the torque limit {limit:g} N m, " if limit is not None else "") + (
        "the object and the contacts"
    )
    lines += [
        f"  contacts                    {desc.contacts_line()}",
        f"  torque limits               {desc.torque_limit_line()}",
        f"  least friction that holds   {100 * grasp.friction_used:.0f} % of mu",
        f"  largest torque              {100 * grasp.torque_ratio:.0f} % of its limit",
        f"  resists                     {grasp.quality:.2f} object weights in any direction",
        f"  held in MuJoCo for 1 s      moved {grasp.held[0] * 1e3:.3f} mm, turned "
        f"{grasp.held[1]:.3f} deg",
        f"  clearance                   {grasp.min_clearance * 1e3:.2f} mm "
        f"({grasp.closest_pair[0]} / {grasp.closest_pair[1]})",
        f"  object at                   {np.array2string(grasp.object_position, precision=4)} m",
        f"  written to                  {out} (keyframe '{key}'; it records {record})",
        f"  next: {next_command(out, key)}",
    ]
    if grasp.failures:
        lines.insert(1, "  rejected: " + ", ".join(f"{v}x {k}" for k, v in grasp.failures.items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient grasp``."""
    out = check_writable(args.out)
    settings = GraspSettings(
        restarts=args.restarts,
        clearance=args.clearance * 1e-3,
        friction_safety=min(args.friction_safety, 1.0),
    )
    source = str(args.model)
    spec = open_spec(args.model)
    model = compile_spec(spec, source)
    if args.object_geom is not None or args.object_mass is not None:
        body, _, geom = find_object(model, args.object, source)
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if not name:
            raise ReorientError(f"model {source}: the object's body has no name; name it")
        replace_object_geom(spec, name, geom - int(model.body_geomadr[body]),
                            args.object_geom, args.object_mass)  # fmt: skip
        model = compile_spec(spec, source)
    check_model_values(model, f"file {source}")  # no NaN gravity etc. before synthesizing
    desc = describe_for_grasp(model, source, args.object, args.contacts, args.torque_limit)
    # A finger base resting on the palm fails here, in milliseconds, not after every restart
    # (issue 22).
    require_separable_hand(model, desc, checked_pairs(model), source)
    progress = ProgressLine()
    try:
        grasp = synthesize_grasp(
            model, desc, np.random.default_rng(args.seed), settings,
            lambda k, n, accepted: progress.update(f"grasp: {bar(k, n)}, {accepted} accepted"),
        )  # fmt: skip
    except GraspNotFound as exc:
        progress.close()
        if args.json:
            print(json.dumps({"found": False, "message": str(exc), "restarts": exc.restarts,
                              "failures": exc.failures}))  # fmt: skip
        else:
            print(f"grasp NOT FOUND (seed {args.seed}): {exc}")
            print(f"  contacts                    {desc.contacts_line()}")
        sys.stdout.flush()
        return EXIT_NOT_FOUND
    progress.close()
    xml = grasp_model_xml(spec, grasp.qpos, grasp.ctrl, args.key, source,
                          GraspRecord.of(desc))  # fmt: skip
    with atomic_open(out) as handle:
        handle.write(xml)
    if args.json:
        head = {"found": True, "out": str(out), "key": args.key, "seed": args.seed,
                "next": next_command(out, args.key)}  # fmt: skip
        fingertips = [
            {"geom": f.contact_geom, "body": f.link_body, "rule": f.fingertip_rule or None}
            for f in desc.fingers
        ]
        print(json.dumps({**head, "contact_geoms": list(desc.contact_geoms),
                          "contacts_from": desc.contacts_from, "fingertips": fingertips,
                          **grasp.to_json()}))  # fmt: skip
    else:
        print(summary(grasp, desc, out, args.key, args.seed))
    sys.stdout.flush()
    return EXIT_FOUND
