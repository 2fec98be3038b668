"""Benchmark of the contact-force QP: microseconds per build and per solve.

Run: ``.venv/bin/python benchmarks/bench_contact_forces.py``. The case is the paper's:
a 1 kg sphere (radius 0.1 m) held by three contacts 120 deg apart, 30 deg above the
equator, mu = 0.8, under gravity plus a small random acceleration wrench per sample.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from reorient.connect.contact_forces import (
    ContactForceProblem,
    ContactMode,
    build_contact_force_problem,
    solve_contact_forces,
)


def sphere_grasp(elevation_deg: float, radius: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Contacts 120 deg apart in azimuth; frames (meridian up, normal x up, outward normal)."""
    e = math.radians(elevation_deg)
    ps, Rs = [], []
    for k in range(3):
        a = 2.0 * math.pi * k / 3.0
        n = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
        Rs.append(np.column_stack((up, np.cross(n, up), n)))
        ps.append(radius * n)
    return np.array(ps), np.array(Rs)


def per_call_us(fn: Callable[[int], object], n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean time of ``fn(i)`` for i in range(n) [us]."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main() -> None:
    rng = np.random.default_rng(0)
    p, R = sphere_grasp(30.0)
    c = np.zeros(3)
    n = 2000
    wrenches = np.array([0, 0, 9.81, 0, 0, 0]) + rng.normal(
        scale=[1, 1, 1, 0.02, 0.02, 0.02], size=(n, 6)
    )
    slip = np.array([[-1.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    cases: dict[str, tuple[list[ContactMode], np.ndarray | None]] = {
        "3 rolling": ([ContactMode.ROLLING] * 3, None),
        "1 sliding + 2 rolling": (
            [ContactMode.SLIDING, ContactMode.ROLLING, ContactMode.ROLLING],
            slip,
        ),
    }
    print(f"{'case':24s} {'facets':>6s} {'build [us]':>11s} {'solve [us]':>11s} {'feasible':>9s}")
    for name, (modes, v) in cases.items():
        for n_facets in (8, 16, 32):

            def build(
                i: int,
                modes: list[ContactMode] = modes,
                v: np.ndarray | None = v,
                n_facets: int = n_facets,
            ) -> ContactForceProblem:
                return build_contact_force_problem(
                    p, R, c, wrenches[i], modes, 0.8, v, n_facets=n_facets
                )

            problems = [build(i) for i in range(n)]
            t_build = per_call_us(build, n)
            t_solve = per_call_us(lambda i: solve_contact_forces(problems[i]), n)  # noqa: B023
            feasible = np.mean([solve_contact_forces(pr).feasible for pr in problems])
            print(f"{name:24s} {n_facets:6d} {t_build:11.1f} {t_solve:11.1f} {feasible:9.0%}")
    # The infeasible path (mu = 0.05): quadprog fails, then the rank check runs.
    bad = build_contact_force_problem(p, R, c, wrenches[0], [ContactMode.ROLLING] * 3, 0.05)
    t_bad = per_call_us(lambda i: solve_contact_forces(bad), 500)
    print(f"{'3 rolling, infeasible':24s} {16:6d} {'':11s} {t_bad:11.1f} {'0%':>9s}")


if __name__ == "__main__":
    main()
