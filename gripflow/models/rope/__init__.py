"""The rope task's models: GraphDLO (rope dynamics) beside its baselines, the static rope and the rigid follow.

Its story: the model (:mod:`.graphdlo`), the baselines (:mod:`.baselines`),
training within a time budget (:mod:`.train`) and the per-horizon evaluation
(:mod:`.evaluate`). Importing this package imports no torch; the entry points do.
"""

from gripflow.models.spec import ModelSpec, Option

MODELS = (
    ModelSpec(
        name="graphdlo", kind="rope",
        summary="rope dynamics: the nodes at t+1..t+T from the nodes, the grasp and the actions",
        description="Train GraphDLO (rope dynamics: K-hop message passing on the node chain, then a "
                    "two-hidden-layer MLP) on the train split of DATASET, on the CPU, within a time budget. "
                    "RUN gets model.pt (state dict) and config.json (model config, dataset fingerprint, split, "
                    "loss history), rewritten after every epoch.",
        baselines=("static", "rigid_follow"),
        options=(
            Option("--horizon", "horizon", "int", 10, "steps predicted (default 10)", lo=1, metavar="T"),
            Option("--hidden", "hidden", "int", 256, "hidden layer width (default 256)", lo=1, metavar="H"),
            Option("--k-hops", "k_hops", "int", 3, "message-passing hops (default 3)", lo=1, metavar="K"),
            Option("--mse", "mse", "flag", False,
                   "train on the paper's loss, alpha * MSE + (1 - alpha) * cosine embedding, instead of the mean "
                   "node distance the model is scored by"),
            Option("--alpha", "alpha", "float", 0.5, "with --mse: weight of MSE against cosine embedding "
                   "(default 0.5, as GraphDLOConfig)", lo=0.0, hi=1.0),
            Option("--no-opening", "no_opening", "flag", False,
                   "leave the gripper's opening out of the actions (the paper's x, y, θ only; datasets whose "
                   "state has no opening train this way anyway)"),
            Option("--no-history", "no_history", "flag", False,
                   "leave the rope's motion over the last frame out of the inputs (the paper's: the rope's nodes "
                   "now only)"),
            Option("--no-z", "no_z", "flag", False,
                   "leave the gripper's height out of the actions (datasets whose action has no z, labelled "
                   "before labeller rope/4, train this way anyway)"),
        ),
        train="gripflow.models.rope.train:train_from_options",
        evaluate="gripflow.models.rope.evaluate:evaluate_graphdlo",
    ),
)
