"""Linear probes that rank frozen encoders in minutes (the paper's Table 3 and the probes beyond it: docs/fidelity.md).

* :mod:`~crl_bench.probes.labels` - simulator ground truth of a camera pose (room type, visible
  object categories, free space ahead);
* :mod:`~crl_bench.probes.data` - the probe data sets rendered in held-out houses, cached as npz;
* :mod:`~crl_bench.probes.linear` - frozen features, linear probes, k-NN, retrieval;
* :mod:`~crl_bench.probes.metrics` - top-k and balanced accuracy, mAP, Recall@1;
* :mod:`~crl_bench.probes.imagefolder` - a user's folder of photos as a probe;
* :mod:`~crl_bench.probes.tasks` - every probe of one encoder;
* :mod:`~crl_bench.probes.report` - rows by method, bootstrap gaps to random-init, tables;
* :mod:`~crl_bench.probes.grids` - nearest-neighbour image grids;
* :mod:`~crl_bench.probes.run` - the ``crl-bench probe`` pipeline.
"""
