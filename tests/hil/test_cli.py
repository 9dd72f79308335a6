"""`tubempc hil` through its add_parser/run pair (wired into tubempc.cli by the lead)."""

from __future__ import annotations

import argparse
import json

import pytest

from tubempc.errors import CodegenError, DimensionError
from tubempc.exitcodes import EXIT_OK, EXIT_USAGE, run_command
from tubempc.hil import cli, run_hil

from ._hil_helpers import needs_hil


def _parse(argv):
    parser = argparse.ArgumentParser(prog="tubempc")
    cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_parser_defaults(tmp_path):
    args = _parse(["hil", "--out", str(tmp_path)])
    assert (args.case, args.target, args.realtime, args.steps) == ("case-3.1", "cortex-m4",
                                                                    None, None)
    assert args.hil_run is cli.run


def test_bad_case_is_a_clear_usage_error(tmp_path, capsys):
    args = _parse(["hil", "--out", str(tmp_path)])
    args.case = "case-7"
    assert run_command("hil", cli.run, args) == EXIT_USAGE
    assert "case must be one of" in capsys.readouterr().err


def test_bad_arguments_are_typed_errors(tmp_path):
    with pytest.raises(DimensionError, match="case must be one of"):
        run_hil("case-9", out=tmp_path)
    with pytest.raises(CodegenError, match="HIL target must be one of"):
        run_hil("case-3.1", "riscv", tmp_path)


@pytest.mark.embedded
def test_cli_run_writes_summary(tmp_path, capsys):
    needs_hil("cortex-m4")
    args = _parse(["hil", "--case", "case-3.3", "--out", str(tmp_path), "--steps", "6"])
    assert run_command("hil", cli.run, args) == EXIT_OK
    assert "12 samples" in capsys.readouterr().out
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["samples"] == 12 and s["case"] == "case-3.3"
    assert (tmp_path / "fig-4-12.png").exists() and (tmp_path / "hil-log.jsonl").exists()
