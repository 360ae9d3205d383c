"""The calibration task's labelling side: the red cube found in every frame (:mod:`.cube`), the lookup tables
built from it (:mod:`.lookup`), and ``gripflow calibrate`` over a collection (:mod:`.calibrate`).

Calibration episodes have no labeller: the commanded grid is their truth, and
their product is the calibration file every other labeller maps pixels through.
"""

LABELLER = None
