import tomllib

import numpy as np
import pytest

from gradnav.estimation.navconfig import ConfigError, NavConfig, load
from gradnav.model.errormodels import ERROR_MODELS

GOOD = """
[position]
latitude_deg = 47.269
height_m = 5.0
ellipsoid = "GRS80"
[field]
model = "paper"
[sensors]
arms_m = [1.001, 1.001, 1.001]
sample_step_s = 0.01
[prior]
t0_s = 0.0
omega0 = [1e-7, 2e-7, 3e-7]
[estimate]
error_model = "arm_lengths"
"""


def write(tmp_path, text):
    p = tmp_path / "nav.toml"
    p.write_text(text)
    return p


def test_reads_the_world_file(tmp_path):
    cfg = load(write(tmp_path, GOOD))
    assert cfg.error_model == "arm_lengths" and cfg.U is None
    np.testing.assert_allclose(cfg.arms_m, 1.001)
    assert cfg.quadrature_order == 6 and cfg.epoch_step_s == 0.12
    assert cfg.replace(extra_unknowns=True).extra_unknowns


@pytest.mark.parametrize("old,new,match", [
    ('error_model = "arm_lengths"', 'error_model = "scales"', r"\[estimate\] error_model"),
    ("arms_m = [1.001, 1.001, 1.001]", "arms_m = [1.0, 1.0]", r"\[sensors\] arms_m.*shape"),
    ("arms_m = [1.001, 1.001, 1.001]", "arms_m = [1.0, -1.0, 1.0]", r"arms_m: must be positive"),
    ("latitude_deg = 47.269", "", r"\[position\] latitude_deg: missing"),
    ('model = "paper"', 'model = "paper"\nU = [[1e-10,0,0],[0,0,0],[0,0,0]]', r"trace 0"),
    ('model = "paper"', 'model = "egm2008"', r"\[field\] model"),
    ("sample_step_s = 0.01", "sample_step_s = 0", r"sample_step_s: must be positive"),
    ("omega0 = [1e-7, 2e-7, 3e-7]", 'omega0 = "fast"', r"\[prior\] omega0"),
])
def test_errors_name_file_and_field(tmp_path, old, new, match):
    p = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError, match=match) as exc:
        load(p)
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(write(tmp_path, "[position\n"))


def test_toml_round_trip_keeps_every_field(tmp_path):
    """to_toml -> from_toml gives the same config, with optional entries and all defaults."""
    u = np.array([[1e-10, 2e-11, 0.0], [2e-11, -3e-10, 0.0], [0.0, 0.0, 2e-10]])
    hint = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    cfg = load(write(tmp_path, GOOD)).replace(U=u, hint_mat_je=hint, quadrature_order=8,
                                               segments_s=(2.0, 7.0), ellipsoid="WGS84")
    text = cfg.to_toml()
    back = NavConfig.from_toml(text)
    assert back.to_dict() == cfg.to_dict()
    np.testing.assert_array_equal(back.U, u)
    np.testing.assert_array_equal(back.hint_mat_je, hint)
    assert back.segments_s == (2.0, 7.0) and back.quadrature_order == 8
    assert back.ellipsoid == "WGS84" and back.epoch_step_s == 0.12
    # every entry is written: the file says what the navigator was told, defaults included
    d = tomllib.loads(text)
    assert d["estimate"]["max_condition"] == 1e6 and d["field"]["model"] == "paper"
    # a config without the optional entries leaves them out, and reads back as None
    plain = load(write(tmp_path, GOOD))
    assert "U" not in plain.to_dict()["field"] and "hint_mat_je" not in plain.to_dict()["estimate"]
    again = NavConfig.from_dict(plain.to_dict())
    assert again.U is None and again.hint_mat_je is None
    assert again.to_dict() == plain.to_dict()
    p = tmp_path / "written.toml"
    p.write_text(text)
    assert load(p).to_dict() == cfg.to_dict() and load(p).source == str(p)


@pytest.mark.parametrize("old,new,message", [
    ("[estimate]", "[estimat]",
     "[estimat]: unknown table (known: position, field, sensors, prior, estimate)"),
    ('error_model = "arm_lengths"', 'error_model = "arm_lengths"\nquadrature_ordr = 8',
     "[estimate] quadrature_ordr: unknown key"),
    ("height_m = 5.0", "height_m = 5.0\nlatitude = 47.0", "[position] latitude: unknown key"),
])
def test_unknown_tables_and_keys_are_refused(tmp_path, old, new, message):
    p = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError) as exc:
        load(p)
    assert str(exc.value) == f"{p}: {message}"


def test_error_model_is_checked_against_the_registry(tmp_path):
    p = write(tmp_path, GOOD.replace('"arm_lengths"', '"scales"'))
    with pytest.raises(ConfigError) as exc:
        load(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: [estimate] error_model: unknown error model 'scales': "
                          "registered are ")
    assert set(ERROR_MODELS.names()) <= set(msg.split(": registered are ")[1].split(", "))
    assert load(write(tmp_path, GOOD.replace('"arm_lengths"', '"biases"'))).error_model == "biases"


def test_replace_validates_and_refuses_unknown_fields(tmp_path):
    cfg = load(write(tmp_path, GOOD))
    with pytest.raises(TypeError, match="no field quadrature_ordr"):
        cfg.replace(quadrature_ordr=8)
    with pytest.raises(ConfigError, match=r"\[estimate\] quadrature_order: must be one of"):
        cfg.replace(quadrature_order=7)
    assert cfg.replace(t0_s=3.0).t0_s == 3.0 and cfg.replace(t0_s=3.0).source == cfg.source


def test_budget_scale_scales_the_calibration_budget_and_needs_a_budget(tmp_path):
    from gradnav.model.errormodels import Calibration

    cal = GOOD.replace('"arm_lengths"', '"calibration"\nbudget_scale = 1e-3')
    model = load(write(tmp_path, cal)).build_error_model()
    tol = model.tolerance
    # the oracle: the model's BUDGET, by block (beta 9, G 27, H 27 with its diagonal kept)
    assert np.all(tol[:9] == 1e-3 * Calibration.BUDGET["beta"])
    assert np.all(tol[9:36] == 1e-3 * Calibration.BUDGET["G"])
    h = tol[36:].reshape(3, 3, 3)
    assert np.all(h[:, range(3), range(3)] == Calibration.BUDGET["H_diag"])
    assert np.count_nonzero(h == 1e-3 * Calibration.BUDGET["H"]) == 18
    assert load(write(tmp_path, GOOD)).budget_scale == 1.0  # the default: the budget as is
    p = write(tmp_path, GOOD + "budget_scale = 0.5\n")
    with pytest.raises(ConfigError) as exc:
        load(p)
    assert str(exc.value) == (f"{p}: [estimate] budget_scale: error model 'arm_lengths' has "
                              "no a priori budget to scale (budget_scale = 0.5)")
    with pytest.raises(ConfigError, match=r"\[estimate\] budget_scale: must be positive"):
        load(write(tmp_path, cal.replace("1e-3", "0")))
