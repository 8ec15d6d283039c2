import time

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


# ---- hostile input (issue 11) ---------------------------------------------------------------
_BOMB = (  # the 364-byte shape: nine-fold aliases, nested; expands to ~10^8 strings
    "a: &a [x, x, x, x, x, x, x, x, x]\n"
    "b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
    "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\n"
    "d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
    "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\n"
    "f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
    "gravity: [*f, *f, *f, *f, *f, *f, *f, *f, *f]\n"
)


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        (_BOMB, 2, "YAML aliases (*name) are not allowed"),
        ("x: &x {gravity: 1}\n<<: *x\n", 2, "YAML aliases"),
        ("gravity: " + "[" * 5000 + "]" * 5000 + "\n", 1, "nested deeper than 16 levels"),
        ("gravity: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n", 1, "nested deeper than 16 levels"),
        ("gravity: " + "1" * 200_000 + "\n", 1, "got '1111"),
        ("gravity: !!int " + "1" * 200_000 + "\n", 1, "got '1111"),
        ("gravity: [" + "1" * 200_000 + "]\n", 1, "'gravity'"),
    ],
)
def test_hostile_yaml_is_refused_quickly_in_one_short_line(text, line, fragment):
    started = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        parse_parameter_text(text, "bomb.yaml")
    assert time.perf_counter() - started < 15.0  # a hang bound (issue 20)
    message = str(err.value)
    assert fragment in message
    assert err.value.line == line
    assert "\n" not in message and len(message) < 400


def test_oversized_params_file_is_refused_before_parsing(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (5 << 20) + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        load_parameters(big)
    with pytest.raises(ConfigError, match="at most"):
        parse_parameter_text("#" * ((1 << 20) + 1))


@pytest.mark.parametrize(
    "value",
    ["１０", "1_0", "' 10'", "'10 '", "0x10", "0o12", "1:30", "1_0.5", "ten", "'1e1'"],
)
def test_number_syntax_in_params_files(value):
    """Only ASCII decimal literals are numbers (docs/parameters.md); quoted text is text."""
    with pytest.raises(ConfigError) as err:
        parse_parameter_text(f"gravity: {value}\n", "n.yaml")
    assert "'gravity'" in str(err.value)


@pytest.mark.parametrize(("value", "expected"), [("10", 10.0), ("+10", 10.0), ("1e1", 10.0), (".5", 0.5),
                                                 ("5.", 5.0), ("2.5E+1", 25.0)])
def test_accepted_number_syntax_in_params_files(value, expected):
    assert parse_parameter_text(f"gravity: {value}\n").gravity == expected


@pytest.mark.parametrize("value", ["１０", "1_0", " 10", "10 ", "0x10", "nan", "-inf", "1e1000", "9" * 65])
def test_number_syntax_in_assignments(value):
    with pytest.raises(ParameterError) as err:
        apply_assignments([f"gravity={value}"], Parameters())
    assert len(str(err.value)) < 300
