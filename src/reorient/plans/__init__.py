"""Plans as data: the plan file, its validating reader, and ``reorient validate``."""
