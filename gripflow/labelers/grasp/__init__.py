"""The grasp task's labeller (Dex-Net 2.0's recipe): contacts as wrenches, force closure, Ferrari–Canny L1
and the grasp force optimisation SOCP as pure functions on arrays (contacts, quality, wrench_kernel,
forces); meshes rebuilt from the scene's truth and ray cast (mesh, ray_kernel, urdf_mesh); the
antipodal sampler and the jaws' collision check (sampling); the robust metric (robust) and how far
its label repeats itself (label_noise); one scene's grasps as rows (scene); one episode (episode);
and the labeller ``gripflow label`` runs (labeller)."""

LABELLER = "gripflow.labelers.grasp.labeller:GraspLabeller"
