import pytest

from lce_car_ros.cli.schema import DEFAULT_HEADER
from lce_car_ros.core.config import apply_assignments, load_parameters, parse_parameter_text, to_ros_params_yaml
from lce_car_ros.core.errors import ConfigError, ParameterError
from lce_car_ros.core.schema import Parameters


def test_default_yaml_is_generated_from_the_schema(repo):
    text = (repo / "config" / "default.yaml").read_text()
    assert text == to_ros_params_yaml(Parameters(), DEFAULT_HEADER)
    assert load_parameters(repo / "config" / "default.yaml") == Parameters()


def test_ros_params_file_with_node_sections():
    text = (
        "light_source:\n  ros__parameters:\n    limit_temperature: 0.5\n"
        "lce_engine:\n  ros__parameters:\n    damping: 2\n"
    )
    p = parse_parameter_text(text)
    assert (p.limit_temperature, p.damping) == (0.5, 2.0)


def test_flat_mapping_and_ros_style_exponent():
    assert parse_parameter_text("damping: 1e-3\n").damping == 1e-3


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("damping: 0.1\ndamping: 0.2\n", 2, "duplicate key 'damping'"),
        ("/**:\n  ros__parameters:\n    dampng: 0.1\n", 3, "unknown parameter 'dampng'"),
        ("/**:\n  ros__parameters:\n    damping: .nan\n", 3, "'damping'"),
        ("/**:\n  ros__parameters:\n    tube_count: two\n", 3, "'tube_count'"),
        ("damping: [1, 2\n", None, "malformed YAML"),
        ("- 1\n- 2\n", 1, "expected a mapping"),
        ("damping: !!python/object:os.system echo\n", None, "malformed YAML"),
    ],
)
def test_bad_yaml_names_key_and_line(text, line, fragment):
    with pytest.raises(ConfigError) as err:
        parse_parameter_text(text, "case.yaml")
    assert fragment in str(err.value)
    if line is not None:
        assert err.value.line == line
        assert f"case.yaml:{line}:" in str(err.value)


def test_unreadable_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_parameters(tmp_path / "missing.yaml")
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_parameters(binary)


def test_assignments():
    p = apply_assignments(["gravity=5", "tube_count=3"], Parameters())
    assert (p.gravity, p.tube_count) == (5.0, 3)
    with pytest.raises(ParameterError):
        apply_assignments(["gravity"], Parameters())


def test_parameters_doc_table_is_generated_from_the_schema(repo):
    from lce_car_ros.cli.schema import markdown_table

    text = (repo / "docs" / "parameters.md").read_text()
    start = text.index("<!-- BEGIN GENERATED TABLE -->\n") + len("<!-- BEGIN GENERATED TABLE -->\n")
    end = text.index("<!-- END GENERATED TABLE -->")
    assert text[start:end] == markdown_table()
