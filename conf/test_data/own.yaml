# The checkpoint's own test split: no overrides of its data config.
{}
