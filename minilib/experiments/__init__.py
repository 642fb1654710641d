"""Named experiments: each turns a config into measured curves, for the notebooks and the CLI."""
