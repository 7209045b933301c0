import math

import pytest

from uotcs_core import PARAM_NAMES, Params, load_params, save_params


def test_defaults_are_valid_and_floats():
    p = Params()
    assert all(isinstance(getattr(p, n), float) for n in PARAM_NAMES)
    assert p.as_array().shape == (len(PARAM_NAMES),)
    assert not p.as_array().flags.writeable


@pytest.mark.parametrize("field", ["Laf", "Lw", "Lh", "h", "mp", "mc", "g"])
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_positive_fields_reject_zero_and_negative(field, bad):
    with pytest.raises(ValueError, match=rf"Params\.{field} must be > 0.*{bad}"):
        Params(**{field: bad})


@pytest.mark.parametrize("field", ["ma", "mh", "Ixc", "Izh"])
def test_non_negative_fields(field):
    Params(**{field: 0.0})
    with pytest.raises(ValueError, match=rf"Params\.{field} must be >= 0"):
        Params(**{field: -0.1})


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(bad):
    with pytest.raises(ValueError, match=r"Params\.Lc must be finite"):
        Params(Lc=bad)


def test_type_errors():
    with pytest.raises(TypeError, match="Params.mc must be a number"):
        Params(mc="heavy")
    with pytest.raises(TypeError):
        Params(mc=True)


def test_replace_validates_and_rejects_unknown_names():
    assert Params().replace(Lw=0.3).Lw == 0.3
    with pytest.raises(ValueError, match="unknown parameter.*'Lx'.*valid names"):
        Params().replace(Lx=1.0)
    with pytest.raises(ValueError, match="Params.Lw must be > 0"):
        Params().replace(Lw=-0.2)


def test_second_model_zeroes_beam_and_pendulum_only():
    p = Params()
    s = p.second_model()
    for n in ("ma", "mh", "Ixa", "Iya", "Iza", "Ixh", "Iyh", "Izh"):
        assert getattr(s, n) == 0.0
    for n in ("mc", "mp", "Ixc", "Izc", "Ixp", "Izp", "Laf", "Lw"):
        assert getattr(s, n) == getattr(p, n)
    assert s.is_second_model and not p.is_second_model


def test_toml_round_trip(tmp_path):
    p = Params().replace(Lw=0.25, mc=3.1234567891234)
    path = tmp_path / "rig.toml"
    save_params(p, path)
    assert load_params(path) == p


def test_toml_partial_flat_and_second_model(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text('model = "second"\nLw = 0.3\n')
    p = load_params(path)
    assert p.Lw == 0.3 and p.is_second_model


def test_toml_unknown_key_lists_valid_ones(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[params]\nLw = 0.3\nlength = 2\n")
    with pytest.raises(ValueError, match=r"rig.toml: unknown key\(s\) \['length'\]; valid keys are \['Laf'"):
        load_params(path)


def test_toml_bad_value_names_file_and_field(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[params]\nmc = -2.0\n")
    with pytest.raises(ValueError, match=r"rig.toml: Params.mc must be > 0"):
        load_params(path)
    path.write_text("[params\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_params(path)
    path.write_text('model = "third"\n')
    with pytest.raises(ValueError, match="model = 'third' is not allowed"):
        load_params(path)
