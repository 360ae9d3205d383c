"""The RL task's loader: a recorded dataset's steps as (observation, action) pairs for behaviour cloning
(:mod:`.steps`)."""
