"""Closed-loop obstacle-aided locomotion: perception of the posts, decision, the controller node."""
