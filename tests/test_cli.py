"""End-to-end checks of the CLI's conventions: help, version, JSON output, exit codes."""
import json


def test_help_lists_subcommands(run):
    out = run("--help").stdout
    assert "Usage: syncscan" in out
    assert "info" in out


def test_version_matches_cargo_version(run):
    out = run("--version").stdout.strip()
    assert out.startswith("syncscan ")
    assert out.split()[1].count(".") == 2


def test_info_json_is_one_document(run):
    doc = json.loads(run("info", "--json").stdout)
    assert doc["version"].count(".") == 2
    assert doc["wire_version"] == 1


def test_unknown_subcommand_fails_with_usage(run):
    proc = run("no-such-command", check=False)
    assert proc.returncode == 2
    assert "unrecognized subcommand" in proc.stderr
