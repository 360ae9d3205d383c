"""The moving-object task's models: pose predictors over the observer's noisy 5 Hz track, and their baselines.

Its story: a constant-acceleration Kalman filter whose noise is read off the data and whose jerk is
tuned on it (:mod:`.kalman`), and an MLP and an LSTM over the last 2 s of observations in their
canonical frame (:mod:`.nets`), trained together (:mod:`.train`) and scored online per path kind at
0.2, 0.5 and 1 s look-ahead beside the static object (:mod:`.evaluate`). The dynamic grasping
controller (:mod:`gripflow.envs.dynamic`) runs any of them. Importing this package imports no
torch; the entry points do.
"""

from gripflow.models.spec import ModelSpec, Option

MODELS = (
    ModelSpec(
        name="pose", kind="moving",
        summary="moving objects: the pose 0.2-1 s ahead from the noisy 5 Hz track (MLP and LSTM)",
        description="Tune the constant-acceleration Kalman filter (its noise read off the train episodes, its jerk "
                    "by grid) and train the MLP and the LSTM on DATASET's train episodes (a moving dataset: "
                    "`gripflow collect` on a moving card, then `gripflow label`), within the time budget. RUN gets "
                    "mlp.pt, lstm.pt and config.json; `gripflow eval pose RUN DATASET` scores all three and the "
                    "static object per path kind, and a moving card's `motion.checkpoint` runs them in the dynamic "
                    "grasping controller.",
        baselines=("kalman", "static"),
        options=(
            Option("--history", "history", "int", 10, "observations a window holds, the newest included (default "
                   "10: 2 s at 5 Hz)", lo=2, hi=50, metavar="N"),
        ),
        train="gripflow.models.moving.train:train_from_options",
        evaluate="gripflow.models.moving.evaluate:evaluate_pose",
        train_defaults=(("minutes", 4.0), ("batch_size", 256), ("lr", 1e-3), ("epochs", 400)),
    ),
)
