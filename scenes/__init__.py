"""Scene graphs: the data model, the tolerant reader and the validator."""
