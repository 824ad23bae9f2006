"""Every error meant for people, each with the exit code the CLI returns.

The CLI prints a PlanquadError as one line, `planquad: error: <message>`, with no
traceback. Exit codes: 1 the run or check failed on its merits (not flyable,
diverged, not reproduced), 2 bad input (a file, a field, an output that may not
be written), 3 a log that cannot be proved on this machine (written under another
MuJoCo, numpy or CPU kernels: see `replay --verify --tolerance`), 128 + the signal's number
for a signal (130 SIGINT, 143 SIGTERM). This module imports nothing of planquad: every layer
may raise these.
"""


class PlanquadError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""

    exit_code = 1


# --- bad input: exit 2

class ScenarioError(PlanquadError):
    """A scenario file that cannot be read or does not validate."""

    exit_code = 2


class ModelError(PlanquadError):
    """A model file that is not an MJCF file planquad can fly, or that MuJoCo refuses."""

    exit_code = 2


class OutputError(PlanquadError):
    """An output that may not be written: it exists (no --force) or its folder is missing."""

    exit_code = 2


class LogError(PlanquadError):
    """A log that cannot be read or lacks what a command needs."""

    exit_code = 2


class PlotError(PlanquadError):
    """A log that cannot be plotted, or an output that may not be written."""

    exit_code = 2


class RenderError(PlanquadError):
    """A render that cannot be made from what was given: the log, the range, the size."""

    exit_code = 2


class RenderSizeError(RenderError, ValueError):
    """A frame size the H.264/yuv420p encoder cannot take."""


class GLUnavailable(RenderError):
    """No OpenGL context: the backend MUJOCO_GL names is missing or does not start."""


class CheckpointError(PlanquadError):
    """A sweep checkpoint that is malformed, of another sweep, or does not re-simulate."""

    exit_code = 2


class ClusterUnavailable(PlanquadError):
    """The Dask scheduler could not be reached, or Dask distributed is not installed."""

    exit_code = 2


class EngineUnavailable(PlanquadError):
    """A sweep engine whose optional packages are not installed (--engine mjx: JAX, mujoco-mjx)."""

    exit_code = 2


# --- failed on its merits: exit 1

class InfeasibleReference(PlanquadError):
    """A reference the vehicle cannot fly: free fall, |theta| >= 90 deg, negative thrust."""

    exit_code = 1


class DesignError(PlanquadError, ValueError):
    """The controller cannot be designed for this model and these weights (no stabilising ARE)."""

    exit_code = 1


class SimulationDiverged(PlanquadError):
    """A run that left the bounds its scenario allows, or became non-finite.

    Raised by `planquad.experiments.run.fly(..., check=True)` callers that want an
    exception rather than an outcome; the CLI reports the outcome and exits 1.
    """

    exit_code = 1


class PhysicsError(ModelError):
    """MuJoCo raised an error inside mj_step (mju_error: its stack or arena overflowed, as a user's
    model_file with a small <size memory> or many contacts makes it): one line naming the step
    and MuJoCo's message, never MuJoCo's own handler (which ends the process) or a traceback."""

    exit_code = 2


def physics_error(message: str, t: float, sample: int | None = None) -> PhysicsError:
    """The PhysicsError for MuJoCo's `message` in the physics step from time t (s) of `sample`
    (None: the run's only simulation)."""
    text = " ".join(str(message).split())
    if len(text) > 400:
        text = text[:400] + "..."
    which = "" if sample is None else f" of sample {sample}"
    return PhysicsError(f"MuJoCo raised an error in the physics step from t = {t:.4f} s{which}: {text} "
                        f"(the model cannot be simulated there; a model_file may need a larger "
                        f"<size memory=...> or fewer contacts)")


class ControllerError(PlanquadError):
    """A controller that raised, or returned a command that is not finite numbers of the right shape."""

    exit_code = 1


class VerifyFailed(PlanquadError):
    """A log's re-simulation differs from what the log holds."""

    exit_code = 1


class NotProvableHere(PlanquadError):
    """A log whose bits depend on what this machine does not have (another MuJoCo or numpy
    release, other CPU kernels): neither verified nor refuted."""

    exit_code = 3


class NotResimulable(PlanquadError):
    """A log of a run flown with a Python object (a trajectory or a controller given in Python,
    which no factory rebuilds): the file records what flew, not enough to re-simulate it, so
    it is neither verified nor refuted anywhere (planquad.scenario.objects)."""

    exit_code = 3


class LogWriteFailed(PlanquadError):
    """The log could not be written to the end (disk full, file size limit, I/O error)."""

    exit_code = 1


class WriteFailed(PlanquadError):
    """An output (a table, a figure, a page, a scenario) could not be written to the end (disk
    full, file size limit, I/O error): the old file, if any, is left as it was."""

    exit_code = 1


class SweepFailed(PlanquadError):
    """Sweep shards were lost (their worker died, after the retries): the table holds the rest."""

    exit_code = 1


# --- a stop signal: exit 128 + the signal's number

class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM ending a command at once, raised by planquad's own signal handlers (the
    CLI's, and planquad.experiments.signals' when a second signal comes or the work cannot stop
    between blocks). A KeyboardInterrupt, so that what unwinds on Ctrl-C unwinds on it too; code
    that turns a user's exceptions into failures (a controller that raised) lets it through, and
    any other BaseException a user's code raises (SystemExit, its own KeyboardInterrupt) is a
    failure of that code. `doing`: what was stopped, for the one line the CLI prints."""

    def __init__(self, signum: int, doing: str = ""):
        super().__init__(signum, doing)
        self.signum, self.doing = int(signum), doing

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def name(self) -> str:
        import signal

        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"


# --- not for people: a capability missing on this machine, handled by falling back

class NativeUnavailable(RuntimeError):
    """The native law cannot be built or loaded here (the reason says why)."""


class NumericsWarning(UserWarning):
    """This process runs numerics whose last bits differ on other CPUs (numpy imported before
    planquad on an AVX-512 machine): its logs verify bit for bit only where they run."""
