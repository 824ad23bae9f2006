"""`render_log`: a real log rendered to MP4 and decoded back, and the refusals.

The rendering itself runs in a fresh Python process: in a pytest run other test
modules import mujoco first, and mujoco fixes its OpenGL backend (MUJOCO_GL) at its
first import. The refusals fail before any OpenGL work, so they run in-process.
"""

import json
import math
import os
import subprocess
import sys

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest
from mcap.writer import Writer

from conftest import REPO
from planquad.errors import OutputError, PlanquadError
from planquad.logs.writer import RunLogWriter
from planquad.errors import GLUnavailable, RenderError, RenderSizeError
from planquad.viz.video import camera_lookat, frame_times, render_log, step_indices
from planquad.experiments.run import run_scenario

DURATION, FPS, WIDTH, HEIGHT = 2.0, 10.0, 160, 120
SHORT = f"""\
name: short
duration: {DURATION}
trajectory: {{type: circle}}
plant: {{mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {{time_constant: 0.001, gain: 0.995}}}}
"""

# Renders in a fresh process with MuJoCo's simulation entry points replaced: kinematics
# counts its calls and checks no control callback is installed; mj_forward and mj_step
# raise (no re-simulation). First a render that fails at frame 5, then the real one.
RENDER_SCRIPT = """
import json, pathlib, sys
import planquad.viz.video as render  # first: it picks MUJOCO_GL before mujoco loads
import mujoco

log, out = sys.argv[1], pathlib.Path(sys.argv[2])
calls = {"kinematics": 0, "callback_seen": 0}
kinematics = mujoco.mj_kinematics
def counted(m, d):
    calls["kinematics"] += 1
    calls["callback_seen"] += mujoco.get_mjcb_control() is not None
    kinematics(m, d)
def forbidden(*args):
    raise AssertionError("rendering must not simulate")
mujoco.mj_kinematics, mujoco.mj_forward, mujoco.mj_step = counted, forbidden, forbidden

add_path = render._add_path
def fails_at_frame_5(*args):
    if calls["kinematics"] == 5:
        raise RuntimeError("injected failure")
    add_path(*args)
render._add_path = fails_at_frame_5
try:
    render.render_log(log, out, width=160, height=120, fps=10.0, force=True, progress=False)
except RuntimeError:
    pass
render._add_path = add_path
failed = dict(calls, stale_kept=out.read_bytes() == b"stale",
              files=sorted(p.name for p in out.parent.iterdir()))
calls.update(kinematics=0, callback_seen=0)
result = render.render_log(log, out, width=160, height=120, fps=10.0, force=True, progress=True)
rendered = dict(calls)
# Beyond the model's 1280x720 offscreen buffer: two frames.
large = render.render_log(log, out.with_name("large.mp4"), width=1282, height=722, fps=10.0,
                          t_end=0.2, progress=False)
print(json.dumps({"failed": failed, "calls": rendered, "frames": result.frames,
                  "video_seconds": result.video_seconds, "large_frames": large.frames}))
"""


def python(*args, env=None):
    return subprocess.run([sys.executable, *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env=env)


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    folder = tmp_path_factory.mktemp("render")
    (folder / "short.yaml").write_text(SHORT)
    return run_scenario(folder / "short.yaml", log_path=folder / "short.mcap").log_path


@pytest.fixture(scope="module")
def video(log):
    """The log rendered at 160x120, 10 fps, into a folder where a stale file waits."""
    out = log.parent / "video" / "short.mp4"
    out.parent.mkdir()
    out.write_bytes(b"stale")  # the script renders with force=True
    result = python("-c", RENDER_SCRIPT, log, out)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    pixels = np.stack([np.frombuffer(f, np.uint8).reshape(HEIGHT, WIDTH, 3) for f in frames])
    return out, report, meta, pixels, result.stderr


def test_frame_count_is_floor_of_duration_times_fps(video):
    out, report, meta, pixels, _ = video
    n = math.floor(DURATION * FPS)  # the endpoint t_end is excluded
    assert report["frames"] == n == len(pixels) == 20 and report["video_seconds"] == DURATION
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["size"] == (WIDTH, HEIGHT) and meta["fps"] == FPS


def test_rendering_runs_kinematics_only_with_no_control_callback(video):
    _, report, _, _, stderr = video
    assert report["calls"] == {"kinematics": 20, "callback_seen": 0}
    assert "frame" in stderr  # the tqdm bar


def test_a_failed_render_leaves_no_file_under_the_output_name(video):
    out, report, *_ = video
    failed = report["failed"]
    assert failed["kinematics"] == 5  # it did fail part-way, after ffmpeg had frames
    assert failed["stale_kept"] and failed["files"] == [out.name]  # untouched, no partial left
    # The next render (force=True) replaced the file with a complete MP4.
    assert out.read_bytes()[4:8] == b"ftyp"
    assert sorted(p.name for p in out.parent.iterdir()) == ["large.mp4", out.name]


def test_sizes_beyond_the_models_offscreen_buffer_render(video):
    out, report, *_ = video
    frames = imageio_ffmpeg.read_frames(str(out.with_name("large.mp4")))
    assert next(frames)["size"] == (1282, 722) and report["large_frames"] == len(list(frames)) == 2


def _rotor_centroids(frame):
    """(row, column) centroids of the red rotor 1 and the blue rotor 2 pixels."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    # Lit and seen from the side the rotors read darker than their materials; the green
    # path fails the blue test on b > 1.2 g, the grey backdrop and the text fail both.
    red = (r > 70) & (r > 1.6 * g) & (r > 1.6 * b)
    blue = (b > 70) & (b > 1.5 * r) & (b > 1.2 * g)
    assert red.sum() >= 10 and blue.sum() >= 10, "a rotor is out of view"
    return [np.argwhere(mask).mean(axis=0) for mask in (red, blue)]


def test_frames_show_the_vehicle_moving_with_the_view_conventions(video):
    *_, pixels, _ = video
    assert all(frame.std() > 10 for frame in pixels)  # not blank
    centroids = np.array([_rotor_centroids(frame) for frame in pixels])  # (n, 2 rotors, 2)
    centre = centroids.mean(axis=1)  # the vehicle's image position, (row, column)
    assert np.all(np.linalg.norm(np.diff(centre, axis=0), axis=1) > 0.3)  # it moves every frame
    # Counter-clockwise from (1, 0): by t = 1.9 s X fell and Z rose, so the image moves left
    # and up (+X to the right, +Z up: the camera looks along +y).
    assert centre[-1, 1] < centre[0, 1] - 5 and centre[-1, 0] < centre[0, 0] - 5
    # At t = 0 theta < 0 (thrust tilted toward the centre, -X): rotor 2 at +l is higher.
    red, blue = centroids[0]
    assert red[0] > blue[0] + 3 and red[1] < blue[1]


def test_frame_times_and_steps_match_a_plain_loop():
    times = frame_times(0.3, 2.0, 10.0)
    assert len(times) == math.floor((2.0 - 0.3) * 10.0) == 17 and times[0] == 0.3
    assert np.allclose(np.diff(times), 0.1) and times[-1] < 2.0
    h = 0.001
    t_steps = np.arange(2000) * h
    expected = [max(i for i, t in enumerate(t_steps) if t <= s + 1e-9) for s in times]
    assert step_indices(t_steps, times, h).tolist() == expected


def test_the_view_pans_only_to_keep_the_vehicle_inside():
    center, half = np.array([0.0, 0.0]), np.array([4.0, 3.0])
    vehicle = np.array([[1.0, 1.0], [3.5, 0.0], [-10.0, 2.5], [np.nan, np.nan]])
    lookat = camera_lookat(center, half, vehicle, radius=1.0)
    # The vehicle must stay in the inner 7/8 of the view: within (2.5, 1.625) of its centre.
    assert lookat.tolist() == [[0.0, 0.0], [1.0, 0.0], [-7.5, 0.875], [0.0, 0.0]]


def test_existing_output_is_not_overwritten_without_force(log, tmp_path):
    out = tmp_path / "run.mp4"
    out.write_bytes(b"precious")
    with pytest.raises(OutputError, match="--force") as error:
        render_log(log, out, progress=False)
    assert error.value.exit_code == 2 and out.read_bytes() == b"precious"
    with pytest.raises(OutputError, match="does not exist"):
        render_log(log, tmp_path / "nope" / "run.mp4", progress=False)


@pytest.mark.parametrize("t_start, t_end", [(0.0, 2.5), (-0.1, 1.0), (1.0, 1.0), (3.0, None)])
def test_time_range_outside_the_log_is_refused(log, tmp_path, t_start, t_end):
    with pytest.raises(RenderError, match=r"within the log's \[0, 2\] s"):
        render_log(log, tmp_path / "run.mp4", t_start=t_start, t_end=t_end, progress=False)
    assert not list(tmp_path.iterdir())


def test_refuses_while_a_control_callback_is_installed(log, tmp_path):
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        with pytest.raises(RenderError, match="control callback is installed"):
            render_log(log, tmp_path / "run.mp4", progress=False)
    finally:
        mujoco.set_mjcb_control(None)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("size", [(161, 120), (160, 0), (160.0, 120)])
def test_odd_or_bad_sizes_are_refused(log, tmp_path, size):
    with pytest.raises(RenderSizeError, match="even number of pixels") as error:
        render_log(log, tmp_path / "run.mp4", width=size[0], height=size[1], progress=False)
    assert isinstance(error.value, ValueError) and isinstance(error.value, PlanquadError)


def test_logs_without_a_model_or_steps_are_refused(tmp_path):
    bare = tmp_path / "bare.mcap"
    with open(bare, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.finish()
    with pytest.raises(RenderError, match="not a planquad log"):
        render_log(bare, tmp_path / "a.mp4", progress=False)
    empty = tmp_path / "empty.mcap"
    RunLogWriter(empty, scenario_name="empty", scenario_text="", model_xml="", model_mjb=b"x",
                 reference_path=np.zeros((2, 2)), arm=1.0, metadata={}).close()
    with pytest.raises(RenderError, match="no steps"):
        render_log(empty, tmp_path / "b.mp4", progress=False)
    with pytest.raises(RenderError, match="no such log file"):
        render_log(tmp_path / "missing.mcap", tmp_path / "c.mp4", progress=False)


def test_no_gl_context_names_mujoco_gl_and_the_packages(log, tmp_path, monkeypatch):
    def no_context(*args, **kwargs):
        raise ImportError("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(mujoco, "Renderer", no_context)
    with pytest.raises(GLUnavailable) as error:
        render_log(log, tmp_path / "run.mp4", progress=False)
    for text in ("MUJOCO_GL", "egl", "osmesa", "libegl1", "libgl1", "libosmesa6", "libEGL.so.1"):
        assert text in str(error.value)
    assert not list(tmp_path.iterdir())


def test_mujoco_imported_first_without_a_display_says_how_to_fix_it(log, tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    script = ("import sys, mujoco\nfrom planquad.errors import PlanquadError\n"
              "from planquad.viz.video import render_log\n"
              "try:\n    render_log(sys.argv[1], sys.argv[2], progress=False)\n"
              "except PlanquadError as e:\n    print(e.exit_code, e)\n")
    result = python("-c", script, log, tmp_path / "run.mp4", env=env)
    assert result.returncode == 0 and result.stdout.startswith("2 "), result.stderr
    assert "import planquad.viz.video first" in result.stdout and "libegl1" in result.stdout
    assert not list(tmp_path.iterdir())


def test_the_format_follows_the_extension(log, tmp_path):
    """.gif writes an animated GIF (its frames read back); .avi and no extension are refused
    before anything is rendered."""
    gif = tmp_path / "run.gif"
    result = render_log(log, gif, width=64, height=48, fps=10.0, t_end=0.5, progress=False)
    assert gif.read_bytes()[:6] == b"GIF89a"
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(gif), "-map", "0:v",
                            "-f", "null", "-"], capture_output=True, text=True)
    assert probe.returncode == 0 and result.frames == 5
    for name in ("run.avi", "run"):
        with pytest.raises(OutputError, match=r"expected a video name ending in \.mp4 or \.gif"):
            render_log(log, tmp_path / name, progress=False)
        assert not (tmp_path / name).exists()


def test_the_camera_keeps_a_diverging_vehicle_and_its_reference_in_view():
    """A vehicle that leaves its reference (10 m off by the end): every frame holds both, the
    view zooming out as they part and centring between them; a tracking one only pans."""
    from planquad.viz.video import PAN_FRACTION, camera_zoom

    t = np.linspace(0.0, 10.0, 300)
    reference = np.stack([np.cos(t), 1.0 + np.sin(t)], axis=1)
    vehicle = reference + np.stack([t**2 / 10, -t / 2], axis=1)
    center, half, radius = np.array([0.0, 1.0]), np.array([1.6, 1.2]), 0.3
    lookat, zoom = camera_zoom(center, half, vehicle, reference, radius)
    assert np.all(np.abs(vehicle - lookat) + radius <= PAN_FRACTION * half * zoom[:, None] + 1e-9)
    assert np.all(np.abs(reference - lookat) <= PAN_FRACTION * half * zoom[:, None] + 1e-9)
    assert zoom[0] == 1.0 and zoom[-1] == pytest.approx((5.0 + 0.3) / (PAN_FRACTION * 1.6))   # just enough
    _, still = camera_zoom(center, half, reference, reference, radius)
    assert np.all(still == 1.0)


def test_the_vehicle_is_drawn_to_its_own_scale():
    from planquad.sim.plant import build_plant
    from planquad.vehicle.params import Vehicle
    from planquad.viz.video import _vehicle_to_scale

    for arm in (0.046, 1.0):
        model = build_plant(Vehicle(mass=0.03, gravity=9.81, inertia=1.4e-5, arm=arm), None, timestep=0.001,
                            integrator="RK4").model
        _vehicle_to_scale(model)
        assert model.geom("rotor1").size[0] == pytest.approx(0.25 * arm)
        assert model.geom("beam").size[0] == pytest.approx(arm)


def test_two_runs_side_by_side_in_one_video(log, tmp_path):
    """--side-by-side: one frame, a panel per log (the width split), each with its own view."""
    other = tmp_path / "other.yaml"
    other.write_text(SHORT.replace("mass: 0.5", "mass: 0.35").replace("name: short", "name: light"))
    second = run_scenario(other, log_path=tmp_path / "other.mcap").log_path
    out = tmp_path / "both.mp4"
    result = render_log(log, out, width=320, height=120, fps=10.0, progress=False, side_by_side=[second],
                        labels=["nominal", "heavier"])
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    assert meta["size"] == (320, 120) and result.frames > 0
    last = np.frombuffer(list(frames)[-1], np.uint8).reshape(120, 320, 3).astype(int)
    assert np.abs(last[:, :160] - last[:, 160:]).mean() > 1.0        # two different flights
    with pytest.raises(RenderError, match="at most 4 logs"):
        render_log(log, tmp_path / "many.mp4", progress=False, side_by_side=[second] * 4)


def test_the_drawn_vehicle_shrinks_with_its_arm(tmp_path):
    """Pixels, not model fields: a vehicle of half the arm covers about a quarter of the rotor
    pixels on the same reference (its discs are drawn at 0.25 arm, 0.02 arm thick)."""
    counts = {}
    for arm in (1.0, 0.5):
        scenario = tmp_path / f"arm{arm}.yaml"
        # A 20 m circle frames the view, so the vehicle's own size hardly moves the camera.
        scenario.write_text(SHORT.replace("arm: 1.01", f"arm: {arm}").replace("name: short", f"name: a{arm}")
                            .replace("{type: circle}", "{type: circle, radius: 10.0, period: 30.0}")
                            + f"model: {{arm: {arm}}}\n")
        log = run_scenario(scenario, log_path=tmp_path / f"{arm}.mcap").log_path
        out = tmp_path / f"{arm}.mp4"
        render_log(log, out, width=640, height=480, fps=10.0, t_end=0.1, progress=False)
        frames = imageio_ffmpeg.read_frames(str(out))
        next(frames)
        frame = np.frombuffer(next(frames), np.uint8).reshape(480, 640, 3).astype(int)
        r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
        counts[arm] = int(((r > 70) & (r > 1.6 * g) & (r > 1.6 * b)).sum())
    assert counts[1.0] > 20 and 0.1 < counts[0.5] / counts[1.0] < 0.5, counts


def test_the_overlay_sits_inside_the_frame():
    """Both overlay lines anchor inside the view (LABEL_PX from the top left, the second a line
    lower), at the sizes people render; the text's top clears the frame's top edge."""
    from planquad.viz.video import ELEVATION, LABEL_PX, LINE_PX, _label_offset

    half = np.array([2.0, 1.5])
    for width, height in ((640, 480), (320, 240), (1280, 720)):
        for line in (0, 1):
            offset = _label_offset(half, width, height, line)
            up = offset[2] / math.cos(math.radians(ELEVATION))
            assert -half[0] < offset[0] < 0 and 0 < up < half[1]
            row = (1 - up / half[1]) * height / 2                  # the anchor's pixel row from the top
            assert row == pytest.approx(LABEL_PX[1] + LINE_PX * line) and row - 20 > 0   # 20 px of text above


def test_the_cli_draws_no_bar_into_a_pipe_unless_asked(log, tmp_path):
    """`planquad render` follows run's rule: its frames' bar only on a terminal (or
    PLANQUAD_PROGRESS=1), never into a pipe or a file, where it was a wall of \\r lines."""
    args = ["-m", "planquad.cli", "render", log, "--width", "64", "--height", "48", "--fps", "5", "--end", "0.6"]
    env = {k: v for k, v in os.environ.items() if k != "PLANQUAD_PROGRESS"}
    piped = python(*args, "-o", tmp_path / "piped.mp4", env=env)
    assert piped.returncode == 0, piped.stderr
    assert "frame" not in piped.stderr and "render:" not in piped.stderr
    assert (tmp_path / "piped.mp4").read_bytes()[4:8] == b"ftyp"
    asked = python(*args, "-o", tmp_path / "asked.mp4", env=dict(env, PLANQUAD_PROGRESS="1"))
    assert asked.returncode == 0 and "frame" in asked.stderr

def test_labels_and_file_names_of_any_length_render(log, tmp_path):
    # mjvGeom.label is char[100]: a --label of 100 bytes or more, or a --side-by-side log whose file
    # name is that long (its default label), was "ValueError: len(label) cannot exceed 99" mid-render
    from planquad.viz.video import LABEL_BYTES, _fitted

    long = tmp_path / ("x" * 200 + ".mcap")
    long.write_bytes(log.read_bytes())
    script = ("import sys, planquad.viz.video as v; v.render_log(sys.argv[1], sys.argv[2], width=160, height=120, "
              "fps=10, side_by_side=[sys.argv[3]], labels=sys.argv[4:] or None, progress=False)")
    for labels in ([], ["é" * 300, "\x1b[2J"]):
        result = python("-c", script, log, tmp_path / "v.mp4", long, *labels)
        assert result.returncode == 0, result.stderr
        (tmp_path / "v.mp4").unlink()
    assert _fitted("é" * 300).endswith("…") and len(_fitted("é" * 300).encode()) <= LABEL_BYTES
    assert _fitted("short") == "short"


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 1e308])
def test_a_log_whose_reference_cannot_be_framed_is_one_line(log, tmp_path, value):
    # all-NaN or inf: "ValueError: zero-size array to reduction operation minimum"; 1e308: the
    # view's size overflowed to inf, then "ValueError: cannot convert float NaN to integer"
    from log_records import rebuilt, records
    from planquad.logs.step_proto import DTYPE

    forged = records(log.read_bytes())
    for message in forged.messages:
        if message[0] == "/planquad/step":
            steps = np.frombuffer(message[3], dtype=DTYPE).copy()
            steps["x_ref"] = value
            message[3] = steps.tobytes()
    (tmp_path / "f.mcap").write_bytes(rebuilt(forged))
    result = python("-m", "planquad.cli", "render", tmp_path / "f.mcap", "-o", tmp_path / "v.mp4", "--no-progress")
    assert result.returncode == 2 and "nothing to frame" in result.stderr and "Traceback" not in result.stderr
