"""A second SIGINT stops at once (planquad/experiments/signals.py) while the C loop over physics
steps runs a block: Python's signal handlers cannot run while C does, and the loop took a whole
block in one C call (2,000 steps of 1,000 plants: 40 s on this VM), so `planquad sweep` went on
for the rest of the block after the second Ctrl-C. The loop now returns to Python every
LOOP_CALL_STEPS mj_steps (planquad.sim.sampled)."""

import signal
import subprocess
import sys
import time

SCENARIO = """\
name: big
duration: 2.0
controller: {feedback: lqr, sampling: step}
sweep:
  samples: 1000
  seed: 1
  vary:
    plant.mass: {uniform: [0.4, 0.6]}
"""


def test_a_second_sigint_stops_a_sweep_inside_a_block_of_the_c_loop(tmp_path):
    (tmp_path / "big.yaml").write_text(SCENARIO)
    process = subprocess.Popen([sys.executable, "-c", "import sys; from planquad.cli import main; sys.exit(main())",
                                "sweep", "big.yaml", "-o", "big.parquet"], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(10)                  # the plants built, the first block stepping in C
        assert process.poll() is None, process.communicate()
        process.send_signal(signal.SIGINT)
        time.sleep(1)
        process.send_signal(signal.SIGINT)
        second = time.monotonic()
        _, err = process.communicate(timeout=120)
        waited = time.monotonic() - second
    finally:
        if process.poll() is None:
            process.kill()
    # 130, or killed by the second SIGINT itself: a first SIGINT now also stops a sweep of more
    # than 10 samples inside its block (signals.py), so the second can land while the outputs are
    # written (it stops them: 130) or after the handlers are gone (SIGINT's default action).
    assert process.returncode in (130, -signal.SIGINT), err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    assert waited < 8, f"{waited:.1f} s after the second SIGINT"
