"""``rgbd``: classical perception from the sensors alone (no simulator segmentation,
identities or poses at run time).

The pipeline, one module per stage:

* :mod:`.cloud`: depth -> world points, the table plane by RANSAC, points above it, the
  robot masked out with its own forward-kinematics surface;
* :mod:`.segments`: connected components of the remaining pixels, split into objects by
  the table-parallel surface levels the catalogue heights allow, and by colour;
* :mod:`.measures`: each segment's top, bottom, support, footprint and occlusion;
* :mod:`.features` / :mod:`.identity`: a calibrated appearance classifier over the
  catalogue models (trained offline by :mod:`nesy_maniskill.jobs.train_identity` on rendered crops) and a
  soft segment-to-object assignment;
* :mod:`.translator`: boxes with stds per segment, relation probabilities marginalised
  over the identity assignment.

Only the offline trainer :mod:`nesy_maniskill.jobs.train_identity` (making training data)
reads the simulator's segmentation; the modules here see a
:class:`~nesy_maniskill.perception.sensing.SensorFrame` and nothing else.
"""
