"""The grasp task's models: Dex-Net 2.0's grasp-quality CNN (:mod:`.gqcnn`), trained on a grasp dataset's
datapoints (:mod:`.train`), scored beside the majority label and the plain Ferrari–Canny metric
(:mod:`.evaluate`), and the cross-entropy grasp planner over it (:mod:`.planner`). Importing this
package imports no torch; the entry points do."""

from gripflow.models.spec import ModelSpec, Option

MODELS = (
    ModelSpec(
        name="gqcnn", kind="grasp",
        summary="Dex-Net 2.0's grasp-quality CNN: a depth crop and the gripper depth to P(robust grasp)",
        description="Train a GQ-CNN (Dex-Net 2.0's layers; its recipe's batch 64, L2 5e-4 and learning rate "
                    "decayed x0.95 every 0.66 epoch, with Adam at 1e-3 on the crop minus the gripper depth, "
                    "which learn within a CPU budget where Dex-Net's SGD on the plain depth stays at the "
                    "majority label) on DATASET's grasps, held-out objects (object-wise split) by default, with "
                    "Dex-Net's augmentations, on the CPU within a time budget. RUN gets model.pt (state dict) "
                    "and config.json (split, settings, history).",
        baselines=("majority", "ferrari_canny"),
        options=(
            Option("--image-wise", "image_wise", "flag", False, "hold out whole depth images instead of objects"),
            Option("--no-augment", "no_augment", "flag", False, "train without symmetrisation and depth noise"),
            Option("--sgd", "sgd", "flag", False,
                   "Dex-Net's SGD with momentum 0.9 instead of Adam (pass --lr 0.01 with it)"),
            Option("--no-subtract", "no_subtract", "flag", False,
                   "the image stream sees the plain depth crop, not the crop minus the gripper depth (gqcnn's "
                   "im_depth_sub mode, the default)"),
        ),
        train="gripflow.models.grasp.train:train_from_options",
        evaluate="gripflow.models.grasp.evaluate:evaluate_gqcnn",
        train_defaults=(("minutes", 15.0), ("batch_size", 64), ("lr", 1e-3), ("epochs", 25)),
    ),
)
