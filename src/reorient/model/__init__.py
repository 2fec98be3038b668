"""The model: MuJoCo access, model files, the hand description, contact surfaces, and the hand in a
configuration (poses, contact placements, Jacobians)."""
