"""Small reference models that prove the loaders serve: GraphDLO (rope dynamics) and its baselines.

Import the submodules (they need torch): ``gripflow.models.graphdlo``,
``gripflow.models.baselines``, ``gripflow.models.train``, ``gripflow.models.evaluate``.
"""
