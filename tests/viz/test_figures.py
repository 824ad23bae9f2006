"""`planquad.plots` on real logs from `planquad run`: files, the data behind every curve, errors."""

import dataclasses
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from planquad.vehicle.mixer import thrust_from_input
from planquad.errors import PlotError
from planquad.viz.figures import FIGURES, build_figures, load_logs, nominal_arm, plot_logs
from planquad.logs.reader import read_log

CASE_A = """\
name: small_a
duration: 2.0
controller: {feedback: none}
"""
CASE_B = """\
name: small_b
duration: 2.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""
STEPS = 2000          # 2.0 s at the default 1 ms
ARM_ROUNDING = 1e-12  # the arm fitted from logged floats; the nominal arm is exactly 1


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, pathlib.Path]:
    """Case A-like and Case B-like 2 s logs, written by the real command."""
    folder = tmp_path_factory.mktemp("logs")
    paths = {}
    for name, text in (("a", CASE_A), ("b", CASE_B)):
        scenario, log = folder / f"{name}.yaml", folder / f"{name}.mcap"
        scenario.write_text(text)
        result = subprocess.run([sys.executable, "-m", "planquad.cli", "run", str(scenario),
                                 "--log", str(log)], cwd=REPO, capture_output=True, text=True,
                                timeout=120)
        assert result.returncode == 0, result.stderr
        paths[name] = log
    return paths


@pytest.fixture(scope="module")
def overlay(logs):
    """The figures of both logs overlaid, and the logs as read back independently."""
    return build_figures(load_logs([logs["a"], logs["b"]])), [read_log(logs[k]) for k in "ab"]


def _lines(fig, axes_index: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {line.get_label(): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
            for line in fig.axes[axes_index].get_lines()}


def _assert_line(fig, axes_index, label, x, y):
    xs, ys = _lines(fig, axes_index)[label]
    np.testing.assert_array_equal(xs, x)
    np.testing.assert_array_equal(ys, y)


def test_five_pngs_for_each_log_and_for_the_overlay(logs, tmp_path):
    for name, paths in (("a", [logs["a"]]), ("b", [logs["b"]]), ("ab", [logs["a"], logs["b"]])):
        result = plot_logs(paths, tmp_path / name)
        assert [p.name for p in result.written] == [f"{stem}.png" for stem in FIGURES]
        for png in result.written:
            data = png.read_bytes()
            assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 20_000, png
        assert result.notes == []


def test_every_state_and_reference_curve_is_the_logged_series(overlay):
    figs, runs = overlay
    for label, run in zip(("small_a", "small_b"), runs):
        s = run.steps
        assert len(s) == STEPS
        for i in range(6):   # fig2: reference states, then the path
            _assert_line(figs["fig2_reference"], i, f"{label} reference", s.t, s.x_ref[:, i])
        _assert_line(figs["fig2_reference"], 6, f"{label} reference", s.x_ref[:, 0], s.x_ref[:, 2])
        for k, i in enumerate((0, 2)):   # fig4: X(t), Z(t), then the path
            _assert_line(figs["fig4_output"], k, label, s.t, s.x[:, i])
            _assert_line(figs["fig4_output"], k, f"{label} reference", s.t, s.x_ref[:, i])
        _assert_line(figs["fig4_output"], 2, label, s.x[:, 0], s.x[:, 2])
        _assert_line(figs["fig4_output"], 2, f"{label} reference", s.x_ref[:, 0], s.x_ref[:, 2])
        for k, i in enumerate((0, 2, 4)):
            _assert_line(figs["fig5_tracking_error"], k, label, s.t, s.x[:, i] - s.x_ref[:, i])
        for k in (0, 1):
            _assert_line(figs["fig6_feedback_vs_feedforward"], k, f"{label} total (commanded)",
                         s.t, s.thrust_cmd[:, k])


def test_feedforward_thrusts_use_the_nominal_arm_not_the_plants(overlay, logs):
    figs, runs = overlay
    plotted = load_logs([logs["a"], logs["b"]])
    for p, run in zip(plotted, runs):
        # Case B's plant arm is 1.01; the controller (and so the plot) mixes with the nominal 1.
        assert p.arm == pytest.approx(1.0, abs=ARM_ROUNDING)
        s, f_ff = run.steps, thrust_from_input(run.steps.u_ff, p.arm)
        label = f"{p.label} feedforward (ℓ = 1 m)"
        for k in (0, 1):
            _assert_line(figs["fig3_feedforward"], k, label, s.t, s.u_ff[:, k])
            _assert_line(figs["fig3_feedforward"], 2 + k, label, s.t, f_ff[:, k])
            _assert_line(figs["fig6_feedback_vs_feedforward"], k, f"{p.label} feedforward",
                         s.t, f_ff[:, k])
    # Independent check of the mix: without feedback (Case A) the total *is* the feedforward.
    a = runs[0].steps
    np.testing.assert_allclose(thrust_from_input(a.u_ff, 1.0), a.thrust_cmd, rtol=0, atol=1e-15)
    assert np.abs(runs[1].steps.thrust_cmd - thrust_from_input(runs[1].steps.u_ff, 1.0)).max() > 0.1


def test_overlay_draws_one_curve_per_log_in_distinct_colours(overlay):
    figs, _ = overlay
    for name, fig in figs.items():
        for ax in fig.axes:
            labels = [line.get_label() for line in ax.get_lines()]
            a = [x for x in labels if x.startswith("small_a")]
            b = [x for x in labels if x.startswith("small_b")]
            if name == "fig7_lyapunov_margin":    # κ⁺ exists only for the LQR log
                assert len(a) >= 1 and len(b) >= 1 and len(a) + len(b) == len(labels), labels
                continue
            assert len(a) == len(b) >= 1 and len(a) + len(b) == len(labels), (name, labels)
            assert len(set(a)) == len(a)   # reference and plant once each per log
            colours = {line.get_label()[:7]: line.get_color() for line in ax.get_lines()}
            assert colours["small_a"] != colours["small_b"]
        assert fig.get_suptitle().startswith(FIGURES[name])


def test_labels_given_and_same_scenario_names_told_apart(logs, tmp_path):
    copy = tmp_path / "again.mcap"
    shutil.copy(logs["a"], copy)
    assert [p.label for p in load_logs([logs["a"], copy])] == ["small_a (a.mcap)",
                                                               "small_a (again.mcap)"]
    assert [p.label for p in load_logs([logs["a"]], labels=["Case A"])] == ["Case A"]
    with pytest.raises(PlotError, match="expected one per log"):
        load_logs([logs["a"]], labels=["x", "y"])


def test_existing_pngs_are_not_overwritten_without_force(logs, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    precious = out / "fig4_output.png"
    precious.write_bytes(b"precious")
    with pytest.raises(PlotError, match="fig4_output.png: exists; pass --force") as error:
        plot_logs([logs["a"]], out)
    assert error.value.exit_code == 2
    assert precious.read_bytes() == b"precious" and sorted(out.iterdir()) == [precious]
    plot_logs([logs["a"]], out, force=True)
    assert precious.read_bytes().startswith(b"\x89PNG")


def test_output_folder_is_created_but_a_file_is_refused(logs, tmp_path):
    assert plot_logs([logs["a"]], tmp_path / "new" / "deeper").written[0].exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(PlotError, match="is not a directory"):
        plot_logs([logs["a"]], tmp_path / "file")


def test_a_file_that_is_not_mcap_is_one_line_naming_it(tmp_path):
    bogus = tmp_path / "notes.mcap"
    bogus.write_text("not a log\n")
    with pytest.raises(PlotError) as error:
        plot_logs([bogus], tmp_path / "out")
    message = str(error.value)
    assert message.startswith(f"{bogus}: ") and "not an MCAP file" in message and "\n" not in message
    assert error.value.exit_code == 2 and not (tmp_path / "out").exists()
    with pytest.raises(PlotError, match="no such log file"):
        plot_logs([tmp_path / "missing.mcap"], tmp_path / "out")


def test_a_truncated_log_plots_the_recovered_steps_and_says_how_many(logs, tmp_path):
    data = logs["b"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])   # as if the run were killed half way
    recovered = len(read_log(cut).steps)
    assert 0 < recovered < STEPS
    result = plot_logs([logs["a"], cut], tmp_path / "out")
    assert result.notes == [f"{cut}: truncated log (no summary), recovered {recovered} steps"]
    assert [p.recovered for p in result.logs] == [None, recovered]
    figs = build_figures(result.logs)
    for fig in figs.values():
        assert f"small_b: truncated log, recovered {recovered} steps" in fig.get_suptitle()
    _assert_line(figs["fig4_output"], 0, "small_b", read_log(cut).steps.t, read_log(cut).steps.x[:, 0])


def test_a_log_cut_before_its_first_chunk_has_no_steps(logs, tmp_path):
    cut = tmp_path / "stub.mcap"
    cut.write_bytes(logs["b"].read_bytes()[:20_000])   # header and attachments, no step chunk
    with pytest.raises(PlotError, match=r"stub.mcap: no /planquad/step messages"):
        plot_logs([cut], tmp_path / "out")


def test_arm_falls_back_to_the_metadata_when_no_moment_was_commanded(logs):
    """No scenario is parsed to draw a figure: the arm the run recorded in its metadata."""
    run = read_log(logs["a"])
    f = run.steps.thrust_cmd[:, :1]
    hover = dataclasses.replace(run.steps, u=run.steps.u * [1.0, 0.0],
                                thrust_cmd=np.hstack([f, f]))  # F1 = F2: the data cannot tell ℓ
    for arm in (1.25, 1.0):
        metadata = {"planquad": {**run.metadata["planquad"], "model.arm": repr(arm)}}
        log = dataclasses.replace(run, steps=hover, metadata=metadata,
                                  attachments={"scenario.yaml": b"trajectory: {type: csv, file: /etc/passwd}"})
        assert nominal_arm(log, "x.mcap") == arm
    with pytest.raises(PlotError, match="metadata does not give it"):
        nominal_arm(dataclasses.replace(run, steps=hover, metadata={}), "x.mcap")


def test_many_runs_keep_one_legend_outside_and_a_diverged_run_off_the_scale(logs, tmp_path):
    """Seven runs: one figure legend (an entry per run, beside the axes, none on the data), each
    run its own marker; a diverged run is clipped at the axis with a marker and its time, so the
    completed runs keep their scale."""
    diverging = tmp_path / "d.yaml"
    diverging.write_text(CASE_B + "controller: {feedback: none}\nabort: {position_error: 0.05}\n")
    result = subprocess.run([sys.executable, "-m", "planquad.cli", "run", str(diverging), "--log",
                             str(tmp_path / "d.mcap")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    paths = [logs["a"], logs["b"]] * 3 + [tmp_path / "d.mcap"]
    figures = build_figures(load_logs(paths, labels=[f"run {i}" for i in range(7)]))
    for fig in figures.values():
        assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
        assert [t.get_text() for t in fig.legends[0].get_texts()][:7] == [f"run {i}" for i in range(7)]
    fig5 = figures["fig5_tracking_error"]
    markers = {line.get_marker() for line in fig5.axes[0].get_lines()[:7]}
    assert len(markers) == 7
    e_z = fig5.axes[1]
    low, high = e_z.get_ylim()
    completed = max(np.abs(read_log(logs[k]).steps.x[:, 2] - read_log(logs[k]).steps.x_ref[:, 2]).max() for k in "ab")
    assert high < 2 * completed + 1e-9 and "diverged at t =" in fig5._suptitle.get_text()
    assert any("off the scale from t =" in text.get_text() for text in e_z.texts)


def test_check_plot_marks_the_first_violation_in_the_terminals_units(tmp_path):
    from planquad.experiments.run import check
    from planquad.scenario.loader import load_resolved
    from planquad.viz.preflight import plot_margins

    scenario = load_resolved(REPO / "scenarios" / "unflyable.yaml")
    violation = check(scenario).violation
    figure = plot_margins(scenario, tmp_path / "m.png", violation)
    assert figure.axes[1].get_ylabel() == "theta_ref [rad]"
    theta = figure.axes[1].get_lines()[0].get_ydata()
    assert np.abs(theta).max() <= np.pi + 1e-9                       # radians, as `check` prints
    for ax in figure.axes:
        marks = [line for line in ax.get_lines() if list(line.get_xdata()) == [violation.time] * 2]
        assert len(marks) == 1
    assert (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("field, value", [("x", 1.7e308), ("t", 1.7e308)])
def test_a_log_of_huge_finite_values_plots_them_as_gaps_not_a_traceback(logs, tmp_path, field, value):
    """A log is someone else's file: finite values near float64's largest (a protobuf step holds any
    bits, a JSON one any number up to 1.8e308) made matplotlib raise ("Axis limits cannot be NaN or
    Inf", "arange: cannot compute length") from `planquad plot` and `report`, a traceback."""
    from log_records import rebuilt, records

    from planquad.logs import step_proto

    log = records(logs["b"].read_bytes())
    for i, message in enumerate(m for m in log.messages if m[0] == "/planquad/step"):
        if i >= STEPS // 2:
            step = np.frombuffer(message[3], dtype=step_proto.DTYPE).copy()
            step[field] = value * (-1) ** i
            message[3] = step.tobytes()
    forged = tmp_path / "huge.mcap"
    forged.write_bytes(rebuilt(log))
    result = plot_logs([forged], tmp_path / "figures")
    assert len(result.written) == len(FIGURES) and all(p.stat().st_size for p in result.written)
    drawn = load_logs([forged])[0].log.steps
    assert np.isnan(getattr(drawn, field)[STEPS // 2:]).all()
    assert np.array_equal(getattr(drawn, field)[:STEPS // 2], getattr(read_log(logs["b"]).steps, field)[:STEPS // 2])


def test_a_short_run_plots_and_reports_without_matplotlib_warnings_on_stderr(tmp_path):
    # fig. 7 of a 0.2 s circle has no positive value on its log scale: matplotlib's UserWarning
    # ("Data has no positive values, and therefore cannot be log-scaled") printed its source lines
    from conftest import planquad

    (tmp_path / "s.yaml").write_text("name: s\nduration: 0.2\ntrajectory: {type: circle}\n")
    assert planquad("run", tmp_path / "s.yaml", "--log", tmp_path / "a.mcap").returncode == 0
    for command in (("plot", tmp_path / "a.mcap", "-o", tmp_path / "figs"),
                    ("report", tmp_path / "a.mcap", "-o", tmp_path / "r.html")):
        result = planquad(*command)
        assert result.returncode == 0 and "Warning" not in result.stderr, result.stderr
