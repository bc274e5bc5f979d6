"""
One source of every parameter's default: the table in core/params/schema.py.

A field or argument named after a parameter (its last part) that writes that parameter's default
as a literal, anywhere else in the package, is a second copy that can drift.
"""

import ast
from pathlib import Path

from modal_servo.core.params import PARAMETERS, SEGMENTER_PARAMETERS

PACKAGE = Path(__file__).resolve().parents[1] / "modal_servo"
SCHEMA = PACKAGE / "core" / "params" / "schema.py"
SIMULATION = PACKAGE / "sim" / "physics"  # the simulated object's own material and geometry
NOT_A_COPY = {  # (module, name): a value of the same name that is not the parameter
    ("core/runtime/session.py", "autostart"): "whether a start was launched by a tick",
}


def literal_defaults(tree):
    """(name, value, line) of every field and keyword default written as a literal."""
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value:
            pairs = [(node.target.id, node.value)]
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args.args + node.args.kwonlyargs
            defaults = [None] * (len(node.args.args) - len(node.args.defaults))
            defaults += node.args.defaults + node.args.kw_defaults
            pairs = [(a.arg, d) for a, d in zip(args, defaults) if d is not None]
        else:
            continue
        for name, value in pairs:
            try:
                yield name, ast.literal_eval(value), value.lineno
            except ValueError:  # not a literal: a reference (to DEFAULTS, say)
                continue


def test_no_module_but_the_schema_writes_a_parameters_default():
    by_leaf = {}
    for p in PARAMETERS + SEGMENTER_PARAMETERS:
        by_leaf.setdefault(p.name.rsplit(".", 1)[-1], []).append(p)
    copies = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == SCHEMA or SIMULATION in path.parents:
            continue
        module = str(path.relative_to(PACKAGE))
        for name, value, line in literal_defaults(ast.parse(path.read_text())):
            if (module, name) in NOT_A_COPY:
                continue
            for p in by_leaf.get(name, []):
                kind = isinstance(value, bool) == isinstance(p.default, bool)
                as_list = list(value) if isinstance(value, tuple) else value
                if kind and as_list == p.default:
                    copies.append(f"{module}:{line} {name} = {value!r} ({p.name})")
    assert copies == []


def test_the_check_finds_a_copy():
    tree = ast.parse("class G:\n    k_s: float = 0.1\n\ndef f(max_turn=0.8):\n    pass\n")
    assert {(n, v) for n, v, _ in literal_defaults(tree)} == {("k_s", 0.1), ("max_turn", 0.8)}


def test_the_segmenters_settings_take_their_defaults_from_the_table():
    """Fields of SegmentParams write no literal but `seed` (no parameter) and match the table."""
    from modal_servo.core.params import SEGMENTER_DEFAULTS
    from modal_servo.core.perception.segment import SegmentParams
    from modal_servo.ros.segmenter_node import FIELDS

    tree = ast.parse((PACKAGE / "core" / "perception" / "segment.py").read_text())
    (params,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "SegmentParams"]
    literal = [name for name, _, _ in literal_defaults(params) if name != "seed"]
    assert literal == []
    defaults = SegmentParams()
    for name, field in FIELDS.items():
        value = getattr(defaults, field)
        assert (list(value) if isinstance(value, tuple) else value) == SEGMENTER_DEFAULTS[name]
