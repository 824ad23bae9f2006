"""Views of runs: the paper's figures, sweep and pre-flight figures, and video, all from logs or results.

Nothing here simulates. planquad.viz.video must be imported before mujoco (it picks MUJOCO_GL).
"""
