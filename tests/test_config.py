import pytest

from navgis.config import NavgisConfig, config_from_dict, dump_config, load_config
from navgis.errors import ConfigError


def test_defaults_match_the_thesis_vehicle_with_navgis_s_methods():
    c = NavgisConfig()
    assert c.vehicle.max_step_m == 0.15
    assert c.terrain.method == "grid"


def test_misspelt_key_is_named_with_a_suggestion(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[vehicle]\nmax_stp_m = 0.2\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    msg = str(err.value)
    assert "vehicle.max_stp_m" in msg and "max_step_m" in msg and str(p) in msg


def test_unknown_section_and_bad_value_are_reported():
    with pytest.raises(ConfigError, match="terain"):
        config_from_dict({"terain": {}})
    with pytest.raises(ConfigError, match="georef.gamma_deg"):
        config_from_dict({"georef": {"gamma_deg": "north"}})
    with pytest.raises(ConfigError, match="vehicle.max_step_m"):
        config_from_dict({"vehicle": {"max_step_m": -1}})


def test_set_overrides_and_bare_words(tmp_path):
    c = load_config(None, ["vehicle.max_step_m=0.1", "polygons.hull=concave"])
    assert c.vehicle.max_step_m == 0.1
    assert c.polygons.hull == "concave"
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_config(None, ["novalue"])


def test_invalid_toml_and_missing_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[vehicle\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")


def test_dump_reads_back_to_the_same_config(tmp_path):
    c = load_config(None, ["vehicle.width_m=0.7", "georef.gamma_deg=12.5"])
    text = dump_config(c)
    assert "# Vehicle width" in text  # descriptions travel as comments
    p = tmp_path / "dump.toml"
    p.write_text(text)
    assert load_config(p) == c


def test_the_retired_clearance_key_is_gone_but_old_files_still_load(tmp_path):
    """vehicle.clearance_m did nothing; it is no longer a key, and a project that has it loads."""
    from navgis.config import NavgisConfig, load_config

    assert "clearance_m" not in NavgisConfig().vehicle.model_dump()
    old = tmp_path / "old.toml"
    old.write_text("[vehicle]\nclearance_m = 0.1\nmax_step_m = 0.12\n")
    assert load_config(old).vehicle.max_step_m == 0.12
