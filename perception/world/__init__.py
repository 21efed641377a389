"""Procedurally generated scenes, rendered headless with MuJoCo from the flight disk.

One seed gives one scene (subject, obstructions, confusors, ground and light, aim error); the
renderer draws every disk view, or any camera pose, as RGB plus an instance mask, and derives the
subject's ground-truth box from its visible pixels.
"""
