"""The MuJoCo testbed: scenes, the closed loop, identification, runs, their metrics and results."""
