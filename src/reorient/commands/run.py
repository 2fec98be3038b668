"""``reorient run --out DIR``: the README's run command, the paper's task end to end.

Plans the paper's section V task (seed 0, default parameters), writes ``DIR/plan.json``,
re-checks it with ``validate``, writes its report to ``DIR/report/index.html``, and draws
the paper's Fig. 5 (``latlong``) and Fig. 6 (``lambert``) pictures (3000 points, seed 0)
into ``DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from reorient.atomic_io import atomic_folder, check_folder, check_writable
from reorient.commands import _args
from reorient.commands.plan import EXIT_NOT_FOUND, add_planner_arguments, plan_once, summary
from reorient.commands.sample import render_axes_png, save_bytes
from reorient.search import sampling

#: (file name, axis method) of each sampling picture written into DIR.
FIGURES = (("fig5_latlong.png", "latlong"), ("fig6_lambert.png", "lambert"))
N_POINTS = 3000
SEED = 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``run`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "run",
        help="plan the paper's task and write its plan, report and figures into a folder",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="output folder; created when missing"
    )
    parser.add_argument("--seed", type=_args.seed, default=0, help="planner seed (default 0)")
    add_planner_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient run``; returns the exit code.

    Everything is written into a temporary folder and moved into ``--out`` at the end
    (:func:`reorient.atomic_io.atomic_folder`): an error or an interrupt leaves ``--out``
    as it was.
    """
    final: Path = args.out
    check_folder(final)
    with atomic_folder(final) as folder:
        paths = [check_writable(folder / name) for name, _ in FIGURES]
        plan_path = check_writable(folder / "plan.json")
        for path, (_, method) in zip(paths, FIGURES, strict=True):
            points = sampling.sample_axes(method, np.random.default_rng(SEED), N_POINTS)
            save_bytes(path, render_axes_png(points, method))
        print(f"wrote Fig. 5 and Fig. 6 ({N_POINTS} points, seed {SEED}): "
              + ", ".join(str(final / p.name) for p in paths))  # fmt: skip
        plan = plan_once(args, plan_path)
        print(summary(plan, final / plan_path.name))
        from reorient.plans.plan_file import read_plan
        from reorient.plans.validation import format_checks, validate_plan_file

        if plan.success:
            checks = validate_plan_file(read_plan(plan_path))
            print(format_checks(checks))
            print(f"validate: {sum(c.passed for c in checks)}/{len(checks)} checks passed")
        from reorient.media.report import build_report

        build_report(plan_path, folder / "report")
    page = final / "report" / "index.html"
    print(f"report: open file://{page.resolve()}")
    return 0 if plan.success else EXIT_NOT_FOUND
