"""The campaign machinery: scenarios, shards, executors, the run and its files."""
