"""Helpers shared by the CLI tests (imported by test modules; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import pytest

from reorient import cli


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the CLI in-process; argparse errors exit through SystemExit. (code, stdout, stderr)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = int(exc.code) if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err
