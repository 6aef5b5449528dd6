"""The learned neural-symbolic translator: data set, network, losses, training, checkpoints.

* :mod:`.dataset` renders scenes of our stacking env into HDF5 shards with labels
  (``nesy-maniskill generate-data``, :mod:`nesy_maniskill.jobs.generate_data`);
* :mod:`.features` holds the computed inputs (segment boxes, 3D points, the 18 edge
  features, slot matching);
* :mod:`.model` the network (the shared ResNet-18 of :mod:`nesy_maniskill.learning.resnet`,
  object queries, relation GNN);
* :mod:`.config` the settings of the network, the loss and training, with the presets;
* :mod:`.losses` the multi-task loss; :mod:`.training` training and the post-hoc fit
  (``nesy-maniskill train``, :mod:`nesy_maniskill.jobs.train`); :mod:`.evaluate` the post-hoc fit and test scores;
* :mod:`.checkpoint` saving and loading (on :mod:`nesy_maniskill.learning.checkpoint`'s files);
  :mod:`.checkpoint_translator` what both learned translators share (config, loading,
  post-processing).

The translator itself, registered as ``learned``, is
:class:`nesy_maniskill.perception.learned.translator.LearnedTranslator` (privileged: its
slots are matched to the simulator's segments). Its sensor-only sibling ``learned-rgbd``
(:class:`nesy_maniskill.perception.learned.sensor_translator.LearnedRGBDTranslator`) lives
in the ``sensor_*`` modules: network with identity head (:mod:`.sensor_model`), box-depth
features (:mod:`.sensor_features`), reading (:mod:`.sensor_reading`), fine-tuning
(:mod:`.sensor_training`, ``nesy-maniskill train-rgbd``: :mod:`nesy_maniskill.jobs.train_rgbd`) and
checkpoints (:mod:`.sensor_checkpoint`). See ``docs/learned_translator.md``.
"""
