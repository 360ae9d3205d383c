"""The RL task's models: behaviour cloning of the recorded policy (:mod:`.bc`) and the seed's TQC (sb3-contrib,
trained in the environment, :mod:`gripflow.envs.tqc`), each evaluated by running it in the grasping
environment beside the scripted planner and random actions (:mod:`gripflow.envs.evaluate`).
Importing this package imports no torch; the entry points do."""

from gripflow.models.spec import ModelSpec, Option

MODELS = (
    ModelSpec(
        name="bc", kind="rl",
        summary="behaviour cloning: the jaws' and the objects' state to the recorded action (an MLP)",
        description="Train behaviour cloning on DATASET's recorded steps (an rl dataset: `gripflow collect` on an "
                    "rl card with the scripted policy, then `gripflow label`): an MLP from the low-dimensional "
                    "observation (the jaws' 7 numbers, 8 per object) and its own previous action to the 5 "
                    "actions (--layers of --hidden units), mean squared error, Adam, episodes held out whole, "
                    "the successful episodes only unless --all-episodes. RUN gets model.pt and config.json; "
                    "`gripflow eval bc RUN DATASET` runs it on held-out objects.",
        baselines=("scripted", "random"),
        options=(
            Option("--all-episodes", "all_episodes", "flag", False,
                   "train on every episode, not only those that lifted an object"),
            Option("--hidden", "hidden", "int", 512, "hidden layer width (default 512)", lo=1, metavar="H"),
            Option("--layers", "layers", "int", 3, "hidden layers (default 3)", lo=1, metavar="L"),
        ),
        train="gripflow.models.rl.bc:train_from_options",
        evaluate="gripflow.envs.evaluate:evaluate_bc",
        train_defaults=(("minutes", 5.0), ("batch_size", 256), ("lr", 1e-3), ("epochs", 200)),
        rollouts=True,
    ),
    ModelSpec(
        name="tqc", kind="rl",
        summary="TQC (the seed's algorithm, sb3-contrib) on the low-dimensional observation, in the environment",
        description="Train TQC (truncated quantile critics, sb3-contrib) in the grasping environment of DATASET's "
                    "card (its train objects) on the low-dimensional observation (the jaws' 7 numbers, 8 per "
                    "object, the previous action), for --minutes of wall time. DATASET's recorded steps seed the "
                    "replay buffer, and the actor imitates its successful episodes first and after every TQC "
                    "update (--no-demos: plain TQC from an empty buffer). RUN gets model.zip (sb3's format) and "
                    "config.json; `gripflow eval tqc RUN DATASET` runs it on held-out objects.",
        baselines=("scripted", "random"),
        options=(
            Option("--no-demos", "no_demos", "flag", False,
                   "start from an empty replay buffer and imitate nothing (pure RL)"),
        ),
        train="gripflow.envs.tqc:train_from_options",
        evaluate="gripflow.envs.evaluate:evaluate_tqc",
        train_defaults=(("minutes", 20.0),),
        rollouts=True,
    ),
)
