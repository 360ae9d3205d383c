"""Reference models that prove the loaders serve, one folder per task, each beside its baselines.

``gripflow/models/<kind>/`` declares its models in ``MODELS`` (:class:`~gripflow.models.spec.ModelSpec`,
no torch imported); :mod:`gripflow.models.run` trains and evaluates any of them by name,
checking that the dataset is of the model's task. The rope's: GraphDLO (:mod:`gripflow.models.rope`).
"""
