"""Numbers in exponent form are numbers (YAML 1.2 and TOML agree); a quoted number is text."""
import pytest

from delta_core import load_robot
from delta_core.errors import DescriptionError


@pytest.mark.parametrize("text, value", [("4.2e-1", 0.42), ("42E-2", 0.42), ("1e0", 1.0), (".5e0", 0.5)])
def test_unquoted_exponent_forms_are_floats(tmp_path, text, value):
    f = tmp_path / "r.yaml"
    f.write_text(f"preset: 3rus\nm1: {text}\n")
    assert load_robot(str(f)).m1 == pytest.approx(value, rel=0, abs=0)


def test_a_quoted_number_is_text_and_refused_naming_the_field(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text('preset: 3rus\nm1: "4.2e-1"\n')
    with pytest.raises(DescriptionError, match=r"field 'm1'.*not a number \(write it without quotes\)"):
        load_robot(str(f))
