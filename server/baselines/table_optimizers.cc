// Placeholder: filled in by the table_optimizers work.
