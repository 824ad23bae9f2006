"""A two-field grid over any fields draws its heatmap: a top-level field (duration) or an index
(initial_state[0]) was an IndexError in _scenario_value, after the sweep had flown."""

import textwrap

import pytest

from planquad.cli.app import _scenario_value, main

BASE = textwrap.dedent("""\
    name: grid
    duration: 0.02
    timestep: 0.001
    trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
    initial_state: [0, 0, 0, 0, 0, 0]
    controller: {feedback: lqr}
    """)


@pytest.mark.parametrize("grid", ['{duration: [0.01, 0.02], plant.mass: [1, 2]}',
                                  '{"initial_state[0]": [0, 0.01], plant.mass: [1, 2]}'])
def test_a_grid_over_a_top_level_or_indexed_field_draws_its_heatmap(tmp_path, grid, capsys):
    (tmp_path / "s.yaml").write_text(BASE + f"sweep: {{grid: {grid}}}\n")
    code = main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "heatmap.png").is_file()


def test_the_scenarios_own_value_of_any_field():
    import planquad

    scenario = planquad.parse_scenario(BASE)
    assert _scenario_value(scenario, "duration") == 0.02
    assert _scenario_value(scenario, "initial_state[0]") == 0.0
    assert _scenario_value(scenario, "plant.mass") == scenario.plant.mass
    assert _scenario_value(scenario, "controller.Q[0]") is None        # not in the text
    assert _scenario_value(scenario, "initial_state[9]") is None
