"""The moving-object task's card, paths and dataset schema (the grasping project's Task II)."""
