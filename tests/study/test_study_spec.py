"""A study spec is validated field by field: every error names the field (dotted path)."""
import pytest

from delta_core.study import SpecError, spec_from_mapping
from delta_core.study.sampling import all_rows, cell_spec

BASE = dict(robot="3rus", duration=0.2, t_from=0.1, samples=2, seed=3)


@pytest.mark.parametrize("change, field", [
    (dict(bogus=1), "bogus"),
    (dict(duration=-1.0), "duration"),
    (dict(t_from=5.0), "t_from"),
    (dict(samples=0), "samples"),
    (dict(seed=-2), "seed"),
    (dict(controller="lqr"), "controller"),
    (dict(design_model=3), "design_model"),
    (dict(gains="no-such-gains-file.yaml"), "gains"),
    (dict(robot="no-such-robot"), "robot"),
    (dict(uncertainty=dict(mass=2.0)), "uncertainty.mass"),
    (dict(uncertainty=dict(payload=[0.3, 0.1])), "uncertainty.payload"),
    (dict(uncertainty=dict(viscous=[0.0, 0.1, 0.2])), "uncertainty.viscous"),
    (dict(uncertainty=dict(delay="yes")), "uncertainty.delay"),
    (dict(uncertainty=dict(friction=1)), "uncertainty.friction"),
    (dict(grid=dict(controller=["pd", "nope"])), "grid.controller[1]"),
    (dict(grid={"uncertainty.mass": [0.1, -0.1]}), "grid.uncertainty.mass[1]"),
    (dict(grid=dict(colour=["red"])), "grid.colour[0]"),
    (dict(grid=dict(controller=[])), "grid.controller"),
    (dict(controller="pd", grid=dict(controller=["pd", "smc"])), "grid.controller"),
])
def test_bad_field_is_named(change, field):
    with pytest.raises(SpecError) as exc:
        spec_from_mapping({**BASE, **change})
    assert exc.value.field == field, str(exc.value)
    assert field in str(exc.value)


def test_grid_cells_and_rows():
    spec = spec_from_mapping({**BASE, "grid": {"controller": ["pd", "smc"], "uncertainty.mass": [0.1, 0.2, 0.3]}})
    assert (spec.cells, spec.runs) == (6, 12)
    rows = all_rows(spec)
    # last axis fastest; each cell repeated `samples` times
    assert [(r.controller, r.mass_spread) for r in rows[::2]] == [
        ("pd", 0.1), ("pd", 0.2), ("pd", 0.3), ("smc", 0.1), ("smc", 0.2), ("smc", 0.3)]
    assert cell_spec(spec, 4).uncertainty.mass == 0.2
    for r in rows:   # the drawn factors respect the cell's spread
        assert all(abs(f - 1) <= r.mass_spread for f in r.mass_factor)
