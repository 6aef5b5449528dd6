"""The benchmarks, ``nesy-maniskill bench NAME``: one module per name, each with ``main(argv)``."""
