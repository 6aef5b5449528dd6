"""The ``end-to-end`` policy: ResNet-18 + LSTM imitation of the scripted oracle (see :mod:`.policy`)."""
