"""The evaluator: protocols (``eval/*.yaml``), the episode runner, a resumable results
store, a worker pool, statistics and reports (``nesy-maniskill eval`` / ``report``).

Submodules are imported where they are used, so importing this package stays cheap.
"""
