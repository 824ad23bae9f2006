"""Videos of logged runs: the vehicle flying its logged states, rendered headless.

Only the log is read: the model exactly as simulated (the `model.mjb` attachment)
and the plant's state x at each step, put into qpos and pushed through
`mj_kinematics`. Nothing is re-simulated and no control callback may be installed.

MuJoCo picks its OpenGL backend from `MUJOCO_GL` when it is first imported, so this
module sets `egl` (headless, also on CPU-only machines through Mesa) unless the
user chose one, and must be imported before anything imports mujoco: the CLI
imports it first. If mujoco was already imported with another backend, rendering
still tries it.
"""

from __future__ import annotations

import os
import sys

# Too late if mujoco is loaded already: it then keeps the backend it chose (say so on failure).
_GL_CHOSEN_LATE = "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses  # noqa: E402  (MUJOCO_GL must be set before mujoco loads)
import math  # noqa: E402
import numbers  # noqa: E402
from collections.abc import Sequence  # noqa: E402
import pathlib  # noqa: E402
import time  # noqa: E402

from planquad.errors import (GLUnavailable, LogError, OutputError, PlanquadError, RenderError,  # noqa: E402
                             RenderSizeError)

def _gl_error(what: str, error: BaseException) -> GLUnavailable:
    reason = (str(error).strip().splitlines() or [""])[-1]
    late = (" mujoco was imported before planquad.viz.video, so MuJoCo did not see MUJOCO_GL=egl;"
            " import planquad.viz.video first or set MUJOCO_GL in the environment." if _GL_CHOSEN_LATE
            else "")
    return GLUnavailable(
        f"{what} (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {type(error).__name__}: "
        f"{reason}.{late} Render headless with MUJOCO_GL=egl (GPU or Mesa) or MUJOCO_GL=osmesa "
        "(software), set before Python starts; on Debian/Ubuntu install them with "
        "`apt-get install libegl1 libegl-mesa0 libgl1` (egl) or `apt-get install libosmesa6` (osmesa)")


try:
    import mujoco  # noqa: E402
except Exception as _error:  # a bad MUJOCO_GL or a missing GL library fails mujoco's import itself
    raise _gl_error("cannot load MuJoCo's OpenGL backend", _error) from _error

import imageio_ffmpeg  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from planquad.experiments.progress import shows_bar  # noqa: E402
from planquad.files import written_atomically  # noqa: E402
from planquad.logs.reader import open_log  # noqa: E402
from planquad.printable import printable  # noqa: E402
from planquad.sim.plant import JOINTS, model_from_xml  # noqa: E402

MAX_FPS = 240                 # frames per second of video
MAX_FRAMES = 100_000          # about an hour at 30 frames/s
MAX_SIDE = 4096               # pixels per side of a frame
MAX_EXTENT = 1e6              # m: positions beyond (or NaN, inf) are not framed
MAX_ZOOM = 1e6                # the most the view zooms out to hold a vehicle that left its reference
PATH_SEGMENTS = 300          # the reference is drawn as at most this many line segments
VIEW_MARGIN = 1.15           # the view spans the path's box (plus the vehicle) and 15 %
PAN_FRACTION = 0.875         # the view pans to keep the vehicle in this part of it: the camera
                             # looks down, so the top corners sit nearer and spread ~8 % wider
ELEVATION = -10.0            # deg: the camera looks along +y, a little down to show the rotors
LABEL_PX = (8, 30)           # the overlay's text: its anchor (lower left), pixels from top left
LINE_PX = 26                 # the overlay's second line, below the first
SECOND_LINE_MIN_HEIGHT = 240 # frames lower than this show only the first
TRAIL_SEGMENTS = 150         # the flown path: the vehicle's last positions at this many frames
TRAIL_RGBA = np.array([0.55, 0.25, 0.65, 0.9], np.float32)   # purple: not the rotors' red or blue
SCALE_RGBA = np.array([0.1, 0.1, 0.1, 1.0], np.float32)
MAX_PANELS = 4               # logs side by side in one video
ZOOM_RELEASE = 0.05          # per frame: how fast the view closes in again once vehicle and reference meet
PATH_RGBA = np.array([0.1, 0.65, 0.2, 1.0], np.float32)
MARKER_RGBA = np.array([0.1, 0.65, 0.2, 0.5], np.float32)


@dataclasses.dataclass(frozen=True)
class RenderResult:
    """What `render_log` wrote and how fast."""

    path: pathlib.Path
    frames: int
    video_seconds: float     # frames / fps
    wall_time: float         # s, the whole call (reading the log, rendering, encoding)
    frames_per_second: float  # frames / wall_time


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """Frame k is at t_start + k/fps, k = 0 .. floor((t_end - t_start)·fps) - 1.

    The endpoint is excluded, so the video lasts exactly frames/fps = t_end - t_start
    when that is a whole number of frames. Shape (n,).
    """
    n = math.floor((t_end - t_start) * fps + 1e-9)  # 1e-9: (2.0 - 0.0) * 10 may read 19.999…
    return t_start + np.arange(n) / fps


def step_indices(t_steps: np.ndarray, times: np.ndarray, timestep: float) -> np.ndarray:
    """For each time (n,), the index into t_steps (m,) of the last step at or before it.

    A time within 1e-6 steps of a step's time counts as that step (t = i·h in floats).
    """
    return np.searchsorted(t_steps, times + 1e-6 * timestep, side="right") - 1


def camera_lookat(center: np.ndarray, half: np.ndarray, vehicle_xz: np.ndarray,
                  radius: float) -> np.ndarray:
    """The view's centre for each frame: `center` (2,) unless the vehicle at vehicle_xz
    (n, 2), of radius `radius`, would leave the inner PAN_FRACTION of the view of
    half-size `half` (2,); then the view pans just enough to keep it there. Shape (n, 2)."""
    slack = np.maximum(PAN_FRACTION * half - radius, 0.0)
    vehicle = np.where(np.isfinite(vehicle_xz), vehicle_xz, center)  # a diverged NaN state: hold
    return np.clip(center, vehicle - slack, vehicle + slack)


def camera_zoom(center: np.ndarray, half: np.ndarray, vehicle_xz: np.ndarray, reference_xz: np.ndarray,
                radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's (lookat (n, 2), zoom (n,) ≥ 1, the factor on the view's half-size): the
    panning view of camera_lookat while it holds the vehicle; when the vehicle and its
    reference part further than the view holds, the view centres between them and zooms out
    to show both (at once, so the vehicle never leaves; closing in again smoothly)."""
    vehicle = np.where(np.isfinite(vehicle_xz), vehicle_xz, reference_xz)
    apart = np.abs(vehicle - reference_xz) / 2 + radius                   # (n, 2) half-extent of both
    needed = np.max(apart / (PAN_FRACTION * half), axis=1)              # (n,)
    lookat = camera_lookat(center, half, vehicle, radius)
    zoom, current = np.ones(len(vehicle)), 1.0
    for k, need in enumerate(needed):
        current = max(need, 1.0, current - ZOOM_RELEASE * (current - 1.0) * 4)   # out at once, in slowly
        zoom[k] = current
    # Parted: the panned view would lose the reference (or must zoom): centre between the two.
    parted = (zoom > 1.0) | np.any(np.abs(reference_xz - lookat) > PAN_FRACTION * half, axis=1)
    middle = (vehicle + reference_xz) / 2
    lookat[parted] = middle[parted]
    return lookat, zoom


def _vehicle_to_scale(model: mujoco.MjModel) -> None:
    """Draw the vehicle at its own size: the shipped MJCF's rotor discs (0.25 m) and beam
    section are sized for the unit arm; scale them with the model's arm (render only)."""
    arm = abs(float(model.site("rotor2").pos[0]))
    for name in ("rotor1", "rotor2"):
        g = model.geom(name)
        g.size[0], g.size[1] = 0.25 * arm, 0.02 * arm
        g.pos[2] = 0.08 * arm
        g.rbound[0] = math.hypot(g.size[0], g.size[1])
    beam = model.geom("beam")
    beam.size[1], beam.size[2] = 0.04 * arm, 0.03 * arm
    beam.rbound[0] = float(np.linalg.norm(beam.size))


def _scale_bar(half_x: float) -> float:
    """A round length (1, 2 or 5 × 10^k m) of about a fifth of the view's width."""
    target = 0.4 * half_x
    power = 10.0 ** math.floor(math.log10(target))
    return max(m * power for m in (1.0, 2.0, 5.0) if m * power <= target)


def _framing(path_xz: np.ndarray, radius: float, aspect: float, fovy_deg: float):
    """Centre (2,), view half-size at y = 0 (2,) and camera distance that show the
    path (k, 2) plus the vehicle's radius, with margin, in a view width/height = aspect."""
    finite = path_xz[np.all(np.isfinite(path_xz) & (np.abs(path_xz) <= MAX_EXTENT), axis=1)]
    if not len(finite):      # a forged log (a flown one holds a finite reference): a line, not numpy's error
        raise RenderError(f"the log's reference holds no position within ±{MAX_EXTENT:g} m (NaN, inf or "
                          f"beyond): nothing to frame")
    lo, hi = finite.min(axis=0) - radius, finite.max(axis=0) + radius
    tan = math.tan(math.radians(fovy_deg) / 2)  # the free camera's fovy is vertical
    half_z = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 / aspect) * VIEW_MARGIN
    return (lo + hi) / 2, np.array([half_z * aspect, half_z]), half_z / tan


def _load(log_path):
    """The log's model and steps; RenderError for what to fix. The model is compiled from the
    log's MJCF text (checked, then validated by MuJoCo's compiler), never loaded from its MJB:
    a log is untrusted input, and MuJoCo does not validate an MJB's arrays."""
    try:
        log = open_log(log_path, need=("model.xml",))
    except LogError as error:
        raise RenderError(str(error)) from None
    if len(log.steps) == 0:
        raise RenderError(f"{log_path}: the log holds no steps; nothing to render")
    try:
        text = log.attachments["model.xml"].decode("utf-8")
    except UnicodeDecodeError:
        raise RenderError(f"{log_path}: its model.xml attachment is not UTF-8 text") from None
    try:
        return model_from_xml(text, f"{log_path}:model.xml"), log.steps
    except PlanquadError as error:
        raise RenderError(str(error)) from None


# The video formats by the output's extension: H.264 MP4 (yuv420p, playable everywhere) and an
# animated GIF for slides (ffmpeg's gif encoder, 8-bit colour).
FORMATS = {
    ".mp4": {"codec": "libx264", "pix_fmt_out": "yuv420p", "output_params": ["-f", "mp4", "-movflags", "+faststart"]},
    ".gif": {"codec": "gif", "pix_fmt_out": "rgb8", "output_params": ["-f", "gif"]},
}


def check_output(out_path: pathlib.Path, force: bool) -> None:
    """The video name refused before any work: a format its extension does not name, a folder,
    an existing file without force, a missing folder."""
    if out_path.suffix.lower() not in FORMATS:
        raise OutputError(f"{out_path}: expected a video name ending in {' or '.join(FORMATS)} (the format "
                          f"follows the extension), got {out_path.suffix or 'no extension'!r}")
    if out_path.is_dir():
        raise OutputError(f"{out_path}: is a folder; give the video's file name, e.g. run.mp4")
    if out_path.exists() and not force:
        raise OutputError(f"{out_path}: exists; pass --force to overwrite it")
    if not out_path.parent.is_dir():
        raise OutputError(f"{out_path}: folder {out_path.parent} does not exist; create it first")


def _check_size(width: int, height: int) -> None:
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, numbers.Integral) or value < 2 or value % 2 or value > MAX_SIDE:
            raise RenderSizeError(f"{name}: expected an even number of pixels from 2 to {MAX_SIDE} (H.264 "
                                  f"in yuv420p halves the colour planes), got {value!r}")


def _require_no_callback() -> None:
    if mujoco.get_mjcb_control() is not None:
        raise RenderError("a MuJoCo control callback is installed (a run in progress?); a log "
                          "renders from its states with no controller: uninstall it with "
                          "mujoco.set_mjcb_control(None)")


def _frame_range(t_steps: np.ndarray, h: float, t_start, t_end, fps: float) -> np.ndarray:
    """The frame times (n,) for [t_start, t_end], checked against the log's
    [t_0, t_last + h]; None means the log's end."""
    span = (float(t_steps[0]), float(t_steps[-1]) + h)
    t0 = span[0] if t_start is None else float(t_start)
    t1 = span[1] if t_end is None else float(t_end)
    if not (span[0] - 1e-6 * h <= t0 < t1 <= span[1] + 1e-6 * h):
        raise RenderError(f"time range [{t0:g}, {t1:g}] s: expected t_start < t_end within the "
                          f"log's [{span[0]:g}, {span[1]:g}] s")
    if (t1 - t0) * fps > MAX_FRAMES:
        raise RenderError(f"time range [{t0:g}, {t1:g}] s at {fps:g} fps is {(t1 - t0) * fps:.0f} frames, "
                          f"expected at most {MAX_FRAMES}; render a part with --start/--end or lower --fps")
    times = frame_times(t0, t1, fps)
    if len(times) == 0:
        raise RenderError(f"time range [{t0:g}, {t1:g}] s is shorter than one frame at {fps:g} fps")
    return times


def _add_path(scene: mujoco.MjvScene, points: np.ndarray, marker: np.ndarray, radius: float,
              label: str, label_pos: np.ndarray) -> None:
    """Append the reference line through points (k, 3), a marker at `marker` (3,) and
    the text `label` at label_pos (3,) to the scene's user geoms (after mjv_updateScene
    filled in the model's): k + 1 geoms, for which `_renderer` made room."""
    _add_lines(scene, points, PATH_RGBA, 3.0)                 # width in pixels
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.06 * radius), marker,
                        np.eye(3).ravel(), MARKER_RGBA)
    scene.ngeom += 1
    _add_label(scene, label, label_pos, PATH_RGBA)


def _add_lines(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray, width: float) -> None:
    """Line segments through points (k, 3) as user geoms."""
    eye3, zero3 = np.eye(3).ravel(), np.zeros(3)
    for a, b in zip(points[:-1], points[1:]):
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, zero3, zero3, eye3, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


LABEL_BYTES = 99       # mjvGeom.label is char[100]: MuJoCo's binding refuses more (ValueError)


def _fitted(text: str) -> str:
    """`text` cut to LABEL_BYTES of UTF-8 at a character's edge (an ellipsis marks the cut): a
    --label or a log's file name of 100 bytes or more was a ValueError traceback mid-render."""
    data = text.encode("utf-8")
    if len(data) <= LABEL_BYTES:
        return text
    return data[:LABEL_BYTES - 3].decode("utf-8", errors="ignore") + "…"


def _add_label(scene: mujoco.MjvScene, text: str, position: np.ndarray, rgba: np.ndarray) -> None:
    """Text at position (3,): mjr_render writes every geom's label, also an invisible one's, so the
    overlay needs no reach into the Renderer's private GL context for mjr_overlay."""
    eye3, zero3 = np.eye(3).ravel(), np.zeros(3)
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_NONE, zero3, position, eye3, rgba)
    geom.label = _fitted(text)
    scene.ngeom += 1


def _view(model: mujoco.MjModel, steps, x: np.ndarray, x_ref: np.ndarray, aspect: float):
    """The reference path (k, 3) at y = 0, each frame's lookat (n, 2) and zoom (n,) for the
    vehicle states x (n, 6) and their references x_ref (n, 6), the view's half-size (2,), the
    camera distance and the vehicle's radius (its geoms' farthest point from the body frame)."""
    own = model.geom_bodyid == model.body("vehicle").id
    radius = float(np.max(np.linalg.norm(model.geom_pos[own], axis=1) + model.geom_rbound[own]))
    sub = np.unique(np.linspace(0, len(steps) - 1, PATH_SEGMENTS + 1).round().astype(int))
    path_xz = steps.x_ref[sub][:, [0, 2]]                          # (k, 2)
    center, half, distance = _framing(path_xz, radius, aspect, model.vis.global_.fovy)
    # A state or reference at NaN, inf or 1e308 (a forged log) holds the view where it is, zoomed
    # out at most MAX_ZOOM: math.floor of a NaN or inf scale bar was a ValueError mid-render.
    keep = lambda xz: np.where(np.isfinite(xz) & (np.abs(xz) <= MAX_EXTENT), xz, np.nan)   # noqa: E731
    lookat, zoom = camera_zoom(center, half, keep(x[:, [0, 2]]), keep(x_ref[:, [0, 2]]), radius)
    lookat = np.where(np.isfinite(lookat), lookat, center)
    zoom = np.where(np.isfinite(zoom), np.minimum(zoom, MAX_ZOOM), 1.0)
    path_xz = np.where(np.isfinite(path_xz) & (np.abs(path_xz) <= MAX_EXTENT), path_xz, np.nan)
    return np.insert(path_xz, 1, 0.0, axis=1), lookat, zoom, half, distance, radius


def _renderer(model: mujoco.MjModel, width: int, height: int, n_user_geoms: int) -> mujoco.Renderer:
    """A Renderer for width x height; GLUnavailable, with the fix, when GL does not start."""
    # Why: on a CPU (Mesa llvmpipe) the default 4096² shadow map and the 4x multisampled
    # buffer cost about three quarters of each frame; a planar view needs neither.
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0
    # Exactly the frame's size: a log's model may ask for any offscreen buffer (16384² is 1 GB).
    model.vis.global_.offwidth = width
    model.vis.global_.offheight = height
    try:
        # mjv_updateScene adds decor (the skybox, ...) to the model's geoms: room for 32.
        return mujoco.Renderer(model, height, width, max_geom=model.ngeom + n_user_geoms + 32)
    except Exception as error:  # the backend's own type: ImportError, FatalError, EGL errors
        raise _gl_error(f"cannot create an OpenGL context for {width}x{height}", error) from error


def _label_offset(half: np.ndarray, width: int, height: int, line: int = 0) -> np.ndarray:
    """Where the time's text goes, relative to lookat (3,): LABEL_PX from the top left,
    in the image plane through lookat (there the view spans exactly ±half (2,)). The
    text has a fixed size in pixels, so its anchor is placed in pixels."""
    right = (2 * LABEL_PX[0] / width - 1) * half[0]
    up = (1 - 2 * (LABEL_PX[1] + LINE_PX * line) / height) * half[1]
    el = math.radians(ELEVATION)
    return np.array([right, -math.sin(el) * up, math.cos(el) * up])  # camera up: (0, -sin, cos)


def _require_playable(video: pathlib.Path, out_path: pathlib.Path) -> None:
    """Read every packet of the finished file back (no decoding): a video cut short (a file size
    limit, a full disk: ffmpeg then dies without a word to us) is an error, not a success."""
    import subprocess

    done = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(video), "-map", "0:v",
                           "-c", "copy", "-f", "null", "-"], capture_output=True, text=True)
    if done.returncode != 0 or done.stderr.strip():
        reason = (done.stderr.strip().splitlines() or ["unreadable"])[-1]
        raise RenderError(f"{out_path}: the encoded video is incomplete or unreadable ({reason}); a file size "
                          f"limit or a full disk? Nothing was written")


class _Panel:
    """One log drawn into a width × height frame at given times: its model, states, view and
    renderer (the frame's overlay names the log with `title` when there are several)."""

    def __init__(self, model, steps, times: np.ndarray, width: int, height: int, title: str = ""):
        index = step_indices(steps.t, times, float(model.opt.timestep))
        index = np.clip(index, 0, len(steps) - 1)                  # a shorter log holds its last step
        self.x, self.x_ref = steps.x[index], steps.x_ref[index]     # (n, 6) each
        self.thrust, self.times, self.title = steps.thrust[index], times, title
        _vehicle_to_scale(model)
        self.path3, self.lookat, self.zoom, self.half, self.distance, self.radius = _view(
            model, steps, self.x, self.x_ref, width / height)
        self.renderer = _renderer(model, width, height, n_user_geoms=len(self.path3) + TRAIL_SEGMENTS + 6)
        self.flown = np.stack([self.x[:, 0], np.zeros(len(self.x)), self.x[:, 2]], axis=1)
        self.model, self.data = model, mujoco.MjData(model)
        self.qpos_adr = [int(model.joint(name).qposadr[0]) for name in JOINTS]  # X, Z, theta
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = 90.0, ELEVATION          # along +y
        self.label_offsets = [_label_offset(self.half, width, height, line) for line in (0, 1)]
        self.height = height

    def frame(self, k: int) -> np.ndarray:
        """Frame k as (height, width, 3) uint8."""
        x, x_ref, camera, half, zoom = self.x, self.x_ref, self.camera, self.half, self.zoom[k]
        self.data.qpos[self.qpos_adr] = x[k, [0, 2, 4]]
        mujoco.mj_kinematics(self.model, self.data)  # positions only: no actuation, no callback
        camera.lookat[:] = (self.lookat[k, 0], 0.0, self.lookat[k, 1])
        camera.distance = self.distance * zoom
        self.renderer.update_scene(self.data, camera)
        marker = np.array([x_ref[k, 0], 0.0, x_ref[k, 2]])
        corner = [camera.lookat + offset * zoom for offset in self.label_offsets]
        error = math.hypot(x[k, 0] - x_ref[k, 0], x[k, 2] - x_ref[k, 2])
        first = f"{self.title + '   ' if self.title else ''}t = {self.times[k]:.2f} s"
        second = f"|e| = {error:.3g} m   F1 {self.thrust[k, 0]:.3g} N   F2 {self.thrust[k, 1]:.3g} N"
        _add_path(self.renderer.scene, self.path3, marker, self.radius, first, corner[0])
        scene = self.renderer.scene
        if self.height >= SECOND_LINE_MIN_HEIGHT:    # a thumbnail keeps the view clear of text
            _add_label(scene, second, corner[1], PATH_RGBA)
        trail = self.flown[max(0, k - TRAIL_SEGMENTS):k + 1]
        if len(trail) > 1 and np.isfinite(trail).all():
            _add_lines(scene, trail, TRAIL_RGBA, 2.0)
        bar = _scale_bar(half[0] * zoom)                          # a scale bar, bottom left
        start = camera.lookat + np.array([-0.9 * half[0], 0.0, -0.85 * half[1]]) * zoom
        _add_lines(scene, np.array([start, start + [bar, 0.0, 0.0]]), SCALE_RGBA, 4.0)
        _add_label(scene, f"{bar:g} m", start + np.array([0.0, 0.0, 0.04 * half[1] * zoom]), SCALE_RGBA)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


def render_log(log_path, out_path, *, width: int = 640, height: int = 480, fps: float = 30.0,
               t_start: float | None = None, t_end: float | None = None, force: bool = False,
               progress: bool | None = None, side_by_side: Sequence = (), labels: Sequence[str] | None = None
               ) -> RenderResult:
    """Render the log's run to a video at out_path: H.264 MP4 (yuv420p) or animated GIF, by its extension.

    Frames: see `frame_times`; each shows the last logged step at or before its time.
    Defaults span the whole log, [t_0, t_last + h] (h the model's timestep). Another
    extension is an OutputError. The file is written beside out_path under a temporary name and
    renamed when complete. Sizes beyond the model's offscreen buffer enlarge it; odd
    sizes are refused (RenderSizeError, a ValueError). The view: see `_framing` and
    `camera_zoom`; shadows and multisampling are off (speed, see `_renderer`).
    side_by_side: more logs, each drawn in its own panel beside the first (the frame's width
    split between them), at the same times, labelled (`labels`, default the files' stems).
    progress: the rule of fly, compare and sweep (planquad.experiments.progress.shows_bar): None
    draws the frames' bar on stderr only where stderr is a terminal (or PLANQUAD_PROGRESS=1),
    True always, False never.
    """
    started = time.perf_counter()
    out_path = pathlib.Path(out_path)
    _check_size(width, height)
    if not (isinstance(fps, numbers.Real) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise RenderError(f"fps: expected a number in (0, {MAX_FPS}], got {fps!r}")
    check_output(out_path, force)
    _require_no_callback()
    paths = [log_path, *side_by_side]
    if len(paths) > MAX_PANELS:
        raise RenderError(f"--side-by-side: at most {MAX_PANELS} logs in one video, got {len(paths)}")
    panel_width = width // len(paths) // 2 * 2
    if panel_width < 2:
        raise RenderSizeError(f"width: {width} pixels cannot hold {len(paths)} panels")
    loaded = [_load(path) for path in paths]
    model, steps = loaded[0]
    times = _frame_range(steps.t, float(model.opt.timestep), t_start, t_end, fps)
    names = list(labels) if labels else ([pathlib.Path(p).stem for p in paths] if len(paths) > 1 else [""])
    names = [printable(name, 60) for name in names]     # a label or a file name: shown, bounded, as text
    panels = [_Panel(m, st, times, panel_width, height, title) for (m, st), title in zip(loaded, names)]
    frame_width = panel_width * len(panels)
    with written_atomically(out_path) as partial:   # a fresh private name: never a planted link
        # ffmpeg runs as its own process and reads the pipe ahead, so it encodes while the
        # next frame renders; an encoder thread here measured no faster.
        writer = imageio_ffmpeg.write_frames(str(partial), (frame_width, height), fps=fps, macro_block_size=2,
                                             **FORMATS[out_path.suffix.lower()])
        done = False
        try:
            writer.send(None)  # starts ffmpeg
            for k in tqdm(range(len(times)), unit="frame", desc="render", disable=not shows_bar(progress)):
                frames = [panel.frame(k) for panel in panels]
                writer.send(frames[0] if len(frames) == 1 else np.ascontiguousarray(np.hstack(frames)))
            writer.close()
            _require_playable(partial, out_path)
            done = True
        except OSError as error:  # imageio-ffmpeg reports a failed ffmpeg as OSError
            first = (str(error).splitlines() or [""])[0]  # the rest repeats ffmpeg's command line
            raise RenderError(f"{out_path}: encoding failed: {first} (ffmpeg's reason is above)") from error
        finally:
            for panel in panels:
                panel.close()
            if not done:
                writer.close()
    wall = time.perf_counter() - started
    return RenderResult(out_path, len(times), len(times) / fps, wall, len(times) / wall)
