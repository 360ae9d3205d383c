"""The push task's models: how an object moves under the closed fingers, beside the analytic model.

Its story: every model is a twist model rolled out over the fingers' known path against
the predicted object (:mod:`.rollout`); the analytic quasi-static model with the card's
nominal parameters and the static object are the baselines; the learned network and the
hybrid (the analytic model with parameters and a residual read from the episode's past
pushes, after Kloss et al. 2020) are the networks (:mod:`.nets`), trained on single contact
steps (:mod:`.train`); the physics model (:mod:`.physics`) is the other hybrid of Kloss et
al., learned parameters: quasi-static pushing over the card's pressure distribution itself,
its centre of mass and pusher friction estimated from the episode's earlier contact steps.
All are scored on rollouts per horizon (:mod:`.evaluate`). Importing this package imports
no torch; the entry points do.
"""

from gripflow.models.spec import ModelSpec, Option

MODELS = (
    ModelSpec(
        name="push", kind="push",
        summary="planar pushing: the object's pose over the next steps under the fingers' path",
        description="Train the learned and the hybrid push models (the analytic quasi-static model with "
                    "parameters and a residual learned from the episode's past pushes) on the train split of "
                    "DATASET, on the CPU, within a time budget split between them. RUN gets learned.pt and "
                    "hybrid.pt (state dicts) and config.json (split, settings, loss history). The physics model "
                    "needs no training: `gripflow eval push` estimates each episode's centre of mass and "
                    "pusher friction from its earlier contact steps.",
        baselines=("analytic", "static"),
        options=(
            Option("--hidden", "hidden", "int", 128, "hidden layer width (default 128)", lo=1, metavar="H"),
        ),
        train="gripflow.models.push.train:train_from_options",
        evaluate="gripflow.models.push.evaluate:evaluate_push",
    ),
)
