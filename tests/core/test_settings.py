"""The settings layer: defaults, parsing, ranges, unknown keys, JSON."""

import dataclasses

import pytest

from fbr_core.errors import InputError
from fbr_core.experiment.settings import FIELDS, Settings, parse_assignment, settings_from_json


def test_dataclass_defaults_equal_field_table():
    s = Settings()
    for spec in FIELDS:
        assert getattr(s, spec.key) == spec.default, spec.key
    assert [f.name for f in dataclasses.fields(Settings)] == [f.key for f in FIELDS]


def test_strings_are_parsed():
    s = Settings.from_mapping({"p": "6", "alpha": "1.5", "method": "upwind2", "S_star0": "auto"})
    assert s.p == 6 and isinstance(s.p, int) and s.alpha == 1.5 and s.S_star0 is None


@pytest.mark.parametrize("key,value", [
    ("p", 0), ("p", 2.5), ("p", True), ("alpha", -1), ("beta", "inf"), ("N", 1), ("A", 0), ("F0", -0.1),
    ("Sin0", -1), ("t_end", 0), ("dt_out", 0), ("method", "spectral"), ("init", "cold"), ("kd", "nan"),
])
def test_out_of_range_values_name_key_and_range(key, value):
    with pytest.raises(InputError) as info:
        Settings.from_mapping({key: value})
    assert info.value.key == key
    assert key in str(info.value)


def test_cross_field_rules():
    with pytest.raises(InputError, match="mumax"):
        Settings(mumax=0.04)
    with pytest.raises(InputError, match="Sin_t1"):
        Settings(Sin_t0=10, Sin_t1=5)
    with pytest.raises(InputError, match="dt_out"):
        Settings(t_end=1, dt_out=2)


def test_unknown_key_lists_the_keys():
    with pytest.raises(InputError, match="unknown key") as info:
        Settings.from_mapping({"lambda": 2})
    assert "alpha" in str(info.value)


def test_assignment_parsing():
    assert parse_assignment("p=4") == ("p", "4")
    assert parse_assignment(" S_star0 = 0.26 ") == ("S_star0", "0.26")
    with pytest.raises(InputError):
        parse_assignment("p")
    with pytest.raises(InputError):
        parse_assignment("=4")


def test_json_round_trip_and_malformed_json_position():
    s = Settings(p=6, method="upwind1", S_star1=0.26)
    assert settings_from_json(s.to_json()) == s
    with pytest.raises(InputError, match=r"line 2, column"):
        settings_from_json('{"p": 4,\n "alpha": }')
    with pytest.raises(InputError, match="JSON object"):
        settings_from_json("[1, 2]")


def test_plant_as_model_puts_the_plant_scheme_its_fields_and_its_dispersion_in_the_models_place():
    from fbr_core.experiment.build import plant_as_model
    from fbr_core.experiment.scenarios import SCENARIOS

    replace = dataclasses.replace
    s = SCENARIOS["fig5"].settings()
    assert plant_as_model(s) is s  # plant = same: the model is the plant
    on = plant_as_model(replace(s, plant="collocation", plant_p=7, plant_alpha=1.0, plant_beta=1.0))
    assert (on.method, on.p, on.alpha, on.beta, on.plant, on.Dax) == ("collocation", 7, 1.0, 1.0, "same", 0.0)
    assert plant_as_model(replace(s, method="upwind1", Dax=0.01, plant="upwind2")).Dax == 0.01  # auto: the bed's
    up = plant_as_model(replace(s, plant="upwind2", plant_N=400, plant_Dax=0.05, N=20))
    assert (up.method, up.N, up.Dax) == ("upwind2", 400, 0.05)
    assert (up.p, up.alpha, up.beta) == (s.p, s.alpha, s.beta)  # the model's own fields stay (unused)


@pytest.mark.parametrize("text", ["٣", "१.५", "１．５", "3\u0663"])
def test_a_number_in_other_digits_is_refused_naming_the_digits(text):
    with pytest.raises(InputError, match="written with the digits 0-9"):
        Settings.from_mapping({"lam": text})


def test_a_settings_file_with_a_key_given_twice_is_refused():
    with pytest.raises(InputError, match=r"each key once \('p' is given twice\)"):
        settings_from_json('{"p": 4, "alpha": 1, "p": 6}')
    assert settings_from_json('{"p": 6, "alpha": 1}').p == 6


def test_a_death_rate_so_small_that_the_steady_ratio_overflows_is_refused_naming_kd():
    with pytest.raises(InputError, match=r"kd=5e-324 is not allowed: a death rate whose steady ratio"):
        Settings(kd=5e-324)
    Settings(kd=1e-6)
