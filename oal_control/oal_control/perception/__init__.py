"""Perception of the posts: lab (mocap midline + a measured post map) and proprioceptive (servo load)."""
