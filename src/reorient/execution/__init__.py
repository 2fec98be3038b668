"""Execution in physics: the simulation of a plan, its controllers and playback."""
