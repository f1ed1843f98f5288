"""Profiles: shipped files, composition, sources, and the map file's treatment of bad input."""

import json
from dataclasses import fields

import pytest

from quadsim.cli import main
from quadsim.errors import ProfileError
from quadsim.profiles import load_profile, shipped_profiles, with_value
from quadsim.profiles.schema import Profile, parameter_keys


def _set_keys(layer: dict, prefix: str = "") -> list[str]:
    """The dotted parameter keys a raw profile file sets."""
    keys = []
    for k, v in layer.items():
        if prefix == "" and k in ("description", "seed", "sources", "comment"):
            continue
        if isinstance(v, dict):
            keys += _set_keys(v, f"{prefix}{k}.")
        else:
            keys.append(prefix + k)
    return keys


def test_the_four_issue_profiles_are_shipped_and_ideal_is_the_default():
    names = {p.stem for p in shipped_profiles()}
    assert {"ideal", "lab", "windy", "low_battery"} <= names
    assert load_profile() == load_profile("ideal") == Profile()
    assert load_profile("ideal").is_ideal
    for name in names - {"ideal"}:
        assert not load_profile(name).is_ideal, name


@pytest.mark.parametrize("path", shipped_profiles(), ids=lambda p: p.stem)
def test_every_parameter_of_a_shipped_profile_has_a_source(path):
    data = json.loads(path.read_text())
    keys = [k for k in _set_keys(data) if k != "estimator"] + (["estimator.type"] if isinstance(data.get("estimator"), str) else [])
    missing = [k for k in keys if k not in data.get("sources", {})]
    assert not missing, f"{path.name}: no source for {missing}"
    assert data["description"]


def test_later_profiles_override_earlier_ones_key_by_key(tmp_path):
    extra = tmp_path / "gust.json"
    extra.write_text(json.dumps({"wind": {"steady": [0, 3, 0]}, "payload": {"mass": 0.001}, "seed": 7}))
    p = load_profile("lab", "windy", str(extra))
    assert p.names == ("lab", "windy", "gust")
    assert p.wind.steady == (0.0, 3.0, 0.0)            # from gust.json
    assert p.wind.gusts.speed == 1.5                   # from windy, untouched by gust.json
    assert p.payload.mass == 0.001 and p.seed == 7
    assert p.architecture == "offboard"                # from lab
    assert p.sources["payload.mass"].startswith("The report")  # the sources merge too


def test_a_dict_is_a_profile_and_the_estimator_has_a_shorthand():
    p = load_profile({"estimator": "kalman", "mocap": {"rate": 100}})
    assert p.estimator.type == "kalman" and p.mocap.rate == 100.0


@pytest.mark.parametrize("data, match", [
    ({"wnd": {}}, r"unknown key 'wnd' \(did you mean 'wind'\?\)"),
    ({"aero": {"kd": 1e-6}}, r"unknown key 'aero.kd' \(did you mean 'aero.k_d'\?\)"),
    ({"aero": {"k_d": -1}}, r"key 'aero.k_d' must be >= 0 kg/rad, got -1"),
    ({"aero": {"rotor_drag": 1}}, r"key 'aero.rotor_drag' must be true or false, got number 1"),
    ({"wind": {"steady": [1, 2]}}, r"key 'wind.steady' must be a list of 3 numbers \(m/s\), got a list of 2"),
    ({"wind": {"zones": [{"extents": [1, 0, 0, 1, 0, 1]}]}}, r"key 'wind.zones\[0\].extents': xmin 1 must be less than xmax 0"),
    ({"mocap": {"dropout": 1.5}}, r"key 'mocap.dropout' must be <= 0.99, got 1.5"),
    ({"mocap": {"rate": 0}}, r"key 'mocap.rate' must be > 0 Hz"),
    ({"estimator": "kalmann"}, r"key 'estimator.type' must be one of truth, kalman, kalman_imu, got string \"kalmann\" \(did you mean 'kalman'\?\)"),
    ({"architecture": "off"}, r"key 'architecture' must be one of onboard, offboard"),
    ({"seed": -1}, r"key 'seed' must be a non-negative whole number"),
    ({"sources": {"aero.kd": "x"}}, r"key 'sources.aero.kd' names no parameter \(did you mean 'aero.k_d'\?\)"),
    ({"motors": {"thrust_scale": [1, 1, 1, True]}}, r"key 'motors.thrust_scale\[3\]' must be a number"),
])
def test_bad_keys_and_values_name_the_file_the_key_and_the_fix(tmp_path, data, match):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ProfileError, match=f"^{path}: " + match):
        load_profile(str(path))


def test_bad_json_and_missing_files(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text('{"payload": {"mass": NaN}}')
    with pytest.raises(ProfileError, match="'NaN' is not a finite number"):
        load_profile(str(path))
    path.write_text('{"payload": ')
    with pytest.raises(ProfileError, match="invalid JSON at line 1"):
        load_profile(str(path))
    with pytest.raises(ProfileError, match=r"no such file or shipped profile \(shipped profiles: ideal, lab"):
        load_profile("labb")


def test_with_value_sets_one_numeric_key_and_checks_it():
    p = with_value(load_profile("lab"), "wind.steady.0", 3.0)
    assert p.wind.steady == (3.0, 0.0, 0.0) and p.payload.mass == 0.0046 and p.names == ("lab",)
    assert with_value(p, "payload.mass", 0.01).payload.mass == 0.01
    with pytest.raises(ProfileError, match="must be >= 0"):
        with_value(p, "payload.mass", -1.0)
    with pytest.raises(ProfileError, match=r"no such key \(did you mean 'payload.mass'\?\)"):
        with_value(p, "payload.mas", 1.0)


def test_every_schema_key_is_a_field():
    keys = parameter_keys()
    assert "aero.k_d" in keys and "wind.gusts.speed" in keys and "architecture" in keys
    assert "seed" not in keys and "description" not in keys
    assert {f.name for f in fields(Profile)} >= {"payload", "aero", "wind", "motors", "battery", "mocap", "imu",
                                                 "estimator", "architecture", "seed"}


def test_profiles_command_lists_and_shows(capsys, tmp_path):
    assert main(["profiles"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("ideal", "lab", "windy", "low_battery"))
    assert main(["profiles", "lab", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["payload"]["mass"] == 0.0046 and shown["architecture"] == "offboard"
    bad = tmp_path / "bad.json"
    bad.write_text('{"paylod": {}}')
    assert main(["profiles", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'payload'" in err


@pytest.mark.parametrize("layer, inert", [({"wind": {"steady": [3.0, 0.0, 0.0]}, "aero": {"rotor_drag": False}},
                                           "the wind"),
                                          ({"mocap": {"rate": 100.0}}, "the mocap settings")])
def test_a_setting_that_other_settings_leave_inert_is_a_warning(layer, inert):
    with pytest.warns(UserWarning, match=f"{inert} .* or it changes nothing|{inert} reach"):
        load_profile(layer)


@pytest.mark.parametrize("name", ["ideal", "lab", "windy", "low_battery"])
def test_no_shipped_profile_has_an_inert_setting(name, recwarn):
    load_profile(name)
    assert not [w for w in recwarn if "changes nothing" in str(w.message)]
