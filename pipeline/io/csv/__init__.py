"""CSV runs (one file or a directory of files, each with its own time column): reader and writer."""
