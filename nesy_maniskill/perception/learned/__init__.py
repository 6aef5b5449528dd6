"""The learned neural-symbolic translator: data set, network, losses, training, checkpoints.

* :mod:`.dataset` renders scenes of our stacking env into HDF5 shards with labels
  (``nesy-maniskill generate-data``, :mod:`.generate`);
* :mod:`.features` holds the computed inputs (segment boxes, 3D points, the 18 edge
  features, slot matching);
* :mod:`.model` the network (ResNet-18 from scratch, object queries, relation GNN);
* :mod:`.losses` the multi-task loss; :mod:`.train` training and the post-hoc fit
  (``nesy-maniskill train``); :mod:`.evaluate` the post-hoc fit and test scores;
* :mod:`.checkpoint` saving and loading.

The translator itself, registered as ``learned``, is
:class:`nesy_maniskill.perception.learned.translator.LearnedTranslator`. See
``docs/learned_translator.md``.
"""
