from click.testing import CliRunner

from rrnn.cli import main


def test_info_prints_the_robot():
    result = CliRunner().invoke(main, ["info"])
    assert result.exit_code == 0, result.output
    assert "iiwa_joint_7" in result.output
    assert "tip at θ0 (m)" in result.output


def test_info_bad_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot")
    result = CliRunner().invoke(main, ["info", "--urdf", str(bad)])
    assert result.exit_code == 2
    assert "bad.urdf" in result.output and "Traceback" not in result.output
