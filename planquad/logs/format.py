"""The names a run log is made of (docs/log-format.md): topics, metadata, chunking."""

STEP_TOPIC = "/planquad/step"
SUMMARY_TOPIC = "/planquad/summary"
SIGNALS_TOPIC = "/planquad/controller"   # a user's controller's own values, when it logs any
STATES_TOPIC = "/planquad/controller_states"   # a user's controller's own states, when it has any (0.5.0)
AERO_TOPIC = "/planquad/aero"   # the aerodynamics: wind, airspeed, wrench, rotor speeds (0.6.0)
MOTOR_TOPIC = "/planquad/motor"   # motors with a speed: speeds, commands, torques (0.6.0)
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
METADATA_NAME = "planquad"
# A killed process loses at most the chunk in progress: ~380 steps at 341 B/step (the protobuf
# record, 0.7.0 on; ~160 of JSON's ~800), and the file is no larger (Case B at zstd level 1: 242 B/step).
CHUNK_SIZE = 128 * 1024
# /tf is written at the first step of every TF_PERIOD of log time (100 Hz).
TF_PERIOD = 0.01
# A gym episode's log is written EPISODE_BLOCK steps at a time (a run's: its engine's blocks).
EPISODE_BLOCK = 1000
MAGIC = b"\x89MCAP0\r\n"
