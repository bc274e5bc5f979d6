import pytest

from modal_servo.core.params import (
    PARAMETERS,
    ConfigError,
    config_dir,
    load_yaml,
    servo_yaml,
    validate,
)
from modal_servo.core.runtime.config import ServoConfig


def test_shipped_servo_yaml_lists_every_parameter_with_its_default():
    values = load_yaml(config_dir() / "servo.yaml")
    assert set(values) == {p.name for p in PARAMETERS}
    for p in PARAMETERS:
        assert values[p.name] == p.default, p.name


def test_shipped_servo_yaml_is_the_one_generated_from_the_table():
    """config/servo.yaml is `modal-servo interface --servo-yaml`: regenerate it after a change."""
    assert (config_dir() / "servo.yaml").read_text() == servo_yaml()


@pytest.mark.parametrize(
    "values, name",
    [
        ({"controller.k_s": -1.0}, "controller.k_s"),
        ({"controller.rate_hz": "fast"}, "controller.rate_hz"),
        ({"graph.node_count": 10.5}, "graph.node_count"),
        ({"graph.size": [0.1, 0.1]}, "graph.size"),
        ({"features.normalize": "mean"}, "features.normalize"),
        ({"twist_stamped": 1}, "twist_stamped"),
        ({"safety.max_linear_speed": float("nan")}, "safety.max_linear_speed"),
        ({"no.such.parameter": 1}, "no.such.parameter"),
    ],
)
def test_bad_values_name_the_parameter(values, name):
    with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
        validate(values)


def test_renamed_parameters_and_choices_still_read_with_a_warning():
    renamed = r"'controller\.regions' is now 'controller\.region_count'"
    with pytest.warns(FutureWarning, match=renamed):
        values = validate({"controller.regions": 3})
    assert values["controller.region_count"] == 3 and "controller.regions" not in values
    with pytest.warns(FutureWarning, match="'calibrated' is now 'noise_floor'"):
        config = ServoConfig.from_values({"controller.law": "calibrated"})
    assert config.calibration is not None  # the noise-floor law, as before the rename
    with pytest.raises(ConfigError, match="give one of them"):
        validate({"controller.regions": 3, "controller.region_count": 4})


def test_nested_yaml_and_inf(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(
        "servo_node:\n  ros__parameters:\n    propagation: {r_s_running: .inf}\n"
        "    controller: {k_s: 0.5}\n    graph: {mode_indices: [1, 2, 3, 5, 6]}\n"
    )
    cfg = ServoConfig.from_values(load_yaml(path))
    assert cfg.propagation.r_s_running == float("inf") and cfg.gains.k_s == 0.5
    assert cfg.graph.mode_numbers == (1, 2, 3, 5, 6)


def test_malformed_yaml_is_a_clear_error(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("servo_node: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_yaml(path)


def test_the_interface_reference_is_the_one_the_code_generates():
    """docs/interface.md is `modal-servo interface`: regenerate it when a parameter changes."""
    from pathlib import Path

    from modal_servo.tools.interface_doc import interface_markdown

    doc = Path(__file__).resolve().parents[1] / "docs" / "interface.md"
    assert doc.read_text() == interface_markdown(), "modal-servo interface > docs/interface.md"
