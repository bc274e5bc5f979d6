"""Import direction: only the entry points import the command line."""
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "modal_servo"
IMPORTS_CLI = re.compile(r"^\s*(from\s+(\.+|modal_servo\.?)\s*cli\b|from\s+\.+\s+import\s+cli\b|import\s+modal_servo\.cli\b)",
                         re.M)


def test_nothing_below_the_cli_imports_it():
    offenders = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                 if p.name not in ("cli.py", "__main__.py") and IMPORTS_CLI.search(p.read_text())]
    assert offenders == []
