import numpy as np
import pytest

from gradnav.navconfig import ConfigError, load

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
