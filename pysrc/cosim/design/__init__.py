"""Control design and analysis for the papers, as pure functions over python-control systems."""
