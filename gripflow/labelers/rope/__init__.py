"""The rope labeller: ordered nodes from the taped tip in every base image, in the world through the calibration.

Its story: segment the rope (:mod:`.segmentation`), skeletonise and walk it
(:mod:`.skeleton`), centre and close its ends (:mod:`.centreline`), place the
nodes and check them (:mod:`.nodes`), follow them frame to frame (:mod:`.track`),
map them to the plate (:mod:`.world`), and label a whole episode (:mod:`.episode`).
:data:`LABELLER` ties it to ``gripflow label`` (:mod:`.labeller`).
"""

LABELLER = "gripflow.labelers.rope.labeller:RopeLabeller"
