"""run_scenario gives the Rust figures of the shipped scenarios."""

import numpy as np
import pytest

import windup


@pytest.mark.parametrize(
    "name, compensated, uncompensated",
    # The paper's two examples: the figures of scenarios/README.md and of `windup reproduce`.
    [("rate-limit", 0.0113, 1.5404), ("position-limit", 0.7592, 8.4194)],
)
def test_the_papers_examples(scenarios, name, compensated, uncompensated):
    run = windup.run_scenario(scenarios / f"{name}.toml")
    assert run["name"] == name and run["plant"] == "elbow-arm"
    summary = run["summary"]["examples"][0]
    assert round(summary["max_position_error"]["compensated"], 4) == compensated
    assert round(summary["max_position_error"]["uncompensated"], 4) == uncompensated
    assert summary["admissible"] is True
    cols = run["columns"]
    assert np.max(cols["compensated_position_error"]) == summary["max_position_error"]["compensated"]
    assert len(run["saturated"]) == len(cols["sample"]) == 51
    assert f"{name}: max position error" in run["text"]


def test_a_multirotor_scenario_compares_every_allocator(scenarios):
    run = windup.run_scenario(scenarios / "hexacopter-motor-failure.toml")
    names = [a["allocator"] for a in run["summary"]["allocators"]]
    assert names == ["clip", "windup", "active-set", "px4-desaturation"]
    assert np.max(run["columns"]["uncompensated_output_error"]) == run["summary"]["summary"]["max_output_error"]["uncompensated"]


def test_a_refused_scenario_raises_value_error_with_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 't'\n[plant]\nkind = 'linear'\neffectiveness = [[1.0]]\n"
                   "[limits]\nlower = [-1.0]\nupper = [1.0]\n[weights]\nq = [1.0]\nr = [0.1]\n"
                   "[trajectory]\ndt = -0.1\nsegment_duration = 1.0\nwaypoints = [[0.0], [1.0]]\n")
    with pytest.raises(ValueError, match=r"bad.toml:\d+: trajectory.dt"):
        windup.run_scenario(bad)
    with pytest.raises(ValueError, match="No such file"):
        windup.run_scenario(tmp_path / "missing.toml")
