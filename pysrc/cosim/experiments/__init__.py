"""One module per paper: a short script of what the paper did, writing a report."""
